#include "server/exec/slurm/slurm_cli.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <sstream>

extern char** environ;

namespace drum::server {

namespace {

constexpr size_t kMaxOutput = 4u << 20;

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r\n");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r\n");
  return s.substr(a, b - a + 1);
}

std::string Joined(const std::vector<std::string>& argv) {
  std::string out;
  for (const std::string& a : argv) out += (out.empty() ? "" : " ") + a;
  return out.size() > 300 ? out.substr(0, 300) + "..." : out;
}

bool MentionsUnknownJob(const std::string& err) {
  return err.find("Invalid job id") != std::string::npos ||
         err.find("not found") != std::string::npos;
}

// The value of `Key=` in a one-line `scontrol show job -o` record.
std::string Field(const std::string& line, const std::string& key) {
  const std::string needle = key + "=";
  size_t at = 0;
  while ((at = line.find(needle, at)) != std::string::npos) {
    if (at == 0 || line[at - 1] == ' ') break;
    at += needle.size();
  }
  if (at == std::string::npos) return "";
  const size_t from = at + needle.size();
  const size_t to = line.find(' ', from);
  return line.substr(from, to == std::string::npos ? std::string::npos : to - from);
}

}  // namespace

StatusOr<CommandResult> RunCommand(const std::vector<std::string>& argv, double timeout_seconds) {
  if (argv.empty()) return Status::InvalidArgument("RunCommand: no command");
  int out_pipe[2], err_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0)
    return Status::Internal(std::string("pipe: ") + std::strerror(errno));
  if (pipe2(err_pipe, O_CLOEXEC) != 0) {
    close(out_pipe[0]);
    close(out_pipe[1]);
    return Status::Internal(std::string("pipe: ") + std::strerror(errno));
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_adddup2(&actions, out_pipe[1], 1);
  posix_spawn_file_actions_adddup2(&actions, err_pipe[1], 2);
  // The daemon blocks SIGTERM/SIGINT in every thread (sigwait); the tool must not inherit that.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, args[0], &actions, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  close(out_pipe[1]);
  close(err_pipe[1]);
  if (rc != 0) {
    close(out_pipe[0]);
    close(err_pipe[0]);
    return Status::Internal("cannot start " + argv[0] + ": " + std::strerror(rc));
  }
  CommandResult result;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(timeout_seconds));
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  int open_fds = 2;
  char buf[4096];
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      result.timed_out = true;
      kill(pid, SIGKILL);
      break;
    }
    const int n = poll(fds, 2, static_cast<int>(left.count()));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) break;
    for (int i = 0; i < 2; ++i) {
      if (fds[i].fd < 0 || (fds[i].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
      const ssize_t got = read(fds[i].fd, buf, sizeof(buf));
      if (got <= 0) {
        close(fds[i].fd);
        fds[i].fd = -1;
        --open_fds;
        continue;
      }
      std::string& into = i == 0 ? result.out : result.err;
      if (into.size() < kMaxOutput) into.append(buf, static_cast<size_t>(got));
    }
  }
  for (pollfd& f : fds) {
    if (f.fd >= 0) close(f.fd);
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  result.exit_code = WIFEXITED(status) && !result.timed_out ? WEXITSTATUS(status) : -1;
  return result;
}

std::string SlurmBaseJobId(const std::string& id) { return id.substr(0, id.find('_')); }

bool IsFinishedSlurmState(const std::string& state) {
  return !(state.empty() || state == "PENDING" || state == "RUNNING" || state == "CONFIGURING" ||
           state == "COMPLETING" || state == "SUSPENDED" || state == "REQUEUED" ||
           state == "REQUEUE_HOLD" || state == "REQUEUE_FED" || state == "RESIZING" ||
           state == "SIGNALING" || state == "STAGE_OUT" || state == "STOPPED" ||
           state == "RESV_DEL_HOLD");
}

StatusOr<CommandResult> SlurmCli::Run(const std::vector<std::string>& argv,
                                      bool* unknown_job) const {
  StatusOr<CommandResult> r = RunCommand(argv, options_.timeout_seconds);
  if (!r.ok()) return Status::Unavailable(r.status().message());
  if (r->timed_out) {
    return Status::Unavailable(Joined(argv) + ": no answer within " +
                               std::to_string(options_.timeout_seconds) + " s (is slurmctld up?)");
  }
  if (r->exit_code != 0) {
    if (unknown_job != nullptr && MentionsUnknownJob(r->err)) {
      *unknown_job = true;
      return r;
    }
    return Status::Unavailable(Joined(argv) + ": exit code " + std::to_string(r->exit_code) + ": " +
                               Trim(r->err).substr(0, 500));
  }
  return r;
}

StatusOr<std::string> SlurmCli::Submit(const std::vector<std::string>& args) const {
  std::vector<std::string> argv = {options_.sbatch, "--parsable"};
  argv.insert(argv.end(), args.begin(), args.end());
  StatusOr<CommandResult> r = Run(argv);
  if (!r.ok()) return r.status();
  std::string id = Trim(r->out);
  // --parsable prints "<id>" or "<id>;<cluster>".
  id = id.substr(0, id.find(';'));
  if (id.empty() || id.find_first_not_of("0123456789_") != std::string::npos) {
    return Status::Unavailable("sbatch --parsable printed \"" + Trim(r->out).substr(0, 200) +
                               "\", not a job id");
  }
  return id;
}

namespace {

// Parses squeue lines of `fields` ('i' id, 'j' name, 'T' state, 'r' reason)
// separated by '|'; the reason is last and may itself hold '|'.
std::map<std::string, SlurmJobInfo> ParseQueue(const std::string& out, const std::string& fields) {
  std::map<std::string, SlurmJobInfo> jobs;
  std::istringstream lines(out);
  std::string line;
  while (std::getline(lines, line)) {
    line = Trim(line);
    if (line.empty()) continue;
    // Split into at most fields.size() parts; the last takes the rest.
    std::vector<std::string> parts;
    size_t from = 0;
    while (parts.size() + 1 < fields.size()) {
      const size_t bar = line.find('|', from);
      if (bar == std::string::npos) break;
      parts.push_back(line.substr(from, bar - from));
      from = bar + 1;
    }
    parts.push_back(line.substr(from));
    // Every column but a trailing reason must be there.
    const bool complete = parts.size() == fields.size() ||
                          (parts.size() + 1 == fields.size() && fields.back() == 'r');
    SlurmJobInfo job;
    for (size_t f = 0; f < parts.size(); ++f) {
      switch (fields[f]) {
        case 'i':
          job.id = parts[f];
          break;
        case 'j':
          job.name = parts[f];
          break;
        // squeue may show "CANCELLED by 0" style states in some versions.
        case 'T':
          job.state = parts[f].substr(0, parts[f].find(' '));
          break;
        case 'r':
          job.reason = parts[f];
          break;
        default:
          break;
      }
    }
    if (complete && !job.id.empty()) jobs[job.id] = job;
  }
  return jobs;
}

std::string CommaList(const std::vector<std::string>& items) {
  std::string list;
  for (const std::string& i : items) list += (list.empty() ? "" : ",") + i;
  return list;
}

}  // namespace

StatusOr<std::map<std::string, SlurmJobInfo>> SlurmCli::Queue(
    const std::vector<std::string>& ids) const {
  if (ids.empty()) return std::map<std::string, SlurmJobInfo>();
  bool unknown = false;
  StatusOr<CommandResult> r = Run(
      {options_.squeue, "-h", "-r", "-t", "all", "-o", "%i|%T|%r", "-j", CommaList(ids)}, &unknown);
  if (!r.ok()) return r.status();
  if (unknown) return std::map<std::string, SlurmJobInfo>();  // a single id Slurm has forgotten
  return ParseQueue(r->out, "iTr");
}

StatusOr<std::map<std::string, SlurmJobInfo>> SlurmCli::QueueByName(
    const std::vector<std::string>& names) const {
  if (names.empty()) return std::map<std::string, SlurmJobInfo>();
  StatusOr<CommandResult> r = Run({options_.squeue, "-h", "-r", "-t", "all", "-o", "%i|%j|%T|%r",
                                   "--name=" + CommaList(names)});
  if (!r.ok()) return r.status();
  return ParseQueue(r->out, "ijTr");
}

StatusOr<SlurmJobInfo> SlurmCli::Show(const std::string& id) const {
  bool unknown = false;
  StatusOr<CommandResult> r = Run({options_.scontrol, "show", "job", "-o", id}, &unknown);
  if (!r.ok()) return r.status();
  if (unknown) return Status::NotFound("Slurm does not know job " + id);
  const std::string line = Trim(r->out);
  SlurmJobInfo job;
  job.id = id;
  job.state = Field(line, "JobState");
  job.reason = Field(line, "Reason");
  job.exit_code = Field(line, "ExitCode");
  if (job.state.empty()) return Status::NotFound("scontrol shows no JobState for job " + id);
  return job;
}

Status SlurmCli::Cancel(const std::string& id) const {
  return Cancel(std::vector<std::string>{id});
}

Status SlurmCli::Cancel(const std::vector<std::string>& ids) const {
  if (ids.empty()) return Status::Ok();
  std::vector<std::string> argv = {options_.scancel};
  argv.insert(argv.end(), ids.begin(), ids.end());
  bool unknown = false;
  StatusOr<CommandResult> r = Run(argv, &unknown);
  return r.ok() ? Status::Ok() : r.status();
}

}  // namespace drum::server
