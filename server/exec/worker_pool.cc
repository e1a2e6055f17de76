#include "server/exec/worker_pool.h"

#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <exception>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <thread>
#include <utility>

#include "convert/summary_conversion.h"
#include "engine/analysis/run_analysis.h"
#include "engine/checkpoint.h"
#include "engine/particle_csv.h"
#include "engine/run_scene.h"
#include "engine/scene.h"
#include "server/exec/worker_process.h"
#include "server/metrics/metrics.h"
#include "server/records/run_conversion.h"
#include "server/records/run_files.h"

namespace drum::server {

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Makes <snapshots>/<run id> without following a link: in a folder that other
// users can write to, someone may have planted a symlink there to make the
// daemon write elsewhere. An existing real directory owned by the daemon's user
// (a resumed run's) is kept; anything else is refused.
Status MakeRunDirectory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(dir).parent_path(), ec);
  if (::mkdir(dir.c_str(), 0700) == 0) return Status::Ok();
  const int err = errno;
  struct stat st;
  if (err == EEXIST && ::lstat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode) &&
      !S_ISLNK(st.st_mode) && st.st_uid == ::geteuid()) {
    return Status::Ok();
  }
  if (err == EEXIST) {
    return Status::FailedPrecondition(
        "the run's snapshot folder " + dir +
        " already exists and is not a directory of the daemon's user (a symbolic "
        "link?); refusing to write snapshots there");
  }
  return Status::Internal("cannot create the run's snapshot folder " + dir + ": " +
                          std::strerror(err));
}

}  // namespace

WorkerPool::WorkerPool(storage::RunStore* store, RunHub* hub, Options options)
    : store_(store), hub_(hub), options_(std::move(options)) {}

WorkerPool::~WorkerPool() { Drain(); }

void WorkerPool::Start() {
  const int n = options_.workers < 1 ? 1 : options_.workers;
  for (int i = 0; i < n; ++i) threads_.emplace_back([this, i] { WorkerLoop(i); });
}

void WorkerPool::Notify() {
  {
    MutexLock lock(mu_);
    ++wake_seq_;
  }
  cv_.notify_all();
}

void WorkerPool::CancelLocked(ActiveRun* run, bool user) {
  if (user) {
    run->user_cancel = true;
  } else {
    run->drain = true;
    run->checkpoint_and_stop.store(true, std::memory_order_relaxed);
  }
  // Release: an engine that sees cancel also sees checkpoint_and_stop.
  run->cancel.store(true, std::memory_order_release);
  // A worker process hears it through its session (a cancel wins over a drain).
  if (run->session) run->session->RequestStop(!run->user_cancel);
}

bool WorkerPool::FinishFromTwin(const std::string& worker, const storage::RunRecord& run) {
  if (store_->SampleCount(run.id) != 0) return false;
  StatusOr<std::optional<storage::RunRecord>> twin =
      store_->FindSucceededTwin(run.id, run.scene_json, engine::BuildIdentity());
  if (!twin.ok() || !twin->has_value()) return false;
  const storage::RunRecord& from = **twin;
  drum::v1::RunSummary summary;
  if (!SummaryFromJson(from.summary_json, &summary).ok()) return false;
  summary.set_reused_from_run(from.id);
  Status copied = store_->CopySamples(from.id, run.id);
  if (!copied.ok()) {
    spdlog::warn("run {}: cannot reuse run {}'s samples ({}); computing it", run.id, from.id,
                 copied.ToString());
    store_->DeleteSamplesFrom(run.id, 0);
    return false;
  }
  Status s =
      store_->FinishRun(run.id, storage::RunState::kSucceeded, "", SummaryToJsonText(summary));
  if (!s.ok()) {
    spdlog::error("run {}: cannot record SUCCEEDED: {}", run.id, s.ToString());
    return false;
  }
  spdlog::info(
      "run {} SUCCEEDED on {} (identical to run {}: same scene and build; its samples and "
      "summary reused, nothing recomputed)",
      run.id, worker, from.id);
  return true;
}

std::string WorkerPool::CheckpointPath(const std::string& run_id) const {
  return options_.checkpoint_dir.empty() ? std::string()
                                         : options_.checkpoint_dir + "/" + run_id + ".ckpt";
}

