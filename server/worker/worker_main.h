// The worker mode of drumsimd: `drumsimd worker --server ADDR --run ID`.
// One process runs one attempt of one run: it calls WorkerService.Work on the
// daemon with its run id and the attempt's secret (DRUMSIM_WORKER_SECRET, or
// --secret-file) in the call's metadata, which the daemon checks before it
// reads anything, and again in the hello; receives the resolved scene, runs
// the engine (engine::RunScene), streams every sample and progress report
// back, writes checkpoints where the daemon says (after the daemon has made
// every earlier sample durable), and reports its outcome. The daemon's local executor starts it as
// a child process; a cluster executor can start the same command as a batch job.
//
// Signals: SIGTERM, SIGINT and SIGUSR1 ask the engine to checkpoint and stop
// (the daemon then requeues the run; a job about to reach its time limit gets
// one of them first). A lost connection to the daemon stops the engine,
// unless --reconnect-timeout lets it wait for a restarted daemon. A first call
// that the daemon turns away as busy (RESOURCE_EXHAUSTED: its cap of calls
// without a hello is full; DEADLINE_EXCEEDED: the hello came late) is tried
// again for up to 30 s (server/exec/worker_service.h).
//
// Slurm job arrays: `--array-index FILE` instead of `--run`/`--secret-file`
// takes both from the line of FILE for the element's $SLURM_ARRAY_TASK_ID
// (or --array-task K). `--reconnect-timeout S` (the Slurm executor passes
// 600): a broken call to the daemon pauses the engine and reconnects (see
// WorkLink in worker_main.cc) instead of stopping it.
//
// Exit codes: 0 the outcome was reported (whatever it was), 1 the daemon could
// not be reached or refused the worker, 2 usage.
#ifndef DRUM_SERVER_WORKER_WORKER_MAIN_H_
#define DRUM_SERVER_WORKER_WORKER_MAIN_H_

#include <cstdint>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::server {

struct WorkerArgs {
  std::string server;  // host:port or unix:PATH of the daemon
  std::string run_id;
  std::string secret;       // the attempt's secret
  std::string worker_name;  // shown as the run's worker; "" = "<host>/pid <pid>"
  std::string ca_file;      // PEM roots for a TLS channel; "" = plaintext (unix: or loopback)
  // Seconds a worker whose call broke (the daemon died) keeps saying hello
  // again, its engine paused, before it gives up; 0 = never (the local
  // executor's workers die with their daemon anyway).
  double reconnect_timeout = 0;
};

// One line of a Slurm job array's index file (`drumsimd worker --array-index
// FILE`): "<task id> <run id> <secret file>", separated by single tabs, one
// line per array element (written by server/exec/slurm/slurm_executor.cc). NOT_FOUND if
// `task` has no line, INVALID_ARGUMENT for a malformed file (the line named).
struct ArrayIndexEntry {
  std::string run_id;
  std::string secret_file;
};
StatusOr<ArrayIndexEntry> ReadArrayIndex(const std::string& path, int64_t task);

// gethostname(), or "localhost": the first part of worker names.
std::string HostName();

// Runs one attempt; returns the process exit code.
int RunWorker(const WorkerArgs& args);

// main() of `drumsimd worker ...`: `args` are the words after "worker".
int WorkerMain(const std::vector<std::string>& args);

}  // namespace drum::server

#endif  // DRUM_SERVER_WORKER_WORKER_MAIN_H_
