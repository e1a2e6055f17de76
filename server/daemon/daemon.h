// drumsimd's life: listen (health NOT_SERVING), open the store and requeue
// interrupted runs, start the workers (SERVING), wait for SIGTERM/SIGINT, drain
// (NOT_SERVING; stop the engines, leaving their runs to be requeued at the next
// start), exit 0. docs/service.md describes the flags and the restart policy.
#ifndef DRUM_SERVER_DAEMON_DAEMON_H_
#define DRUM_SERVER_DAEMON_DAEMON_H_

#include "server/daemon/daemon_config.h"

namespace drum::server {

// Runs the daemon until SIGTERM or SIGINT. Returns the process exit code: 0 after
// a drain, 1 if it cannot listen or open the store or another daemon holds the
// store's lock, 2 if the --tokens file or a TLS file is unreadable or malformed.
// SIGTERM and SIGINT must be blocked in every thread (see DaemonMain) so that this
// thread receives them.
int RunDaemon(const DaemonConfig& config);

// main() of drumsimd: blocks SIGTERM/SIGINT, parses the command line
// (--print-config prints and exits 0; usage errors exit 2), then RunDaemon.
int DaemonMain(int argc, char** argv);

}  // namespace drum::server

#endif  // DRUM_SERVER_DAEMON_DAEMON_H_