bool WorkerPool::Cancel(const std::string& run_id) {
  MutexLock lock(mu_);
  auto it = active_.find(run_id);
  if (it == active_.end()) return false;
  CancelLocked(it->second.get(), /*user=*/true);
  return true;
}

void WorkerPool::StopClaiming() {
  {
    MutexLock claim(claim_mu_);
    claiming_ = false;
  }
  {
    MutexLock lock(mu_);
    claiming_stopped_ = true;
  }
  cv_.notify_all();
}

void WorkerPool::Drain() {
  StopClaiming();
  {
    MutexLock lock(mu_);
    draining_ = true;
    for (auto& [id, run] : active_) CancelLocked(run.get(), /*user=*/false);
  }
  cv_.notify_all();
  for (auto& t : threads_) {
    if (t.joinable()) t.join();
  }
  threads_.clear();
}

int WorkerPool::ActiveCount() const {
  MutexLock lock(mu_);
  return static_cast<int>(active_.size());
}

void WorkerPool::WorkerLoop(int index) {
  const std::string worker = options_.name_prefix + "-" + std::to_string(index);
  const auto idle = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.idle_poll_seconds));
  while (true) {
    uint64_t seen;
    bool idle_until_drain;
    {
      MutexLock lock(mu_);
      if (draining_) return;
      seen = wake_seq_;
      idle_until_drain = claiming_stopped_;
    }
    if (idle_until_drain) {
      MutexLock lock(mu_);
      while (!draining_) cv_.wait(lock.native());
      return;
    }
    StatusOr<std::optional<storage::RunRecord>> claim = std::optional<storage::RunRecord>();
    {
      MutexLock claim_lock(claim_mu_);
      if (claiming_) claim = store_->ClaimNextQueued(worker);
    }
    if (claim.ok() && claim->has_value()) {
      Execute(worker, **claim);
      continue;
    }
    if (!claim.ok()) {
      spdlog::warn("{}: cannot claim a run: {}", worker, claim.status().ToString());
    }
    const auto until = Clock::now() + idle;
    MutexLock lock(mu_);
    while (!draining_ && !claiming_stopped_ && !(claim.ok() && wake_seq_ != seen) &&
           Clock::now() < until) {
      cv_.wait_until(lock.native(), until);
    }
  }
}

void WorkerPool::Execute(const std::string& worker, const storage::RunRecord& run) {
  const std::string& id = run.id;
  auto active = std::make_shared<ActiveRun>();
  {
    MutexLock lock(mu_);
    active_[id] = active;
    if (draining_) CancelLocked(active.get(), /*user=*/false);
  }
  hub_->Activate(id);
  spdlog::info("run {} RUNNING on {} (attempt {})", id, worker, run.attempts);
  if (options_.on_run_changed) options_.on_run_changed(run);

  // A CancelRun between the claim and the registration above reached only the
  // store: look once more.
  bool cancel_requested = run.cancel_requested;
  if (!cancel_requested) {
    StatusOr<storage::RunRecord> fresh = store_->GetRun(id);
    cancel_requested = fresh.ok() && fresh->cancel_requested;
  }
  if (cancel_requested) {
    MutexLock lock(mu_);
    CancelLocked(active.get(), /*user=*/true);
  }

  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
  if (!cancel_requested && options_.reuse_results && scene.ok() && scene->snapshot_interval <= 0 &&
      FinishFromTwin(worker, run)) {
    hub_->Deactivate(id);
    if (options_.on_run_changed) options_.on_run_changed(run);
    MutexLock lock(mu_);
    active_.erase(id);
    return;
  }
  RunAttempt::Options attempt_options;
  attempt_options.batch_samples = options_.batch_samples;
  attempt_options.batch_seconds = options_.batch_seconds;
  attempt_options.give_up = [this] {
    MutexLock lock(mu_);
    return draining_;
  };
  RunAttempt attempt(store_, hub_, run, attempt_options);
  // The run's folder (served by ReadRunFile): particles.csv at the end, and the
  // snapshots when the scene asks for them.
  const std::string run_dir = RunFolderPath(options_.snapshot_root, id);
  const std::string snapshot_dir =
      scene.ok() && scene->snapshot_interval > 0 ? run_dir : std::string();
  AttemptOutcome outcome;
  if (!scene.ok()) {
    outcome.status = scene.status();
  } else if (Status made = run_dir.empty() ? Status::Ok() : MakeRunDirectory(run_dir); !made.ok()) {
    outcome.status = made;
  } else if (options_.worker_command.empty()) {
    outcome = RunInThread(*scene, snapshot_dir, &attempt, active);
  } else {
    outcome = RunInProcess(worker, snapshot_dir, &attempt, active);
  }
  StopReasons stop;
  {
    // The engine has stopped: from here a cancel is too late (the run is no
    // longer running here when its final state becomes visible).
    MutexLock lock(mu_);
    stop.user_cancel = active->user_cancel;
    stop.drain = active->drain;
    active_.erase(id);
  }
  const bool terminal = attempt.Conclude(outcome, stop, CheckpointPath(id), worker);
  hub_->Deactivate(id);
  if (terminal && options_.on_run_changed) options_.on_run_changed(run);
}

