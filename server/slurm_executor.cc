#include "server/slurm_executor.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <system_error>
#include <utility>

#include "engine/scene.h"

namespace drum::server {

namespace {

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// Single-quoted for /bin/sh.
std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') {
      out += "'\\''";
    } else {
      out += c;
    }
  }
  return out + "'";
}

// Writes `text` to `path` with mode 0600 (replacing an earlier file).
Status WritePrivateFile(const std::string& path, const std::string& text) {
  std::error_code ec;
  std::filesystem::remove(path, ec);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC | O_NOFOLLOW, 0600);
  if (fd < 0) return Status::Internal("cannot create " + path + ": " + std::strerror(errno));
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
  const bool closed = ::close(fd) == 0;
  if (!ok || !closed) return Status::Internal("cannot write " + path);
  return Status::Ok();
}

Status MakePrivateDir(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Internal("cannot create " + dir + ": " + ec.message());
  ::chmod(dir.c_str(), 0700);
  return Status::Ok();
}

}  // namespace

int64_t SlurmTimeMinutes(double particle_steps) {
  if (!(particle_steps > 0) || !std::isfinite(particle_steps)) return kSlurmMinMinutes;
  const double minutes = std::ceil(particle_steps / kSlurmParticleStepsPerSecond * kSlurmTimeMargin / 60.0);
  if (minutes > 525600) return 525600;  // a year: Slurm's own limits take over from there
  return std::max<int64_t>(kSlurmMinMinutes, static_cast<int64_t>(minutes));
}

SlurmExecutor::SlurmExecutor(storage::RunStore* store, RunHub* hub, Options options)
    : store_(store), hub_(hub), options_(std::move(options)), cli_(options_.cli) {}

SlurmExecutor::~SlurmExecutor() { Drain(); }

void SlurmExecutor::Start() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (started_) return;
    started_ = true;
  }
  Reconcile();
  thread_ = std::thread([this] { Loop(); });
}

void SlurmExecutor::Notify() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++wake_seq_;
  }
  cv_.notify_all();
}

bool SlurmExecutor::Cancel(const std::string& run_id) {
  std::shared_ptr<WorkerSession> session;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = jobs_.find(run_id);
    if (it == jobs_.end()) return false;
    it->second->user_cancel = true;
    session = it->second->session;
    ++wake_seq_;
  }
  cv_.notify_all();
  // Sent now if the worker is attached, else with its assignment. Outside mu_:
  // the session's attach hook takes mu_ while holding the session's lock.
  if (session) session->RequestStop(/*checkpoint=*/false);
  return true;
}

void SlurmExecutor::Drain() {
  std::vector<std::pair<std::shared_ptr<WorkerSession>, bool>> stops;
  {
    std::lock_guard<std::mutex> lock(mu_);
    draining_ = true;
    for (auto& [id, job] : jobs_) {
      job->drain = true;
      if (job->session) stops.emplace_back(job->session, !job->user_cancel);
    }
  }
  cv_.notify_all();
  for (auto& [session, checkpoint] : stops) session->RequestStop(checkpoint);
  if (thread_.joinable()) thread_.join();
}

int SlurmExecutor::ActiveCount() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(jobs_.size());
}

std::string SlurmExecutor::CheckpointPath(const std::string& run_id) const {
  return options_.checkpoint_dir.empty() ? std::string() : options_.checkpoint_dir + "/" + run_id + ".ckpt";
}

void SlurmExecutor::ControllerStatus(const Status& s) {
  if (s.ok()) {
    if (controller_down_) spdlog::info("slurm: the controller answers again");
    controller_down_ = false;
    backoff_ = 0;
    return;
  }
  if (!controller_down_) {
    spdlog::warn("slurm: {} (retrying with backoff up to {} s; runs are not failed for this)", s.message(),
                 options_.max_backoff);
  }
  controller_down_ = true;
  backoff_ = backoff_ <= 0 ? std::min(options_.poll_interval, options_.max_backoff)
                           : std::min(2 * backoff_, options_.max_backoff);
}

