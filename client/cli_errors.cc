#include "client/cli_errors.h"

#include <cstdio>
#include <vector>

#include "base/nearest_name.h"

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
  std::fprintf(stderr, "drumsim: error: %s: %s\n", CodeLabel(s).c_str(), s.message().c_str());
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

std::string CodeLabel(const Status& s) {
  // DATA_LOSS is what a file that cannot be opened, read or written is
  // (FileError), and a daemon's unreadable store: both I/O, exit 1.
  return s.code() == StatusCode::kDataLoss ? "IO_ERROR" : StatusCodeName(s.code());
}

int FailUsage(const std::string& message) { return Fail(Status::InvalidArgument(message)); }

namespace {

// Every spelling of `app`'s flags: "--name" and "-n".
std::vector<std::string> FlagNames(const CLI::App* app) {
  std::vector<std::string> names;
  for (const CLI::Option* o : app->get_options()) {
    for (const std::string& l : o->get_lnames()) names.push_back("--" + l);
    for (const std::string& s : o->get_snames()) names.push_back("-" + s);
  }
  return names;
}

std::vector<std::string> SubcommandNames(const CLI::App* app) {
  std::vector<std::string> names;
  for (const CLI::App* sub : app->get_subcommands([](const CLI::App*) { return true; })) {
    names.push_back(sub->get_name());
  }
  return names;
}

}  // namespace

std::string ParseFailureMessage(const CLI::App* app, const CLI::Error& e) {
  // The deepest subcommand on the command line names the --help to read and the
  // flags and subcommands a mistyped word is compared with.
  const CLI::App* deepest = app;
  std::string path;
  for (const CLI::App* a = app;;) {
    const std::vector<CLI::App*> chosen = a->get_subcommands();
    if (chosen.empty()) break;
    a = chosen.front();
    deepest = a;
    path += (path.empty() ? "" : " ") + a->get_name();
  }
  const std::string command = "drumsim" + (path.empty() ? "" : " " + path);
  std::string message = e.what();
  std::string hints;
  const std::vector<std::string> subcommands = SubcommandNames(deepest);
  for (const std::string& word : deepest->remaining()) {
    const bool is_flag = word.size() > 1 && word[0] == '-';
    if (!is_flag && !subcommands.empty()) {
      // A word where a subcommand was expected: name it (CLI11 only says one is required).
      message = "unknown subcommand '" + word + "' of `" + command + "`";
      const std::string nearest = NearestName(word, subcommands);
      std::string known;
      for (const std::string& s : subcommands) known += (known.empty() ? "" : ", ") + s;
      if (!nearest.empty()) message += "; did you mean '" + nearest + "'?";
      message += " (allowed: " + known + ")";
      break;
    }
    if (is_flag) {
      const std::string flag = word.substr(0, word.find('='));
      const std::string nearest = NearestName(flag, FlagNames(deepest));
      if (!nearest.empty()) hints += "drumsim: hint: " + flag + ": did you mean " + nearest + "?\n";
    }
  }
  return "drumsim: error: INVALID_ARGUMENT: " + message + "\n" + hints + "drumsim: hint: see `" +
         command + " --help`\n";
}

}  // namespace drum::client