AttemptOutcome WorkerPool::RunInThread(const engine::Scene& scene, const std::string& snapshot_dir,
                                       RunAttempt* attempt,
                                       const std::shared_ptr<ActiveRun>& active) {
  engine::RunOptions run_options;
  run_options.bed_cache_dir = options_.bed_cache_dir;
  run_options.snapshot_dir = snapshot_dir;
  run_options.progress_interval = options_.progress_interval;
  run_options.keep_samples = true;  // RunScene's end-of-run analysis needs them
  run_options.checkpoint_path = CheckpointPath(attempt->run().id);
  run_options.checkpoint_interval = options_.checkpoint_interval;
  run_options.cost_limits = options_.cost_limits;
  run_options.threads = options_.threads_per_run;
  engine::RunCallbacks callbacks;
  callbacks.cancel = &active->cancel;
  callbacks.checkpoint_and_stop = &active->checkpoint_and_stop;
  // A checkpoint may only cover samples that are durable in the store.
  callbacks.before_checkpoint = [&] { return attempt->Flush(); };
  callbacks.on_sample = [&](const engine::Sample& sample) {
    attempt->OnSample(sample);
    if (!attempt->storage_ok()) active->cancel.store(true, std::memory_order_relaxed);
  };
  callbacks.on_progress = [&](const engine::Progress& p) {
    if (attempt->OnProgress(p)) {
      MutexLock lock(mu_);
      CancelLocked(active.get(), /*user=*/true);
    }
    if (!attempt->storage_ok()) active->cancel.store(true, std::memory_order_relaxed);
  };
  engine::RunOutcome run;
  try {
    run = engine::RunScene(scene, run_options, callbacks);
  } catch (const std::exception& e) {
    run.status = Status::Internal(std::string("engine exception: ") + e.what());
  }
  AttemptOutcome outcome;
  outcome.status = run.status;
  if (run.status.ok() || run.status.code() == StatusCode::kDiverged) {
    outcome.summary_json = SummaryToJsonText(SummaryToProto(scene, run.summary));
  }
  const std::string path = ParticlesPath(RunFolderPath(options_.snapshot_root, attempt->run().id));
  if (run.status.ok() && !path.empty()) {  // as the worker process does
    if (Status st = engine::WriteParticlesCsv(path, run.final_state); !st.ok()) {
      spdlog::warn("run {}: {}", attempt->run().id, st.message());
    }
  }
  outcome.checkpointed_at_stop = run.summary.checkpointed_at_stop;
  outcome.resumed_from_step = run.summary.resumed_from_step;
  return outcome;
}

std::shared_ptr<WorkerSession> WorkerPool::OpenSession(const std::string& secret,
                                                       const std::string& snapshot_dir,
                                                       RunAttempt* attempt,
                                                       const std::shared_ptr<ActiveRun>& active) {
  const std::string& id = attempt->run().id;
  drum::v1::WorkAssignment assignment = MakeWorkAssignment(
      attempt->run().scene_json, options_.bed_cache_dir, snapshot_dir,
      ParticlesPath(RunFolderPath(options_.snapshot_root, id)), CheckpointPath(id),
      options_.checkpoint_interval, options_.progress_interval, options_.cost_limits);
  assignment.set_engine_threads(options_.threads_per_run);
  auto session = std::make_shared<WorkerSession>(secret, attempt, assignment);
  options_.sessions->Add(session);
  MutexLock lock(mu_);
  active->session = session;
  if (active->cancel.load(std::memory_order_relaxed)) session->RequestStop(!active->user_cancel);
  return session;
}