void SlurmExecutor::Reconcile() {
  StatusOr<std::vector<storage::RunRecord>> runs = store_->ListSlurmRuns();
  if (!runs.ok()) {
    spdlog::error("slurm: cannot list the runs in Slurm: {}", runs.status().ToString());
    return;
  }
  if (runs->empty()) return;
  std::vector<std::string> ids;
  for (const storage::RunRecord& r : *runs) ids.push_back(r.slurm_job_id);
  StatusOr<std::map<std::string, SlurmJobInfo>> queue = cli_.Queue(ids);
  if (!queue.ok()) ControllerStatus(queue.status());
  for (const storage::RunRecord& r : *runs) {
    // The previous daemon's sessions are gone, so its workers cannot report:
    // their jobs are cancelled and the runs continue from their checkpoints.
    bool alive = !queue.ok();
    if (queue.ok()) {
      auto it = queue->find(r.slurm_job_id);
      alive = it != queue->end() && !IsFinishedSlurmState(it->second.state);
    }
    if (alive) {
      Status c = cli_.Cancel(r.slurm_job_id);
      if (!c.ok()) spdlog::warn("slurm: cannot scancel job {} of run {}: {}", r.slurm_job_id, r.id, c.message());
    }
    StatusOr<storage::RunState> next = store_->EndSlurmJob(r.id, /*interruption=*/false, "", 0);
    if (!next.ok()) {
      spdlog::error("run {}: cannot requeue after the restart: {}", r.id, next.status().ToString());
      continue;
    }
    spdlog::info("run {} {} (its Slurm job {} belonged to the previous daemon{})", r.id,
                 storage::RunStateName(*next), r.slurm_job_id, alive ? "; scancelled" : " and has ended");
    if (storage::IsTerminal(*next)) {
      std::error_code ec;
      if (!CheckpointPath(r.id).empty()) std::filesystem::remove(CheckpointPath(r.id), ec);
      if (options_.on_run_changed) options_.on_run_changed(r);
    }
  }
}

void SlurmExecutor::Loop() {
  while (true) {
    bool draining;
    uint64_t seen;
    {
      std::lock_guard<std::mutex> lock(mu_);
      draining = draining_;
      seen = wake_seq_;
    }
    if (draining) break;
    // The queue is looked at when woken (CreateRun), else once a second; while
    // the controller does not answer, only after the backoff.
    const bool woken = seen != last_seen_seq_;
    last_seen_seq_ = seen;
    if (Clock::now() >= next_submit_ || (woken && !controller_down_)) SubmitQueued();
    if (Clock::now() >= next_poll_) Poll();
    Reap();
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_for(lock, std::chrono::milliseconds(200), [&] { return draining_ || wake_seq_ != seen; });
  }
  // Drain: running workers were asked to checkpoint and stop; pending jobs are
  // cancelled now; after drain_timeout every job left is cancelled.
  const auto drain_start = Clock::now();
  while (true) {
    std::vector<std::shared_ptr<Job>> jobs;
    {
      std::lock_guard<std::mutex> lock(mu_);
      for (auto& [id, job] : jobs_) jobs.push_back(job);
    }
    if (jobs.empty()) break;
    const bool late = SecondsSince(drain_start) > options_.drain_timeout;
    for (const std::shared_ptr<Job>& job : jobs) {
      if (!job->scancelled && (late || !job->session->ever_attached())) {
        cli_.Cancel(job->job_id);
        job->scancelled = true;
        if (!job->ended_at) job->ended_at = Clock::now();
      }
    }
    if (late && SecondsSince(drain_start) > options_.drain_timeout + options_.result_grace) {
      for (const std::shared_ptr<Job>& job : jobs) Finish(job);
      break;
    }
    Reap();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

std::vector<std::string> SlurmExecutor::SbatchArgs(const storage::RunRecord& run,
                                                   const std::string& secret_file) const {
  int64_t minutes = options_.time_minutes;
  if (minutes <= 0) {
    StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
    minutes = SlurmTimeMinutes(scene.ok() ? engine::EstimateSceneCost(*scene).particle_steps : 0);
  }
  std::vector<std::string> args = {
      "--job-name=drumsim-" + run.id,
      "--time=" + std::to_string(minutes),
      // B: the batch shell itself, which is the worker (exec): it checkpoints
      // and stops 60 s before the limit, and the run continues in a new job.
      "--signal=B:USR1@60",
      "--output=" + options_.shared_dir + "/logs/" + run.id + "-%j.out",
  };
  if (!options_.partition.empty()) args.push_back("--partition=" + options_.partition);
  if (!options_.account.empty()) args.push_back("--account=" + options_.account);
  for (const std::string& a : options_.extra_args) args.push_back(a);
  std::string wrap = "exec " + ShellQuote(options_.worker_command) + " worker --server " +
                     ShellQuote(options_.advertise) + " --run " + ShellQuote(run.id) + " --secret-file " +
                     ShellQuote(secret_file);
  if (!options_.worker_ca_file.empty()) wrap += " --ca " + ShellQuote(options_.worker_ca_file);
  args.push_back("--wrap=" + wrap);
  return args;
}

void SlurmExecutor::SubmitQueued() {
  while (true) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (draining_) return;
      if (options_.max_concurrent > 0 && static_cast<int>(jobs_.size()) >= options_.max_concurrent) return;
    }
    StatusOr<std::optional<storage::RunRecord>> claim = store_->ClaimNextQueued("slurm");
    if (!claim.ok()) {
      spdlog::warn("slurm: cannot claim a run: {}", claim.status().ToString());
      next_submit_ = Clock::now() + std::chrono::seconds(1);
      return;
    }
    if (!claim->has_value()) {
      next_submit_ = Clock::now() + std::chrono::seconds(1);
      return;
    }
    Status s = Submit(**claim);
    if (!s.ok()) {
      ControllerStatus(s);
      next_submit_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(backoff_));
      return;
    }
  }
}

