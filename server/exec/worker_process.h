// WorkerProcess: a worker child process of the daemon (the local executor's
// way to run an engine outside the daemon's address space). Started with
// posix_spawn, an empty signal mask and the drain signals at their defaults,
// every file descriptor above stderr closed; the worker itself arranges to
// die with the thread that started it (PR_SET_PDEATHSIG, see worker_main.h),
// so a daemon killed with SIGKILL leaves no engine running.
//
// Thread-safety: one WorkerProcess is used by one thread (its executor
// thread, which must outlive the child).
#ifndef DRUM_SERVER_EXEC_WORKER_PROCESS_H_
#define DRUM_SERVER_EXEC_WORKER_PROCESS_H_

#include <sys/types.h>

#include <optional>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::server {

// How a child ended.
struct ChildExit {
  bool signalled = false;
  int code = 0;    // exit code when !signalled
  int signal = 0;  // the signal when signalled
};

// "exited with code 3", "was killed by signal 11 (SIGSEGV: Segmentation fault)".
std::string DescribeExit(const ChildExit& exit);

class WorkerProcess {
 public:
  WorkerProcess() = default;
  // SIGKILLs and reaps a child still running.
  ~WorkerProcess();
  WorkerProcess(const WorkerProcess&) = delete;
  WorkerProcess& operator=(const WorkerProcess&) = delete;

  // Starts argv[0] with argv, the daemon's environment plus `extra_env`
  // ("NAME=value" entries). INTERNAL when it cannot be started.
  Status Start(const std::vector<std::string>& argv, const std::vector<std::string>& extra_env);
  // The exit once the child has ended (reaped), nullopt while it runs.
  std::optional<ChildExit> Poll();
  void Kill(int sig);
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_WORKER_PROCESS_H_
