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

void PrintHint(const std::string& text) {
  std::fprintf(stderr, "drumsim: hint: %s\n", text.c_str());
}

int Fail(const Status& s) {
  std::fprintf(stderr, "drumsim: error: %s\n", s.message().c_str());
  // A refused or unreachable daemon: say what to do (the address tried is in
  // the message).
  if (s.code() == StatusCode::kUnavailable &&
      (s.message().find("connect") != std::string::npos ||
       s.message().find("unavailable") != std::string::npos)) {
    PrintHint(
        "no drumsimd answered there. Point the client at a daemon with --server HOST:PORT "
        "(or unix:PATH), or DRUMSIM_SERVER; start one with `drumsimd --listen 127.0.0.1:50051` "
        "(docs/service.md)");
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