Status SlurmExecutor::Submit(const storage::RunRecord& run) {
  const std::string& id = run.id;
  auto job = std::make_shared<Job>();
  job->run = run;
  // Per attempt: a late worker of an earlier job of this run cannot read it.
  job->secret_file = options_.shared_dir + "/secrets/" + id + "-" + std::to_string(run.attempts) + ".secret";
  const std::string secret = NewWorkerSecret();
  Status w = MakePrivateDir(options_.shared_dir + "/secrets");
  if (w.ok()) w = MakePrivateDir(options_.shared_dir + "/logs");
  if (w.ok()) w = WritePrivateFile(job->secret_file, secret);
  if (!w.ok()) {
    store_->RequeueDrained(id);
    return w;
  }
  RunAttempt::Options attempt_options;
  job->attempt = std::make_unique<RunAttempt>(store_, hub_, run, attempt_options);

  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
  const std::string snapshot_dir = scene.ok() && scene->snapshot_interval > 0 && !options_.snapshot_root.empty()
                                       ? options_.snapshot_root + "/" + id
                                       : std::string();
  if (!snapshot_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(snapshot_dir, ec);
  }
  const drum::v1::WorkAssignment assignment =
      MakeWorkAssignment(run.scene_json, options_.bed_cache_dir, snapshot_dir, CheckpointPath(id),
                         options_.checkpoint_interval, options_.progress_interval, options_.cost_limits);
  job->session = std::make_shared<WorkerSession>(secret, job->attempt.get(), assignment);
  // The worker's hello: its job has started. It may come before sbatch has
  // returned here; it then waits until the job id is recorded.
  std::weak_ptr<Job> weak = job;
  job->session->SetOnAttach([this, weak, id]() -> Status {
    std::shared_ptr<Job> j = weak.lock();
    if (!j) return Status::FailedPrecondition("the attempt has ended");
    std::string job_id;
    {
      std::unique_lock<std::mutex> lock(mu_);
      cv_.wait_for(lock, std::chrono::seconds(30), [&] { return !j->job_id.empty() || j->gone; });
      job_id = j->job_id;
    }
    if (job_id.empty()) return Status::FailedPrecondition("the job was not recorded");
    Status s = store_->StartSlurmRun(id, "slurm job " + job_id);
    if (s.ok()) {
      spdlog::info("run {} RUNNING in Slurm job {} (attempt {})", id, job_id, j->run.attempts);
    } else {
      spdlog::warn("run {}: refusing the worker of Slurm job {}: {}", id, job_id, s.message());
    }
    return s;
  });
  {
    std::lock_guard<std::mutex> lock(mu_);
    jobs_[id] = job;
  }
  hub_->Activate(id);
  options_.sessions->Add(job->session);

  StatusOr<std::string> job_id = cli_.Submit(SbatchArgs(run, job->secret_file));
  Status recorded = job_id.ok() ? store_->SetSlurmJob(id, *job_id) : job_id.status();
  if (!recorded.ok()) {
    if (job_id.ok()) cli_.Cancel(*job_id);
    {
      std::lock_guard<std::mutex> lock(mu_);
      job->gone = true;
      jobs_.erase(id);
    }
    cv_.notify_all();
    job->session->Close(0);
    job->session->Abandon();
    options_.sessions->Remove(id);
    hub_->Deactivate(id);
    std::error_code ec;
    std::filesystem::remove(job->secret_file, ec);
    Status back = store_->RequeueDrained(id);
    if (!back.ok()) spdlog::error("run {}: cannot put it back in the queue: {}", id, back.ToString());
    return Status::Unavailable("cannot submit run " + id + ": " + recorded.message());
  }
  ControllerStatus(Status::Ok());
  {
    std::lock_guard<std::mutex> lock(mu_);
    job->job_id = *job_id;
  }
  cv_.notify_all();
  spdlog::info("run {} QUEUED in Slurm as job {} (attempt {})", id, *job_id, run.attempts);
  // A cancel that reached only the store between the claim and here.
  StatusOr<storage::RunRecord> fresh = store_->GetRun(id);
  if (fresh.ok() && fresh->cancel_requested) Cancel(id);
  return Status::Ok();
}

