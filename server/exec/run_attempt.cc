#include "server/exec/run_attempt.h"

#include <spdlog/spdlog.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <system_error>
#include <thread>
#include <utility>

#include "convert/summary_conversion.h"
#include "server/metrics/metrics.h"

namespace drum::server {

namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

RunAttempt::RunAttempt(storage::RunStore* store, RunHub* hub, storage::RunRecord run,
                       Options options)
    : store_(store), hub_(hub), run_(std::move(run)), options_(options), last_flush_(Clock::now()) {
  if (run_.attempts > 1) {
    StatusOr<std::vector<engine::Sample>> stored = store_->ReadSamples(run_.id, 0, 0);
    if (stored.ok()) earlier_ = std::move(*stored);
  }
  replay_checked_ = earlier_.empty();
}

void RunAttempt::OnSample(const engine::Sample& sample) {
  if (!storage_error_.ok()) return;
  if (!replay_checked_) {
    const size_t k = static_cast<size_t>(sample.index);
    if (sample.index < 0 || k >= earlier_.size()) {
      replay_checked_ = true;
    } else if (!engine::SameSample(sample, earlier_[k])) {
      replay_checked_ = true;
      Status d = store_->DeleteSamplesFrom(run_.id, sample.index);
      replay_warning_ =
          "the restarted run's sample " + std::to_string(sample.index) +
          " differs from the one stored by its earlier attempt (another build?); the stored "
          "samples from index " +
          std::to_string(sample.index) + " on were replaced" +
          (d.ok() ? "" : " (failed: " + d.ToString() + ")");
      spdlog::warn("run {}: {}", run_.id, replay_warning_);
      earlier_.clear();
    }
  }
  hub_->Publish(run_.id, sample);
  batch_.push_back(sample);
  if (batch_.size() >= options_.batch_samples ||
      std::chrono::duration<double>(Clock::now() - last_flush_).count() >= options_.batch_seconds) {
    Flush();
  }
}

bool RunAttempt::OnProgress(const engine::Progress& p) {
  hub_->PublishProgress(run_.id, p);
  if (std::chrono::duration<double>(Clock::now() - last_flush_).count() >= options_.batch_seconds)
    Flush();
  bool requested = false;
  Status s = store_->UpdateProgress(run_.id, p.sim_time, p.end_time, p.steps_per_second,
                                    p.eta_seconds, p.phase != nullptr ? p.phase : "", &requested);
  if (!s.ok()) spdlog::warn("run {}: cannot record progress: {}", run_.id, s.ToString());
  return requested;
}

bool RunAttempt::Flush() {
  last_flush_ = Clock::now();
  if (batch_.empty() || !storage_error_.ok()) return storage_error_.ok();
  Status s = store_->AppendSamples(run_.id, batch_);
  if (!s.ok()) {
    storage_error_ = s;
    spdlog::error("run {}: cannot store samples: {}", run_.id, s.ToString());
  } else {
    hub_->SetPersisted(run_.id, batch_.back().index + 1);
    DaemonMetrics::Get().SamplesStored(static_cast<int64_t>(batch_.size()));
  }
  batch_.clear();
  return storage_error_.ok();
}

namespace {

// The worker's summary as the store keeps it (with the replay warning, if any),
// "" when there is none to keep; *parsed holds it as a message.
std::string StoredSummary(const AttemptOutcome& outcome, const std::string& replay_warning,
                          drum::v1::RunSummary* parsed) {
  const Status& status = outcome.status;
  if (outcome.summary_json.empty() || !(status.ok() || status.code() == StatusCode::kDiverged))
    return "";
  if (!SummaryFromJson(outcome.summary_json, parsed).ok()) return "";
  if (!replay_warning.empty()) parsed->add_warnings(replay_warning);
  if (parsed->reused_from_run().empty()) {
    DaemonMetrics::Get().ParticleSteps(parsed->particles() *
                                       (parsed->steps() + parsed->settle_steps()));
  }
  return SummaryToJsonText(*parsed);
}

// How an attempt ends: requeued to continue later, or a final state and its reason.
struct Verdict {
  storage::RunState state = storage::RunState::kFailed;
  std::string reason;
  bool requeue = false;
};

Verdict JudgeAttempt(const AttemptOutcome& outcome, const StopReasons& stop,
                     const Status& storage_error) {
  const Status& status = outcome.status;
  Verdict v;
  if (!storage_error.ok()) {
    v.reason = "storage: " + storage_error.ToString();
  } else if (status.ok()) {
    v.state = storage::RunState::kSucceeded;
  } else if (status.code() == StatusCode::kCancelled) {
    // A drain stops the engine to continue it later; so does a worker that
    // checkpointed on its own (a job about to reach its time limit). A user's
    // cancel always ends the run.
    if (!stop.user_cancel &&
        (stop.drain || outcome.checkpointed_at_stop || outcome.stopped_by_signal)) {
      v.requeue = true;
    } else {
      v.state = storage::RunState::kCancelled;
      v.reason = "cancelled by request";
    }
  } else {
    v.reason = status.ToString();
  }
  return v;
}

}  // namespace

bool RunAttempt::Conclude(const AttemptOutcome& outcome, const StopReasons& stop,
                          const std::string& checkpoint_path, const std::string& worker) {
  Flush();
  drum::v1::RunSummary parsed;
  const std::string summary = StoredSummary(outcome, replay_warning_, &parsed);
  const Verdict verdict = JudgeAttempt(outcome, stop, storage_error_);
  if (outcome.resumed_from_step > 0) {
    spdlog::info("run {} continued from its checkpoint at step {} on {}", run_.id,
                 outcome.resumed_from_step, worker);
  }
  if (verdict.requeue) {
    Requeue(outcome, stop, checkpoint_path, worker);
    return false;
  }
  std::error_code ec;
  if (!checkpoint_path.empty()) std::filesystem::remove(checkpoint_path, ec);
  RecordFinal(verdict.state, verdict.reason, summary, worker, parsed.steps(),
              parsed.wall_seconds());
  return true;
}

void RunAttempt::Requeue(const AttemptOutcome& outcome, const StopReasons& stop,
                         const std::string& checkpoint_path, const std::string& worker) {
  const std::string& id = run_.id;
  const Status& status = outcome.status;
  Status s = store_->RequeueDrained(id);
  if (!s.ok()) {
    spdlog::error("run {}: cannot requeue after the stop: {} (the next start requeues it)", id,
                  s.ToString());
  } else if (outcome.checkpointed_at_stop && stop.drain) {
    spdlog::info(
        "run {} QUEUED (drained on {}: {}; continues from its checkpoint at the next start)", id,
        worker, status.message());
  } else if (!stop.drain) {
    spdlog::info("run {} QUEUED (a signal to its worker on {} stopped it: {}; it continues{})", id,
                 worker, status.message(),
                 outcome.checkpointed_at_stop ? " from its checkpoint" : " from the beginning");
  } else if (checkpoint_path.empty()) {
    spdlog::info("run {} QUEUED (drained on {}; checkpoints are off: restarts from the beginning)",
                 id, worker);
  } else {
    spdlog::info(
        "run {} QUEUED (drained on {} before its rotating phase: restarts at the next start)", id,
        worker);
  }
}

void RunAttempt::RecordFinal(storage::RunState final_state, const std::string& reason,
                             const std::string& summary, const std::string& worker, int64_t steps,
                             double wall_seconds) {
  const std::string& id = run_.id;
  Status s = store_->FinishRun(id, final_state, reason, summary);
  if (!s.ok() && s.code() == StatusCode::kResourceExhausted) {
    spdlog::error("run {}: cannot record {} yet: {}; retrying every {} s until space returns", id,
                  storage::RunStateName(final_state), s.ToString(), options_.retry_seconds);
    while (!s.ok() && s.code() == StatusCode::kResourceExhausted &&
           !(options_.give_up && options_.give_up())) {
      std::this_thread::sleep_for(std::chrono::duration<double>(options_.retry_seconds));
      s = store_->FinishRun(id, final_state, reason, summary);
    }
  }
  if (!s.ok()) {
    spdlog::error("run {}: cannot record {}: {}", id, storage::RunStateName(final_state),
                  s.ToString());
  } else if (final_state == storage::RunState::kSucceeded) {
    spdlog::info("run {} SUCCEEDED on {} ({} steps, {:.3g} s wall)", id, worker, steps,
                 wall_seconds);
  } else {
    spdlog::info("run {} {} on {}: {}", id, storage::RunStateName(final_state), worker, reason);
  }
}

}  // namespace drum::server
