#include "server/worker_pool.h"

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <utility>

#include "engine/analysis/run_analysis.h"
#include "engine/checkpoint.h"
#include "engine/run_driver.h"
#include "engine/scene.h"
#include "server/run_conversion.h"

namespace drum::server {

namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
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
    std::lock_guard<std::mutex> lock(mu_);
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
}

bool WorkerPool::FinishFromTwin(const std::string& worker, const storage::RunRecord& run) {
  if (store_->SampleCount(run.id) != 0) return false;
  StatusOr<std::optional<storage::RunRecord>> twin =
      store_->FindSucceededTwin(run.id, run.scene_json, engine::BuildIdentity());
  if (!twin.ok() || !twin->has_value()) return false;
  const storage::RunRecord& from = **twin;
  nlohmann::json summary = nlohmann::json::parse(from.summary_json, nullptr, /*allow_exceptions=*/false);
  if (!summary.is_object()) return false;
  summary["reused_from_run"] = from.id;
  Status copied = store_->CopySamples(from.id, run.id);
  if (!copied.ok()) {
    spdlog::warn("run {}: cannot reuse run {}'s samples ({}); computing it", run.id, from.id, copied.ToString());
    store_->DeleteSamplesFrom(run.id, 0);
    return false;
  }
  Status s = store_->FinishRun(run.id, storage::RunState::kSucceeded, "", summary.dump());
  if (!s.ok()) {
    spdlog::error("run {}: cannot record SUCCEEDED: {}", run.id, s.ToString());
    return false;
  }
  spdlog::info("run {} SUCCEEDED on {} (identical to run {}: same scene and build; its samples and "
               "summary reused, nothing recomputed)", run.id, worker, from.id);
  return true;
}

std::string WorkerPool::CheckpointPath(const std::string& run_id) const {
  return options_.checkpoint_dir.empty() ? std::string() : options_.checkpoint_dir + "/" + run_id + ".ckpt";
}

bool WorkerPool::Cancel(const std::string& run_id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = active_.find(run_id);
  if (it == active_.end()) return false;
  CancelLocked(it->second.get(), /*user=*/true);
  return true;
}

void WorkerPool::Drain() {
  {
    std::lock_guard<std::mutex> lock(mu_);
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
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(active_.size());
}

void WorkerPool::WorkerLoop(int index) {
  const std::string worker = options_.name_prefix + "-" + std::to_string(index);
  const auto idle = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.idle_poll_seconds));
  while (true) {
    uint64_t seen;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (draining_) return;
      seen = wake_seq_;
    }
    StatusOr<std::optional<storage::RunRecord>> claim = store_->ClaimNextQueued(worker);
    if (claim.ok() && claim->has_value()) {
      Execute(worker, **claim);
      continue;
    }
    if (!claim.ok()) {
      spdlog::warn("{}: cannot claim a run: {}", worker, claim.status().ToString());
    }
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_for(lock, idle, [&] { return draining_ || (claim.ok() && wake_seq_ != seen); });
  }
}

