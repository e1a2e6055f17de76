// RunExecutor: what the service needs of whatever executes the queued runs:
// the local WorkerPool (server/exec/worker_pool.h) or the SlurmExecutor
// (server/exec/slurm/slurm_executor.h). Both claim runs from the store themselves.
//
// Thread-safety: implementations are safe to call from any thread, and their
// methods never block on an engine or an external command (they are called in
// gRPC reactions).
#ifndef DRUM_SERVER_EXEC_RUN_EXECUTOR_H_
#define DRUM_SERVER_EXEC_RUN_EXECUTOR_H_

#include <string>

namespace drum::server {

class RunExecutor {
 public:
  virtual ~RunExecutor() = default;
  // New work was queued: look at the queue now.
  virtual void Notify() = 0;
  // The run's cancel was requested (the store already says so): stop it if it
  // is executing here. Returns whether it was.
  virtual bool Cancel(const std::string& run_id) = 0;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_RUN_EXECUTOR_H_
