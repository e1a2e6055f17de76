// The worker mode of drumsimd: `drumsimd worker --server ADDR --run ID`.
// One process runs one attempt of one run: it calls WorkerService.Work on the
// daemon with the attempt's secret (DRUMSIM_WORKER_SECRET, or --secret-file),
// receives the resolved scene, runs the engine (engine::RunScene), streams
// every sample and progress report back, writes checkpoints where the daemon
// says (after the daemon has made every earlier sample durable), and reports
// its outcome. The daemon's local executor starts it as a child process; a
// cluster executor can start the same command as a batch job.
//
// Signals: SIGTERM, SIGINT and SIGUSR1 ask the engine to checkpoint and stop
// (the daemon then requeues the run; a job about to reach its time limit gets
// one of them first). A lost connection to the daemon stops the engine.
//
// Exit codes: 0 the outcome was reported (whatever it was), 1 the daemon could
// not be reached or refused the worker, 2 usage.
#ifndef DRUM_SERVER_WORKER_MAIN_H_
#define DRUM_SERVER_WORKER_MAIN_H_

#include <string>
#include <vector>

namespace drum::server {

struct WorkerArgs {
  std::string server;       // host:port or unix:PATH of the daemon
  std::string run_id;
  std::string secret;       // the attempt's secret
  std::string worker_name;  // shown as the run's worker; "" = "<host>/pid <pid>"
  std::string ca_file;      // PEM roots for a TLS channel; "" = plaintext (unix: or loopback)
};

// gethostname(), or "localhost": the first part of worker names.
std::string HostName();

// Runs one attempt; returns the process exit code.
int RunWorker(const WorkerArgs& args);

// main() of `drumsimd worker ...`: `args` are the words after "worker".
int WorkerMain(const std::vector<std::string>& args);

}  // namespace drum::server

#endif  // DRUM_SERVER_WORKER_MAIN_H_