void WorkerPool::Execute(const std::string& worker, const storage::RunRecord& run) {
  const std::string& id = run.id;
  auto active = std::make_shared<ActiveRun>();
  {
    std::lock_guard<std::mutex> lock(mu_);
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
    std::lock_guard<std::mutex> lock(mu_);
    CancelLocked(active.get(), /*user=*/true);
  }

  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json);
  if (!cancel_requested && options_.reuse_results && scene.ok() && scene->snapshot_interval <= 0 &&
      FinishFromTwin(worker, run)) {
    hub_->Deactivate(id);
    if (options_.on_run_changed) options_.on_run_changed(run);
    std::lock_guard<std::mutex> lock(mu_);
    active_.erase(id);
    return;
  }
  const std::string checkpoint_path = CheckpointPath(id);
  engine::RunOutcome outcome;
  Status storage_error;
  std::vector<engine::Sample> batch;
  std::string replay_warning;  // set when a restart did not reproduce the stored samples
  if (!scene.ok()) {
    outcome.status = scene.status();
  } else {
    engine::RunOptions run_options;
    run_options.bed_cache_dir = options_.bed_cache_dir;
    if (scene->snapshot_interval > 0 && !options_.snapshot_root.empty()) {
      run_options.snapshot_dir = options_.snapshot_root + "/" + id;
    }
    run_options.progress_interval = options_.progress_interval;
    run_options.keep_samples = true;  // RunScene's end-of-run analysis needs them
    run_options.checkpoint_path = checkpoint_path;
    run_options.checkpoint_interval = options_.checkpoint_interval;
    run_options.cost_limits = options_.cost_limits;

    // A restarted run reproduces the samples stored by its earlier attempt
    // (deterministic engine) and the store keeps those (INSERT OR IGNORE). Check
    // that it really does: at the first sample that differs (another build, or
    // a changed bed cache), the stored series from there on is replaced, so the
    // store never holds a mix of two trajectories.
    std::vector<engine::Sample> earlier;
    if (run.attempts > 1) {
      StatusOr<std::vector<engine::Sample>> stored = store_->ReadSamples(id, 0, 0);
      if (stored.ok()) earlier = std::move(*stored);
    }
    bool replay_checked = earlier.empty();
    auto same = [](const engine::Sample& a, const engine::Sample& b) {
      auto eq = [](double x, double y) { return x == y || (std::isnan(x) && std::isnan(y)); };
      return a.step == b.step && eq(a.time, b.time) && eq(a.kinetic_translational, b.kinetic_translational) &&
             eq(a.kinetic_rotational, b.kinetic_rotational) && eq(a.kinetic_rigid, b.kinetic_rigid) &&
             eq(a.potential, b.potential) && eq(a.com_x, b.com_x) && eq(a.com_y, b.com_y) &&
             eq(a.com_z, b.com_z) && eq(a.surface_angle, b.surface_angle);
    };
    Clock::time_point last_flush = Clock::now();
    auto flush = [&] {
      last_flush = Clock::now();
      if (batch.empty() || !storage_error.ok()) return;
      Status s = store_->AppendSamples(id, batch);
      if (!s.ok()) {
        storage_error = s;
        active->cancel.store(true, std::memory_order_relaxed);
        spdlog::error("run {}: cannot store samples: {}", id, s.ToString());
      } else {
        hub_->SetPersisted(id, batch.back().index + 1);
      }
      batch.clear();
    };
    engine::RunCallbacks callbacks;
    callbacks.cancel = &active->cancel;
    callbacks.checkpoint_and_stop = &active->checkpoint_and_stop;
    // A checkpoint may only cover samples that are durable in the store.
    callbacks.before_checkpoint = [&] {
      flush();
      return storage_error.ok();
    };
    callbacks.on_sample = [&](const engine::Sample& sample) {
      if (!replay_checked) {
        const size_t k = static_cast<size_t>(sample.index);
        if (k >= earlier.size()) {
          replay_checked = true;
        } else if (!same(sample, earlier[k])) {
          replay_checked = true;
          Status d = store_->DeleteSamplesFrom(id, sample.index);
          replay_warning = "the restarted run's sample " + std::to_string(sample.index) +
                           " differs from the one stored by its earlier attempt (another build?); the stored "
                           "samples from index " + std::to_string(sample.index) + " on were replaced" +
                           (d.ok() ? "" : " (failed: " + d.ToString() + ")");
          spdlog::warn("run {}: {}", id, replay_warning);
          earlier.clear();
        }
      }
      hub_->Publish(id, sample);
      batch.push_back(sample);
      if (batch.size() >= options_.batch_samples ||
          SecondsSince(last_flush) >= options_.batch_seconds) {
        flush();
      }
    };
    callbacks.on_progress = [&](const engine::Progress& p) {
      hub_->PublishProgress(id, p);
      if (SecondsSince(last_flush) >= options_.batch_seconds) flush();
      bool requested = false;
      Status s =
          store_->UpdateProgress(id, p.sim_time, p.end_time, p.steps_per_second, p.eta_seconds,
                                 p.phase != nullptr ? p.phase : "", &requested);
      if (!s.ok()) spdlog::warn("run {}: cannot record progress: {}", id, s.ToString());
      if (requested) {
        std::lock_guard<std::mutex> lock(mu_);
        CancelLocked(active.get(), /*user=*/true);
      }
    };
    try {
      outcome = engine::RunScene(*scene, run_options, callbacks);
    } catch (const std::exception& e) {
      outcome.status = Status::Internal(std::string("engine exception: ") + e.what());
    }
    flush();
  }

  bool user_cancel, drain;
  {
    std::lock_guard<std::mutex> lock(mu_);
    user_cancel = active->user_cancel;
    drain = active->drain;
  }
  std::string summary;
  if (scene.ok() && (outcome.status.ok() || outcome.status.code() == StatusCode::kDiverged)) {
    nlohmann::json j = engine::RunSummaryToJson(outcome.summary);
    if (!replay_warning.empty()) j["warnings"].push_back(replay_warning);
    summary = j.dump();
  }

  storage::RunState final_state = storage::RunState::kFailed;
  std::string reason;
  bool leave_running = false;
  if (!storage_error.ok()) {
    reason = "storage: " + storage_error.ToString();
  } else if (outcome.status.ok()) {
    final_state = storage::RunState::kSucceeded;
  } else if (outcome.status.code() == StatusCode::kCancelled) {
    if (user_cancel || !drain) {
      final_state = storage::RunState::kCancelled;
      reason = "cancelled by request";
    } else {
      leave_running = true;
    }
  } else {
    reason = outcome.status.ToString();
  }

  if (outcome.summary.resumed_from_step > 0) {
    spdlog::info("run {} continued from its checkpoint at step {} on {}", id,
                 outcome.summary.resumed_from_step, worker);
  }
  if (leave_running) {
    Status s = store_->RequeueDrained(id);
    if (!s.ok()) {
      spdlog::error("run {}: cannot requeue after the drain: {} (the next start requeues it)", id,
                    s.ToString());
    } else if (outcome.summary.checkpointed_at_stop) {
      spdlog::info("run {} QUEUED (drained on {}: {}; continues from its checkpoint at the next start)",
                   id, worker, outcome.status.message());
    } else if (checkpoint_path.empty()) {
      spdlog::info("run {} QUEUED (drained on {}; checkpoints are off: restarts from the beginning)", id,
                   worker);
    } else {
      spdlog::info("run {} QUEUED (drained on {} before its rotating phase: restarts at the next start)",
                   id, worker);
    }
  } else {
    std::error_code ec;
    if (!checkpoint_path.empty()) std::filesystem::remove(checkpoint_path, ec);
    Status s = store_->FinishRun(id, final_state, reason, summary);
    if (!s.ok()) {
      spdlog::error("run {}: cannot record {}: {}", id, storage::RunStateName(final_state),
                    s.ToString());
    } else if (final_state == storage::RunState::kSucceeded) {
      spdlog::info("run {} SUCCEEDED on {} ({} steps, {:.3g} s wall)", id, worker,
                   outcome.summary.steps, outcome.summary.wall_seconds);
    } else {
      spdlog::info("run {} {} on {}: {}", id, storage::RunStateName(final_state), worker, reason);
    }
  }
  hub_->Deactivate(id);
  if (!leave_running && options_.on_run_changed) options_.on_run_changed(run);
  std::lock_guard<std::mutex> lock(mu_);
  active_.erase(id);
}

}  // namespace drum::server
