// Over 600 lines: one state machine (submit as job arrays, poll, reap, requeue
// from checkpoints, and the restart reconciliation) over one job table under
// one mutex; the steps share the Job records and the lock, so a split would
// expose the table and its locking to other files.
#include "server/exec/slurm/slurm_executor.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <system_error>
#include <utility>

#include "engine/scene.h"
#include "server/records/run_files.h"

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

std::string ReadFirstLine(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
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
  const double minutes =
      std::ceil(particle_steps / kSlurmParticleStepsPerSecond * kSlurmTimeMargin / 60.0);
  if (minutes > 525600) return 525600;  // a year: Slurm's own limits take over from there
  return std::max<int64_t>(kSlurmMinMinutes, static_cast<int64_t>(minutes));
}

SlurmExecutor::SlurmExecutor(storage::RunStore* store, RunHub* hub, Options options)
    : store_(store), hub_(hub), options_(std::move(options)), cli_(options_.cli) {}

SlurmExecutor::~SlurmExecutor() { Drain(); }

SlurmExecutor::IndexFile::~IndexFile() {
  std::error_code ec;
  std::filesystem::remove(path, ec);
}

void SlurmExecutor::Start(const storage::RequeueReport& restart) {
  {
    MutexLock lock(mu_);
    if (started_) return;
    started_ = true;
  }
  restart_ = restart;
  thread_ = std::thread([this] { Loop(); });
}

bool SlurmExecutor::Reconciled() const {
  MutexLock lock(mu_);
  return reconciled_;
}

void SlurmExecutor::Notify() {
  {
    MutexLock lock(mu_);
    ++wake_seq_;
  }
  cv_.notify_all();
}

bool SlurmExecutor::Cancel(const std::string& run_id) {
  std::shared_ptr<WorkerSession> session;
  {
    MutexLock lock(mu_);
    auto it = jobs_.find(run_id);
    if (it == jobs_.end()) return false;
    it->second->user_cancel = true;
    if (!it->second->cancel_requested_at) it->second->cancel_requested_at = Clock::now();
    session = it->second->session;
    ++wake_seq_;
  }
  cv_.notify_all();
  // Sent now if the worker is attached, else with its assignment. Outside mu_:
  // the session's attach hook takes mu_ while holding the session's lock.
  if (session) session->RequestStop(/*checkpoint=*/false);
  return true;
}

void SlurmExecutor::StopSubmitting() {
  MutexLock lock(submit_mu_);
  submitting_ = false;
}

