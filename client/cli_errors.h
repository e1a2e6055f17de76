// The one error format and the one exit-code map of every drumsim command
// (docs/cli.md, "Errors and exit codes").
//
// An error is one line on stderr, `drumsim: error: CODE: MESSAGE` (CODE the
// Status's name, e.g. INVALID_ARGUMENT, NOT_FOUND, and IO_ERROR for DATA_LOSS;
// the message names the flag, key path or column, the value and the allowed
// range), optionally followed by
// `drumsim: hint: ...` lines saying what to do. The exit code is the class of
// the error's Status:
//   0 success (watch, wait, submit --watch/--wait: the run or sweep SUCCEEDED)
//   1 I/O or connection: a file that cannot be opened, read or written (DATA_LOSS),
//     the daemon unreachable, starting, draining or failing (UNAVAILABLE, INTERNAL),
//     gnuplot missing or failing, a wait's --timeout
//   2 invalid input: a flag, scene key, CSV cell or request field (INVALID_ARGUMENT,
//     and every command-line parse error)
//   3 the run FAILED (DIVERGED: a numerical blow-up, reason printed)
//   4 the run was CANCELLED
//   5 NOT_FOUND (an unknown run or sweep id)
//   6 refused (FAILED_PRECONDITION, RESOURCE_EXHAUSTED, ALREADY_EXISTS: e.g.
//     cancelling a finished run, a full queue, a scene over a cost limit)
//   7 not allowed (UNAUTHENTICATED, PERMISSION_DENIED)
#ifndef DRUM_CLIENT_CLI_ERRORS_H_
#define DRUM_CLIENT_CLI_ERRORS_H_

#include <CLI/CLI.hpp>
#include <string>

#include "base/status.h"

namespace drum::client {

inline constexpr int kExitOk = 0;
inline constexpr int kExitIo = 1;  // I/O or connection
inline constexpr int kExitConnection = kExitIo;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitRunFailed = 3;
inline constexpr int kExitRunCancelled = 4;
inline constexpr int kExitNotFound = 5;
inline constexpr int kExitRefused = 6;
inline constexpr int kExitDenied = 7;

// The exit code of `s` (the map above); 0 for OK.
int ExitCodeFor(const Status& s);

// Prints `s` in the one format (plus a hint for a daemon that did not answer);
// returns ExitCodeFor(s).
int Fail(const Status& s);

// The CODE of the error line: the Status's name, IO_ERROR for DATA_LOSS.
std::string CodeLabel(const Status& s);

// Fail(INVALID_ARGUMENT `message`): exit 2.
int FailUsage(const std::string& message);

// The drumsimd address a command is about to use and where it came from
// ("--server", "$DRUMSIM_SERVER" or "the default"): Fail's hint names both when
// no daemon answers there. One per process (a command talks to one daemon).
void NoteServerAddress(const std::string& address, const std::string& source);

// Prints `drumsim: hint: TEXT`.
void PrintHint(const std::string& text);

// A file that cannot be opened, read or written (exit 1): DATA_LOSS with `message`.
inline Status FileError(std::string message) { return Status::DataLoss(std::move(message)); }

// The CLI11 failure message in the one format: `drumsim: error: WHAT` and a hint
// naming the subcommand's --help. Install on the top-level app.
std::string ParseFailureMessage(const CLI::App* app, const CLI::Error& e);

}  // namespace drum::client

#endif  // DRUM_CLIENT_CLI_ERRORS_H_
