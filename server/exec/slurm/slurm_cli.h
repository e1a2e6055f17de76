// SlurmCli: drumsimd's only contact with Slurm, through its ordinary client
// tools (sbatch, squeue, scancel, scontrol) run as child processes with a
// timeout. No Slurm library is linked; the command names are options so tests
// can point them at fake scripts.
//
// Errors: a tool that cannot be started, exits non-zero or times out gives
// UNAVAILABLE with the tool's stderr (a controller that does not answer is a
// retryable condition for the caller); a job id Slurm does not know gives
// NOT_FOUND (squeue omits it; scontrol reports "Invalid job id").
//
// Thread-safety: a SlurmCli is immutable after construction; its methods may be
// called from any thread.
#ifndef DRUM_SERVER_EXEC_SLURM_SLURM_CLI_H_
#define DRUM_SERVER_EXEC_SLURM_SLURM_CLI_H_

#include <map>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::server {

// What a finished command printed and how it ended.
struct CommandResult {
  int exit_code = -1;      // -1 if killed by a signal (or by the timeout)
  bool timed_out = false;  // killed (SIGKILL) after the timeout
  std::string out;         // stdout (at most 4 MiB kept)
  std::string err;         // stderr (at most 4 MiB kept)
};

// Runs argv[0] (looked up on PATH) with argv, stdin /dev/null, and waits at most
// `timeout_seconds`. INTERNAL if it cannot be started (posix_spawnp failed).
StatusOr<CommandResult> RunCommand(const std::vector<std::string>& argv, double timeout_seconds);

// One job as squeue or scontrol shows it.
struct SlurmJobInfo {
  std::string id;         // "42", or "42_3" for element 3 of array job 42
  std::string name;       // the job name (squeue %j); "" when not asked for
  std::string state;      // PENDING, RUNNING, COMPLETED, TIMEOUT, NODE_FAIL, ...
  std::string reason;     // squeue %r / scontrol Reason ("None" when none)
  std::string exit_code;  // scontrol ExitCode ("0:0", "1:0", "0:9"); "" from squeue
};

// "42" of "42_3" (an array element's array job); `id` itself otherwise.
std::string SlurmBaseJobId(const std::string& id);

// True for the states of a job that has ended (COMPLETED, FAILED, TIMEOUT,
// NODE_FAIL, OUT_OF_MEMORY, PREEMPTED, CANCELLED, BOOT_FAIL, DEADLINE, ...).
bool IsFinishedSlurmState(const std::string& state);

class SlurmCli {
 public:
  struct Options {
    std::string sbatch = "sbatch";
    std::string squeue = "squeue";
    std::string scancel = "scancel";
    std::string scontrol = "scontrol";
    double timeout_seconds = 30;  // per command
  };

  explicit SlurmCli(Options options) : options_(std::move(options)) {}

  // `sbatch --parsable <args>`; the job id (the part before ';' of the output).
  StatusOr<std::string> Submit(const std::vector<std::string>& args) const;
  // One `squeue -h -r -t all -o "%i|%T|%r" -j <ids>` call. `ids` are job ids or
  // array job ids; -r lists every element of an array on its own line, keyed
  // "<array>_<task>". Jobs Slurm no longer shows are absent from the map.
  StatusOr<std::map<std::string, SlurmJobInfo>> Queue(const std::vector<std::string>& ids) const;
  // One `squeue -h -r -t all -o "%i|%j|%T|%r" --name=<names>` call: every job
  // (array elements one by one) with one of these names, keyed by id. For a
  // restart's reconciliation by job name.
  StatusOr<std::map<std::string, SlurmJobInfo>> QueueByName(
      const std::vector<std::string>& names) const;
  // `scontrol show job -o <id>`: JobState, Reason, ExitCode. NOT_FOUND if
  // Slurm has forgotten the job.
  StatusOr<SlurmJobInfo> Show(const std::string& id) const;
  // `scancel <id>`. OK also for a job that has already ended.
  Status Cancel(const std::string& id) const;
  // One `scancel <id> <id> ...` call (job ids, array job ids, "<array>_<task>").
  Status Cancel(const std::vector<std::string>& ids) const;

 private:
  // Runs a tool; UNAVAILABLE (naming the command and its stderr) unless it exits 0.
  StatusOr<CommandResult> Run(const std::vector<std::string>& argv,
                              bool* unknown_job = nullptr) const;

  const Options options_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_SLURM_SLURM_CLI_H_