void SlurmExecutor::Drain() {
  StopSubmitting();
  std::vector<std::pair<std::shared_ptr<WorkerSession>, bool>> stops;
  {
    MutexLock lock(mu_);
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
  MutexLock lock(mu_);
  return static_cast<int>(jobs_.size());
}

std::string SlurmExecutor::CheckpointPath(const std::string& run_id) const {
  return options_.checkpoint_dir.empty() ? std::string()
                                         : options_.checkpoint_dir + "/" + run_id + ".ckpt";
}

void SlurmExecutor::ControllerStatus(const Status& s) {
  if (s.ok()) {
    if (controller_down_) spdlog::info("slurm: the controller answers again");
    controller_down_ = false;
    backoff_ = 0;
    return;
  }
  if (!controller_down_) {
    spdlog::warn("slurm: {} (retrying with backoff up to {} s; runs are not failed for this)",
                 s.message(), options_.max_backoff);
  }
  controller_down_ = true;
  backoff_ = backoff_ <= 0 ? std::min(options_.poll_interval, options_.max_backoff)
                           : std::min(2 * backoff_, options_.max_backoff);
}

std::shared_ptr<SlurmExecutor::Job> SlurmExecutor::NewJob(const storage::RunRecord& run,
                                                          const std::string& secret_file,
                                                          const std::string& secret,
                                                          int64_t stored_samples) {
  const std::string id = run.id;
  auto job = std::make_shared<Job>();
  job->run = run;
  job->secret_file = secret_file;
  RunAttempt::Options attempt_options;
  attempt_options.give_up = [this] {
    MutexLock lock(mu_);
    return draining_;
  };
  job->attempt = std::make_unique<RunAttempt>(store_, hub_, run, attempt_options);
  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
  // The run's folder in the shared directory: particles.csv at the end, and the
  // snapshots when the scene asks for them (served by ReadRunFile).
  const std::string run_dir = RunFolderPath(options_.snapshot_root, id);
  const std::string snapshot_dir =
      scene.ok() && scene->snapshot_interval > 0 ? run_dir : std::string();
  if (!run_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(run_dir, ec);
  }
  drum::v1::WorkAssignment assignment =
      MakeWorkAssignment(run.scene_json, options_.bed_cache_dir, snapshot_dir,
                         ParticlesPath(run_dir), CheckpointPath(id), options_.checkpoint_interval,
                         options_.progress_interval, options_.cost_limits);
  assignment.set_stored_samples(stored_samples);
  assignment.set_engine_threads(options_.threads_per_run);
  job->session = std::make_shared<WorkerSession>(secret, job->attempt.get(), assignment);
  // The worker's hello: its job has started. It may come before sbatch has
  // returned here; it then waits until the job id is recorded.
  std::weak_ptr<Job> weak = job;
  job->session->SetOnAttach([this, weak, id]() -> Status {
    std::shared_ptr<Job> j = weak.lock();
    if (!j) return Status::FailedPrecondition("the attempt has ended");
    std::string job_id;
    {
      const auto until = Clock::now() + std::chrono::seconds(30);
      MutexLock lock(mu_);
      while (j->job_id.empty() && !j->gone && Clock::now() < until) {
        cv_.wait_until(lock.native(), until);
      }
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
    MutexLock lock(mu_);
    jobs_[id] = job;
  }
  hub_->Activate(id);
  options_.sessions->Add(job->session);
  return job;
}

void SlurmExecutor::DropJob(const std::shared_ptr<Job>& job) {
  const std::string& id = job->run.id;
  {
    MutexLock lock(mu_);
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
}

bool SlurmExecutor::ListReconcileRuns(ReconcileRuns* out) {
  StatusOr<std::vector<storage::RunRecord>> listed = store_->ListSlurmRuns();
  if (!listed.ok()) {
    spdlog::error("slurm: cannot list the runs in Slurm: {}", listed.status().ToString());
    return false;
  }
  out->in_slurm = std::move(*listed);
  for (const auto* ids : {&restart_.cancelled, &restart_.failed}) {
    for (const std::string& id : *ids) {
      StatusOr<storage::RunRecord> r = store_->GetRun(id);
      if (r.ok() && !r->slurm_job_id.empty()) out->ended.push_back(*r);
    }
  }
  out->counted.insert(restart_.requeued.begin(), restart_.requeued.end());
  for (const auto* list : {&out->in_slurm, &out->ended}) {
    for (const storage::RunRecord& r : *list) {
      out->names.insert("drumsim-" + r.id);
      if (!r.sweep_id.empty()) out->names.insert("drumsim-" + r.sweep_id);
      out->recorded.insert(r.slurm_job_id);
    }
  }
  return true;
}

bool SlurmExecutor::AskSlurm(const ReconcileRuns& runs, std::map<std::string, SlurmJobInfo>* ours,
                             std::map<std::string, SlurmJobInfo>* state) {
  if (!runs.names.empty()) {
    StatusOr<std::map<std::string, SlurmJobInfo>> q =
        cli_.QueueByName(std::vector<std::string>(runs.names.begin(), runs.names.end()));
    if (!q.ok()) {
      ControllerStatus(q.status());
      return false;
    }
    *ours = std::move(*q);
  }
  for (const auto* list : {&runs.in_slurm, &runs.ended}) {
    for (const storage::RunRecord& r : *list) {
      auto it = ours->find(r.slurm_job_id);
      if (it != ours->end()) {
        (*state)[r.slurm_job_id] = it->second;
        continue;
      }
      StatusOr<SlurmJobInfo> shown = cli_.Show(r.slurm_job_id);
      if (shown.ok()) {
        (*state)[r.slurm_job_id] = *shown;
      } else if (shown.status().code() == StatusCode::kNotFound) {
        SlurmJobInfo gone;
        gone.id = r.slurm_job_id;
        gone.state = "VANISHED";
        gone.reason = "the job left squeue and scontrol without a trace";
        (*state)[r.slurm_job_id] = gone;
      } else {
        ControllerStatus(shown.status());
        return false;
      }
    }
  }
  ControllerStatus(Status::Ok());
  return true;
}

std::map<std::string, std::shared_ptr<SlurmExecutor::IndexFile>> SlurmExecutor::ReadIndexFiles(
    std::vector<std::shared_ptr<IndexFile>>* all) const {
  std::map<std::string, std::shared_ptr<IndexFile>> index_of_run;
  std::error_code ec;
  for (const auto& entry :
       std::filesystem::directory_iterator(options_.shared_dir + "/arrays", ec)) {
    if (entry.path().extension() != ".index") continue;
    auto file = std::make_shared<IndexFile>();
    file->path = entry.path().string();
    all->push_back(file);
    std::ifstream in(file->path);
    for (std::string line; std::getline(in, line);) {
      const size_t a = line.find('\t');
      const size_t b = a == std::string::npos ? a : line.find('\t', a + 1);
      if (b != std::string::npos) index_of_run[line.substr(a + 1, b - a - 1)] = file;
    }
  }
  return index_of_run;
}

void SlurmExecutor::ReattachOrEnd(
    const storage::RunRecord& r, const SlurmJobInfo& info, bool counted,
    const std::map<std::string, std::shared_ptr<IndexFile>>& index_of_run,
    std::vector<std::string>* cancel) {
  std::error_code ec;
  const std::string secret_file =
      options_.shared_dir + "/secrets/" + r.id + "-" + std::to_string(r.attempts) + ".secret";
  if (!IsFinishedSlurmState(info.state)) {
    const std::string secret = ReadFirstLine(secret_file);
    if (!secret.empty()) {
      std::shared_ptr<Job> job = NewJob(r, secret_file, secret, store_->SampleCount(r.id));
      {
        MutexLock lock(mu_);
        job->job_id = r.slurm_job_id;
        if (r.slurm_job_id.find('_') != std::string::npos)
          job->array_id = SlurmBaseJobId(r.slurm_job_id);
        auto idx = index_of_run.find(r.id);
        if (idx != index_of_run.end()) job->index = idx->second;
      }
      spdlog::info("run {}: reattached to its Slurm job {} ({}); {}", r.id, r.slurm_job_id,
                   info.state,
                   info.state == "PENDING" ? "its worker starts later" : "its worker reconnects");
      return;
    }
    spdlog::warn("run {}: its Slurm job {} is {} but the attempt's secret {} is gone: scancel",
                 r.id, r.slurm_job_id, info.state, secret_file);
    cancel->push_back(r.slurm_job_id);
  }
  std::filesystem::remove(secret_file, ec);
  std::string reason = "Slurm job " + r.slurm_job_id + " ended " + info.state;
  if (!info.reason.empty() && info.reason != "None") reason += " (reason " + info.reason + ")";
  if (!info.exit_code.empty()) reason += ", exit code " + info.exit_code;
  reason += " while the daemon was down, before its worker reported a result";
  if (!IsFinishedSlurmState(info.state))
    reason = "Slurm job " + r.slurm_job_id + " could not be taken back";
  // A job that ended without a report lost its run's progress (counted
  // once: RequeueInterrupted may have counted the crash already); one taken
  // away alive only lost its place in Slurm's queue.
  const bool interruption = IsFinishedSlurmState(info.state) && !counted;
  StatusOr<storage::RunState> next =
      store_->EndSlurmJob(r.id, interruption, reason, options_.max_interruptions);
  if (!next.ok()) {
    spdlog::error("run {}: cannot requeue after the restart: {}", r.id, next.status().ToString());
    return;
  }
  spdlog::info("run {} {} ({}{})", r.id, storage::RunStateName(*next), reason,
               interruption ? ", counted as an interruption" : "");
  if (storage::IsTerminal(*next)) {
    if (!CheckpointPath(r.id).empty()) std::filesystem::remove(CheckpointPath(r.id), ec);
    if (options_.on_run_changed) options_.on_run_changed(r);
  }
}

bool SlurmExecutor::TryReconcile() {
  ReconcileRuns runs;
  // A store error: nothing to reconcile with (runs stay as they are).
  if (!ListReconcileRuns(&runs)) return true;
  // Questions only first: a controller that does not answer changes nothing.
  std::map<std::string, SlurmJobInfo> ours;   // our jobs Slurm knows, by job id
  std::map<std::string, SlurmJobInfo> state;  // by recorded job id
  if (!AskSlurm(runs, &ours, &state)) return false;

  // Then the changes. The arrays' index files are kept for the elements that
  // are reattached; the others go when `all_index_files` does.
  std::vector<std::shared_ptr<IndexFile>> all_index_files;
  const std::map<std::string, std::shared_ptr<IndexFile>> index_of_run =
      ReadIndexFiles(&all_index_files);
  std::vector<std::string> cancel;
  for (const auto& [id, info] : ours) {
    if (runs.recorded.count(id) == 0 && !IsFinishedSlurmState(info.state)) {
      spdlog::warn(
          "slurm: job {} ({}) is ours but no run records it (a submission cut off by the crash): "
          "scancel",
          id, info.name);
      cancel.push_back(id);
    }
  }
  for (const storage::RunRecord& r : runs.ended) {
    if (!IsFinishedSlurmState(state[r.slurm_job_id].state)) {
      spdlog::info("run {} is {}: scancel of its Slurm job {}", r.id,
                   storage::RunStateName(r.state), r.slurm_job_id);
      cancel.push_back(r.slurm_job_id);
    }
  }
  for (const storage::RunRecord& r : runs.in_slurm) {
    ReattachOrEnd(r, state[r.slurm_job_id], runs.counted.count(r.id) != 0, index_of_run, &cancel);
  }
  if (!cancel.empty()) {
    Status c = cli_.Cancel(cancel);
    if (!c.ok()) spdlog::warn("slurm: scancel after the restart: {}", c.message());
  }
  return true;
}

void SlurmExecutor::Loop() {
  while (true) {
    bool draining, reconciled;
    uint64_t seen;
    {
      MutexLock lock(mu_);
      draining = draining_;
      reconciled = reconciled_;
      seen = wake_seq_;
    }
    if (draining) break;
    if (!reconciled) {
      // Nothing is submitted before the previous daemon's jobs are known.
      if (Clock::now() >= next_reconcile_) {
        const bool done = TryReconcile();
        if (done) {
          MutexLock lock(mu_);
          reconciled_ = true;
        } else {
          next_reconcile_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                               std::chrono::duration<double>(backoff_));
        }
      }
      const auto until = Clock::now() + std::chrono::milliseconds(100);
      MutexLock lock(mu_);
      while (!draining_ && Clock::now() < until) cv_.wait_until(lock.native(), until);
      continue;
    }
    // The queue is looked at when woken (CreateRun), else once a second; while
    // the controller does not answer, only after the backoff.
    const bool woken = seen != last_seen_seq_;
    last_seen_seq_ = seen;
    if (Clock::now() >= next_submit_ || (woken && !controller_down_)) SubmitQueued();
    if (Clock::now() >= next_poll_) Poll();
    Reap();
    const auto until = Clock::now() + std::chrono::milliseconds(100);
    MutexLock lock(mu_);
    while (!draining_ && wake_seq_ == seen && Clock::now() < until) {
      cv_.wait_until(lock.native(), until);
    }
  }
  // A run claimed but not submitted goes back to the queue.
  if (carry_) {
    store_->RequeueDrained(carry_->id);
    carry_.reset();
  }
  // Drain: running workers were asked to checkpoint and stop; pending jobs are
  // cancelled now; after drain_timeout every job left is cancelled.
  const auto drain_start = Clock::now();
  while (true) {
    std::vector<std::shared_ptr<Job>> jobs;
    {
      MutexLock lock(mu_);
      for (auto& [id, job] : jobs_) jobs.push_back(job);
    }
    if (jobs.empty()) break;
    const bool late = SecondsSince(drain_start) > options_.drain_timeout;
    std::vector<std::shared_ptr<Job>> to_cancel;
    for (const std::shared_ptr<Job>& job : jobs) {
      if (!job->scancelled && (late || !job->session->ever_attached())) to_cancel.push_back(job);
    }
    if (!to_cancel.empty()) {
      CancelJobs(to_cancel);
      for (const auto& job : to_cancel) {
        job->scancelled = true;  // tried once; a drain does not wait for the controller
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

std::vector<std::string> SlurmExecutor::SbatchArgs(const std::vector<storage::RunRecord>& runs,
                                                   const std::string& secret_file,
                                                   const std::string& index_file) const {
  const bool array = !index_file.empty();
  int64_t minutes = options_.time_minutes;
  if (minutes <= 0) {
    for (const storage::RunRecord& run : runs) {
      StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
      minutes = std::max(
          minutes,
          SlurmTimeMinutes(scene.ok() ? engine::EstimateSceneCost(*scene).particle_steps : 0));
    }
  }
  const std::string name = array ? runs.front().sweep_id : runs.front().id;
  std::vector<std::string> args = {
      "--job-name=drumsim-" + name,
      "--time=" + std::to_string(minutes),
      // B: the batch shell itself, which is the worker (exec): it checkpoints
      // and stops 60 s before the limit, and the run continues in a new job.
      "--signal=B:USR1@60",
      "--output=" + options_.shared_dir + "/logs/" + name + (array ? "-%A_%a.out" : "-%j.out"),
  };
  if (array) {
    std::string spec = "--array=0-" + std::to_string(runs.size() - 1);
    if (options_.max_concurrent > 0) spec += "%" + std::to_string(options_.max_concurrent);
    args.push_back(spec);
  }
  if (options_.threads_per_run > 1) {
    args.push_back("--cpus-per-task=" + std::to_string(options_.threads_per_run));
  }
  if (!options_.partition.empty()) args.push_back("--partition=" + options_.partition);
  if (!options_.account.empty()) args.push_back("--account=" + options_.account);
  for (const std::string& a : options_.extra_args) args.push_back(a);
  std::string wrap = "exec " + ShellQuote(options_.worker_command) + " worker --server " +
                     ShellQuote(options_.advertise);
  if (array) {
    wrap += " --array-index " + ShellQuote(index_file);
  } else {
    wrap += " --run " + ShellQuote(runs.front().id) + " --secret-file " + ShellQuote(secret_file);
  }
  if (options_.reconnect_timeout > 0) {
    std::ostringstream t;
    t << options_.reconnect_timeout;
    wrap += " --reconnect-timeout " + t.str();
  }
  if (!options_.worker_ca_file.empty()) wrap += " --ca " + ShellQuote(options_.worker_ca_file);
  args.push_back("--wrap=" + wrap);
  return args;
}

void SlurmExecutor::SubmitQueued() {
  MutexLock submit_lock(submit_mu_);
  if (!submitting_) return;
  auto claim = [this]() -> StatusOr<std::optional<storage::RunRecord>> {
    if (carry_) {
      std::optional<storage::RunRecord> c = std::move(carry_);
      carry_.reset();
      return c;
    }
    return store_->ClaimNextQueued("slurm");
  };
  while (true) {
    {
      MutexLock lock(mu_);
      if (draining_) return;
      if (options_.max_concurrent > 0 && !carry_) {
        int singles = 0;
        for (const auto& [id, job] : jobs_)
          singles += job->array_id.empty() && job->index == nullptr ? 1 : 0;
        if (singles >= options_.max_concurrent) {
          next_submit_ = Clock::now() + std::chrono::seconds(1);
          return;
        }
      }
    }
    StatusOr<std::optional<storage::RunRecord>> first = claim();
    if (!first.ok() || !first->has_value()) {
      if (!first.ok()) spdlog::warn("slurm: cannot claim a run: {}", first.status().ToString());
      next_submit_ = Clock::now() + std::chrono::seconds(1);
      return;
    }
    std::vector<storage::RunRecord> group = {std::move(**first)};
    // The sweep's next points in the queue join its array; the first run of
    // anything else ends the group and starts the next one.
    if (!group.front().sweep_id.empty()) {
      while (group.size() < kSlurmMaxArrayElements) {
        StatusOr<std::optional<storage::RunRecord>> next = store_->ClaimNextQueued("slurm");
        if (!next.ok() || !next->has_value()) break;
        if ((*next)->sweep_id != group.front().sweep_id) {
          carry_ = std::move(**next);
          break;
        }
        group.push_back(std::move(**next));
      }
    }
    Status s = Submit(group);
    if (!s.ok()) {
      ControllerStatus(s);
      next_submit_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(backoff_));
      return;
    }
  }
}

Status SlurmExecutor::Submit(const std::vector<storage::RunRecord>& runs) {
  const bool array = runs.size() > 1;
  Status w = MakePrivateDir(options_.shared_dir + "/secrets");
  if (w.ok()) w = MakePrivateDir(options_.shared_dir + "/logs");
  if (w.ok() && array) w = MakePrivateDir(options_.shared_dir + "/arrays");
  std::vector<std::shared_ptr<Job>> jobs;
  std::string index_text;
  for (size_t k = 0; k < runs.size() && w.ok(); ++k) {
    const storage::RunRecord& run = runs[k];
    // Per attempt: a late worker of an earlier job of this run cannot read it.
    const std::string secret_file =
        options_.shared_dir + "/secrets/" + run.id + "-" + std::to_string(run.attempts) + ".secret";
    const std::string secret = NewWorkerSecret();
    w = WritePrivateFile(secret_file, secret);
    if (w.ok()) jobs.push_back(NewJob(run, secret_file, secret, 0));
    index_text += std::to_string(k) + "\t" + run.id + "\t" + secret_file + "\n";
  }
  std::shared_ptr<IndexFile> index;
  if (w.ok() && array) {
    index = std::make_shared<IndexFile>();
    index->path = options_.shared_dir + "/arrays/" + runs.front().sweep_id + "-" +
                  NewWorkerSecret().substr(0, 8) + ".index";
    w = WritePrivateFile(index->path, index_text);
  }
  StatusOr<std::string> job_id = w.ok()
                                     ? cli_.Submit(SbatchArgs(runs, jobs.front()->secret_file,
                                                              index ? index->path : std::string()))
                                     : StatusOr<std::string>(w);
  if (!job_id.ok()) {
    for (const auto& job : jobs) DropJob(job);
    for (const storage::RunRecord& run : runs) {
      Status back = store_->RequeueDrained(run.id);
      if (!back.ok())
        spdlog::error("run {}: cannot put it back in the queue: {}", run.id, back.ToString());
    }
    return Status::Unavailable(
        "cannot submit " +
        (array ? "the points of sweep " + runs.front().sweep_id : "run " + runs.front().id) + ": " +
        job_id.status().message());
  }
  ControllerStatus(Status::Ok());
  for (size_t k = 0; k < jobs.size(); ++k) {
    const std::shared_ptr<Job>& job = jobs[k];
    const std::string id = job->run.id;
    const std::string element = array ? *job_id + "_" + std::to_string(k) : *job_id;
    Status recorded = store_->SetSlurmJob(id, element);
    if (!recorded.ok()) {
      spdlog::error("run {}: cannot record its Slurm job {}: {}; scancel", id, element,
                    recorded.ToString());
      cli_.Cancel(element);
      DropJob(job);
      Status back = store_->RequeueDrained(id);
      if (!back.ok())
        spdlog::error("run {}: cannot put it back in the queue: {}", id, back.ToString());
      continue;
    }
    {
      MutexLock lock(mu_);
      job->job_id = element;
      if (array) job->array_id = *job_id;
      job->index = index;
    }
    spdlog::info("run {} QUEUED in Slurm as job {} (attempt {})", id, element, job->run.attempts);
  }
  cv_.notify_all();
  if (array) {
    spdlog::info("sweep {}: {} points submitted as Slurm job array {} (--array=0-{}{})",
                 runs.front().sweep_id, runs.size(), *job_id, runs.size() - 1,
                 options_.max_concurrent > 0 ? "%" + std::to_string(options_.max_concurrent) : "");
  }
  // A cancel that reached only the store between the claim and here.
  for (const auto& job : jobs) {
    StatusOr<storage::RunRecord> fresh = store_->GetRun(job->run.id);
    if (fresh.ok() && fresh->cancel_requested) Cancel(job->run.id);
  }
  return Status::Ok();
}

Status SlurmExecutor::CancelJobs(const std::vector<std::shared_ptr<Job>>& jobs) {
  std::map<std::string, size_t> open_elements;  // array id -> its elements still here
  {
    MutexLock lock(mu_);
    for (const auto& [id, job] : jobs_) {
      if (!job->array_id.empty()) ++open_elements[job->array_id];
    }
  }
  std::map<std::string, size_t> asked;
  for (const auto& job : jobs) {
    if (!job->array_id.empty()) ++asked[job->array_id];
  }
  std::vector<std::string> ids;
  std::set<std::string> whole;
  for (const auto& [array, n] : asked) {
    if (n == open_elements[array]) {
      whole.insert(array);
      ids.push_back(array);
    }
  }
  for (const auto& job : jobs) {
    if (job->job_id.empty() || whole.count(job->array_id) > 0) continue;
    ids.push_back(job->job_id);
  }
  Status c = cli_.Cancel(ids);
  if (c.ok()) {
    for (const auto& job : jobs) job->scancelled = true;
  }
  return c;
}

void SlurmExecutor::Poll() {
  std::vector<std::shared_ptr<Job>> jobs;
  {
    MutexLock lock(mu_);
    for (auto& [id, job] : jobs_) {
      if (!job->job_id.empty() && !job->ended_at) jobs.push_back(job);
    }
  }
  auto schedule = [this](double seconds) {
    next_poll_ = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                    std::chrono::duration<double>(seconds));
  };
  if (jobs.empty()) {
    schedule(options_.poll_interval);
    return;
  }
  // One squeue for every job and array: an array by its array job id (-r
  // lists its elements).
  std::set<std::string> ids;
  for (const auto& j : jobs) ids.insert(SlurmBaseJobId(j->job_id));
  StatusOr<std::map<std::string, SlurmJobInfo>> queue =
      cli_.Queue(std::vector<std::string>(ids.begin(), ids.end()));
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
    MutexLock lock(mu_);
    for (auto& [id, job] : jobs_) jobs.push_back(job);
  }
  ScancelRequested(jobs);
  for (const std::shared_ptr<Job>& job : jobs) ReapJob(job);
}

void SlurmExecutor::ScancelRequested(const std::vector<std::shared_ptr<Job>>& jobs) {
  // Pending jobs to scancel, gathered so that a sweep's cancel is one call.
  std::vector<std::shared_ptr<Job>> to_cancel;
  bool wait_for_more = false;
  for (const std::shared_ptr<Job>& job : jobs) {
    bool user_cancel;
    std::optional<Clock::time_point> asked_at;
    {
      MutexLock lock(mu_);
      user_cancel = job->user_cancel;
      asked_at = job->cancel_requested_at;
    }
    if (!user_cancel || job->scancelled || job->job_id.empty()) continue;
    if (asked_at && SecondsSince(*asked_at) < kSlurmCancelCoalesceSeconds) {
      wait_for_more = true;
    } else {
      to_cancel.push_back(job);  // pending, or running (scancelled with its array)
    }
  }
  if (!wait_for_more && !to_cancel.empty()) {
    // Running elements are scancelled only with their whole array; alone they
    // stop through their session (and are scancelled after cancel_grace).
    std::vector<std::shared_ptr<Job>> pending;
    std::map<std::string, size_t> per_array;
    for (const auto& job : to_cancel) {
      if (!job->array_id.empty()) ++per_array[job->array_id];
    }
    std::map<std::string, size_t> open_elements;
    {
      MutexLock lock(mu_);
      for (const auto& [id, job] : jobs_) {
        if (!job->array_id.empty()) ++open_elements[job->array_id];
      }
    }
    for (const auto& job : to_cancel) {
      const bool whole_array =
          !job->array_id.empty() && per_array[job->array_id] == open_elements[job->array_id];
      if (!job->session->ever_attached() || whole_array) pending.push_back(job);
    }
    if (!pending.empty()) {
      Status c = CancelJobs(pending);
      if (!c.ok()) ControllerStatus(c);  // tried again at the next pass
    }
  }
}

void SlurmExecutor::ReapJob(const std::shared_ptr<Job>& job) {
  bool user_cancel, drain;
  {
    MutexLock lock(mu_);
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
      if (SecondsSince(*job->stream_end_at) < 2 * options_.poll_interval + 2) return;
    }
    Finish(job);
    return;
  }
  if ((user_cancel || drain) && !attached) {
    // Pending (or not yet started): nothing to checkpoint. Scancelled by
    // ScancelRequested (a user's cancel) or by the drain loop.
    if (job->scancelled) Finish(job);
    return;
  }
  if (user_cancel && attached && !job->scancelled) {
    if (!job->cancel_at) job->cancel_at = Clock::now();
    if (SecondsSince(*job->cancel_at) > options_.cancel_grace) {
      spdlog::warn("run {}: the worker of Slurm job {} did not stop within {} s; scancel",
                   job->run.id, job->job_id, options_.cancel_grace);
      if (cli_.Cancel(job->job_id).ok()) job->scancelled = true;
    }
  }
  if (job->ended_at && (!attached || SecondsSince(*job->ended_at) > options_.result_grace))
    Finish(job);
}

void SlurmExecutor::Finish(const std::shared_ptr<Job>& job) {
  const std::string& id = job->run.id;
  std::optional<drum::v1::WorkerResult> result =
      job->session->Close(job->session->ever_attached() ? 1.0 : 0.0);
  job->session->Abandon();
  options_.sessions->Remove(id);
  std::error_code ec;
  std::filesystem::remove(job->secret_file, ec);
  StopReasons stop;
  {
    MutexLock lock(mu_);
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
    outcome.status =
        Status(static_cast<StatusCode>(result->status_code()), result->status_message());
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
