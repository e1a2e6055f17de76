#include "client/cli_errors.h"

#include <cstdio>
#include <vector>

namespace drum::client {

int ExitCodeFor(const Status& s) {
  switch (s.code()) {
    case StatusCode::kOk:
      return kExitOk;
    case StatusCode::kInvalidArgument:
      return kExitUsage;
    case StatusCode::kNotFound:
      return kExitNotFound;
    case StatusCode::kFailedPrecondition:
    case StatusCode::kResourceExhausted:
    case StatusCode::kAlreadyExists:
      return kExitRefused;
    case StatusCode::kDiverged:
      return kExitRunFailed;
    case StatusCode::kCancelled:
      return kExitRunCancelled;
    case StatusCode::kUnauthenticated:
    case StatusCode::kPermissionDenied:
      return kExitDenied;
    case StatusCode::kUnavailable:
    case StatusCode::kDataLoss:
    case StatusCode::kInternal:
      return kExitIo;
  }
  return kExitIo;
}

namespace {

struct ServerAddressNote {
  std::string address, source;
};
ServerAddressNote& NotedServer() {
  static ServerAddressNote note;
  return note;
}

// What to do when no daemon answered: the address tried and where it came from,
// how to point the client elsewhere, how to start drumsimd there.
void PrintNoDaemonHint() {
  const ServerAddressNote& n = NotedServer();
  const std::string at = n.address.empty() ? "" : " at " + n.address + " (" + n.source + ")";
  const std::string listen = n.address.empty() ? "127.0.0.1:50051" : n.address;
  PrintHint("no drumsimd answered" + at +
            ". Point the client at a daemon with --server HOST:PORT (or unix:PATH), or set "
            "DRUMSIM_SERVER; start one there with `drumsimd --listen " +
            listen + " --store drumsim-data/drumsim.db` (docs/service.md)");
}

}  // namespace

void NoteServerAddress(const std::string& address, const std::string& source) {
  NotedServer() = {address, source};
}

void PrintHint(const std::string& text) {
  std::fprintf(stderr, "drumsim: hint: %s\n", text.c_str());
}

int Fail(const Status& s) {
  std::fprintf(stderr, "drumsim: error: %s\n", s.message().c_str());
  // A refused or unreachable daemon (not a draining one, which says so): say
  // what to do.
  if (s.code() == StatusCode::kUnavailable &&
      (s.message().find("connect") != std::string::npos ||
       s.message().find("unavailable") != std::string::npos ||
       s.message().find("deadline exceeded") != std::string::npos)) {
    PrintNoDaemonHint();
  }
  return ExitCodeFor(s);
}

int FailUsage(const std::string& message) { return Fail(Status::InvalidArgument(message)); }

std::string ParseFailureMessage(const CLI::App* app, const CLI::Error& e) {
  // The deepest subcommand on the command line names the --help to read.
  std::string path;
  for (const CLI::App* a = app;;) {
    const std::vector<CLI::App*> chosen = a->get_subcommands();
    if (chosen.empty()) break;
    a = chosen.front();
    path += (path.empty() ? "" : " ") + a->get_name();
  }
  return "drumsim: error: " + std::string(e.what()) + "\ndrumsim: hint: see `drumsim " +
         (path.empty() ? "" : path + " ") + "--help`\n";
}

}  // namespace drum::client