// The child is reaped here; a worker asked to stop gets kill_grace_seconds
// before it is killed (it polls its stop flag every step).
ChildExit WorkerPool::ReapWorker(const std::string& id, WorkerProcess* process,
                                 const ActiveRun& active) {
  std::optional<Clock::time_point> stop_seen;
  bool killed = false;
  std::optional<ChildExit> exit;
  while (!(exit = process->Poll()).has_value()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (!active.cancel.load(std::memory_order_relaxed) || killed) continue;
    if (!stop_seen) stop_seen = Clock::now();
    if (SecondsSince(*stop_seen) > options_.kill_grace_seconds) {
      spdlog::warn(
          "run {}: the worker (pid {}) did not stop within {} s of the request; killing it", id,
          process->pid(), options_.kill_grace_seconds);
      process->Kill(SIGKILL);
      killed = true;
    }
  }
  return *exit;
}

AttemptOutcome WorkerPool::OutcomeOfWorker(const std::string& id, pid_t pid, const ChildExit& exit,
                                           const std::optional<drum::v1::WorkerResult>& result,
                                           const ActiveRun& active) {
  AttemptOutcome outcome;
  if (result.has_value()) {
    outcome.status =
        Status(static_cast<StatusCode>(result->status_code()), result->status_message());
    outcome.summary_json = result->summary_json();
    outcome.checkpointed_at_stop = result->checkpointed_at_stop();
    outcome.resumed_from_step = result->resumed_from_step();
    outcome.stopped_by_signal = result->stopped_by_signal();
    if (exit.signalled || exit.code != 0) {
      spdlog::warn("run {}: the worker reported, then {}", id, DescribeExit(exit));
    }
    return outcome;
  }
  bool drain, user_cancel;
  {
    MutexLock lock(mu_);
    drain = active.drain;
    user_cancel = active.user_cancel;
  }
  const std::string death = "the worker process (pid " + std::to_string(pid) + ") " +
                            DescribeExit(exit) + " before it reported an outcome";
  if (user_cancel) {
    outcome.status = Status::Cancelled(death);
  } else if (drain) {
    outcome.status =
        Status::Cancelled(death + " (drained: the run continues from its last checkpoint)");
  } else {
    outcome.status = Status::Internal(death);
  }
  spdlog::warn("run {}: {}", id, death);
  return outcome;
}

AttemptOutcome WorkerPool::RunInProcess(const std::string& worker, const std::string& snapshot_dir,
                                        RunAttempt* attempt,
                                        const std::shared_ptr<ActiveRun>& active) {
  const std::string& id = attempt->run().id;
  const std::string secret = NewWorkerSecret();
  std::shared_ptr<WorkerSession> session = OpenSession(secret, snapshot_dir, attempt, active);
  WorkerProcess process;
  const Status started = process.Start(
      {options_.worker_command, "worker", "--server", options_.worker_address, "--run", id,
       "--name", worker},
      {"DRUMSIM_WORKER_SECRET=" + secret, "DRUMSIM_WORKER_PARENT_PID=" + std::to_string(getpid())});
  std::optional<ChildExit> exit;
  pid_t pid = -1;
  if (started.ok()) {
    DaemonMetrics::Get().WorkerStarted();
    pid = process.pid();
    spdlog::debug("run {}: worker process {} started", id, pid);
    exit = ReapWorker(id, &process, *active);
  }
  if (!started.ok() || exit->signalled || exit->code != 0) DaemonMetrics::Get().WorkerFailed();
  // The worker's stream ends with the process; wait for its last messages.
  std::optional<drum::v1::WorkerResult> result = session->Close(10.0);
  session->Abandon();
  options_.sessions->Remove(id);
  {
    MutexLock lock(mu_);
    active->session.reset();
  }
  if (!started.ok()) {
    AttemptOutcome outcome;
    outcome.status = started;
    return outcome;
  }
  return OutcomeOfWorker(id, pid, *exit, result, *active);
}

}  // namespace drum::server