void SlurmExecutor::Poll() {
  std::vector<std::shared_ptr<Job>> jobs;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& [id, job] : jobs_) {
      if (!job->job_id.empty() && !job->ended_at) jobs.push_back(job);
    }
  }
  auto schedule = [this](double seconds) {
    next_poll_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  };
  if (jobs.empty()) {
    schedule(options_.poll_interval);
    return;
  }
  std::vector<std::string> ids;
  for (const auto& j : jobs) ids.push_back(j->job_id);
  StatusOr<std::map<std::string, SlurmJobInfo>> queue = cli_.Queue(ids);
  if (!queue.ok()) {
    ControllerStatus(queue.status());
    schedule(backoff_);
    return;
  }
  for (const auto& job : jobs) {
    auto it = queue->find(job->job_id);
    SlurmJobInfo info;
    if (it != queue->end()) {
      if (!IsFinishedSlurmState(it->second.state)) continue;
      info = it->second;
      // The exit code is scontrol's (best effort).
      StatusOr<SlurmJobInfo> shown = cli_.Show(job->job_id);
      if (shown.ok()) info.exit_code = shown->exit_code;
    } else {
      StatusOr<SlurmJobInfo> shown = cli_.Show(job->job_id);
      if (shown.ok()) {
        if (!IsFinishedSlurmState(shown->state)) continue;
        info = *shown;
      } else if (shown.status().code() == StatusCode::kNotFound) {
        info.state = "VANISHED";
        info.reason = "the job left squeue and scontrol without a trace";
      } else {
        ControllerStatus(shown.status());
        schedule(backoff_);
        return;
      }
    }
    job->ended_at = Clock::now();
    job->end_state = info.state;
    job->end_reason = info.reason == "None" ? "" : info.reason;
    job->end_exit = info.exit_code;
    spdlog::debug("run {}: Slurm job {} ended {}", job->run.id, job->job_id, info.state);
  }
  ControllerStatus(Status::Ok());
  schedule(options_.poll_interval);
}

void SlurmExecutor::Reap() {
  std::vector<std::shared_ptr<Job>> jobs;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto& [id, job] : jobs_) jobs.push_back(job);
  }
  for (const std::shared_ptr<Job>& job : jobs) {
    bool user_cancel, drain;
    {
      std::lock_guard<std::mutex> lock(mu_);
      user_cancel = job->user_cancel;
      drain = job->drain;
    }
    const bool attached = job->session->ever_attached();
    if (job->session->finished()) {
      // Without a result the worker died: wait a little for Slurm to say why
      // (TIMEOUT, NODE_FAIL, ...), for the failure message.
      if (!job->session->has_result() && !job->ended_at) {
        if (!job->stream_end_at) {
          job->stream_end_at = Clock::now();
          next_poll_ = std::min(next_poll_, Clock::now() + std::chrono::seconds(1));
        }
        if (SecondsSince(*job->stream_end_at) < 2 * options_.poll_interval + 2) continue;
      }
      Finish(job);
      continue;
    }
    if ((user_cancel || drain) && !attached) {
      // Pending (or not yet started): nothing to checkpoint.
      if (!job->scancelled) {
        Status c = cli_.Cancel(job->job_id);
        if (!c.ok()) {
          ControllerStatus(c);
          continue;  // tried again at the next pass
        }
        job->scancelled = true;
      }
      Finish(job);
      continue;
    }
    if (user_cancel && attached && !job->scancelled) {
      if (!job->cancel_at) job->cancel_at = Clock::now();
      if (SecondsSince(*job->cancel_at) > options_.cancel_grace) {
        spdlog::warn("run {}: the worker of Slurm job {} did not stop within {} s; scancel", job->run.id,
                     job->job_id, options_.cancel_grace);
        if (cli_.Cancel(job->job_id).ok()) job->scancelled = true;
      }
    }
    if (job->ended_at && (!attached || SecondsSince(*job->ended_at) > options_.result_grace)) Finish(job);
  }
}

void SlurmExecutor::Finish(const std::shared_ptr<Job>& job) {
  const std::string& id = job->run.id;
  std::optional<drum::v1::WorkerResult> result = job->session->Close(job->session->ever_attached() ? 1.0 : 0.0);
  job->session->Abandon();
  options_.sessions->Remove(id);
  std::error_code ec;
  std::filesystem::remove(job->secret_file, ec);
  StopReasons stop;
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop.user_cancel = job->user_cancel;
    stop.drain = job->drain;
    job->gone = true;  // an attach still waiting gives up
    jobs_.erase(id);
  }
  cv_.notify_all();
  const std::string where = "Slurm job " + job->job_id;
  bool terminal = false;
  if (result.has_value()) {
    AttemptOutcome outcome;
    outcome.status = Status(static_cast<StatusCode>(result->status_code()), result->status_message());
    outcome.summary_json = result->summary_json();
    outcome.checkpointed_at_stop = result->checkpointed_at_stop();
    outcome.resumed_from_step = result->resumed_from_step();
    outcome.stopped_by_signal = result->stopped_by_signal();
    terminal = job->attempt->Conclude(outcome, stop, CheckpointPath(id), where);
  } else {
    job->attempt->Flush();
    std::string reason = where + " ended";
    if (!job->end_state.empty()) reason += " " + job->end_state;
    if (!job->end_reason.empty()) reason += " (reason " + job->end_reason + ")";
    if (!job->end_exit.empty()) reason += ", exit code " + job->end_exit;
    reason += job->session->ever_attached() ? " before its worker reported a result"
                                            : " before its worker reached the daemon";
    const bool interruption = !stop.user_cancel && !stop.drain;
    StatusOr<storage::RunState> next =
        store_->EndSlurmJob(id, interruption, reason, options_.max_interruptions);
    if (!next.ok()) {
      // Already terminal: cancelled while pending (RequestCancel ended it).
      terminal = true;
      spdlog::info("run {}: {} cancelled", id, where);
    } else {
      terminal = storage::IsTerminal(*next);
      if (terminal && !CheckpointPath(id).empty()) std::filesystem::remove(CheckpointPath(id), ec);
      if (*next == storage::RunState::kQueued) {
        spdlog::info("run {} QUEUED ({}{}; it continues from its checkpoint, if any)", id, reason,
                     interruption ? ", counted as an interruption" : "");
      } else {
        spdlog::info("run {} {}: {}", id, storage::RunStateName(*next),
                     *next == storage::RunState::kCancelled ? "cancelled by request" : reason);
      }
    }
    // Make sure the job does not linger (its worker may still be alive).
    if (!job->scancelled && !job->ended_at) cli_.Cancel(job->job_id);
  }
  hub_->Deactivate(id);
  if (terminal && options_.on_run_changed) options_.on_run_changed(job->run);
}

}  // namespace drum::server
