#include "server/sweep_coordinator.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <map>
#include <utility>
#include <vector>

#include "server/sweep_fits.h"
#include "server/sweep_spec.h"

namespace drum::server {

SweepCoordinator::SweepCoordinator(storage::RunStore* store, Options options,
                                   std::function<void(const std::string&)> on_updated)
    : store_(store), options_(options), on_updated_(std::move(on_updated)) {}

SweepCoordinator::~SweepCoordinator() { Stop(); }

void SweepCoordinator::Start() {
  thread_ = std::thread([this] { Loop(); });
}

void SweepCoordinator::Stop() {
  {
    MutexLock lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void SweepCoordinator::NotifyRunChanged(const std::string& sweep_id) {
  if (sweep_id.empty()) return;
  {
    MutexLock lock(mu_);
    if (!queued_.insert(sweep_id).second) return;
    queue_.push_back(sweep_id);
  }
  cv_.notify_one();
}

Status SweepCoordinator::UpdateEach(const std::vector<storage::SweepRecord>& sweeps,
                                    bool refit_finished) {
  Status first;
  for (const storage::SweepRecord& s : sweeps) {
    bool changed = false;
    Status st = Update(s.id, &changed, refit_finished);
    if (!st.ok() && first.ok()) first = st;
    if (changed && on_updated_) on_updated_(s.id);
  }
  return first;
}

Status SweepCoordinator::RefitAll() {
  Status first;
  std::string token;
  do {
    std::string next;
    StatusOr<std::vector<storage::SweepRecord>> page = store_->ListSweeps(1000, token, &next);
    if (!page.ok()) return page.status();
    Status st = UpdateEach(*page, /*refit_finished=*/true);
    if (!st.ok() && first.ok()) first = st;
    token = next;
  } while (!token.empty());
  return first;
}

Status SweepCoordinator::UpdateAllUnfinished() {
  StatusOr<std::vector<storage::SweepRecord>> open = store_->ListUnfinishedSweeps();
  if (!open.ok()) return open.status();
  return UpdateEach(*open, /*refit_finished=*/false);
}

void SweepCoordinator::Loop() {
  const auto recheck = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(options_.recheck_seconds));
  // Start-up: every sweep, finished ones refitted with this daemon's analysis.
  if (Status s = RefitAll(); !s.ok())
    spdlog::warn("sweeps: start-up refit failed: {}", s.ToString());
  auto next_recheck = std::chrono::steady_clock::now() + recheck;
  while (true) {
    std::string id;
    bool all = false;
    {
      MutexLock lock(mu_);
      while (!stop_ && queue_.empty()) {
        if (cv_.wait_until(lock.native(), next_recheck) == std::cv_status::timeout) break;
      }
      if (stop_) return;
      if (!queue_.empty()) {
        id = std::move(queue_.front());
        queue_.pop_front();
        queued_.erase(id);
      } else {
        all = true;
      }
    }
    if (all) {
      next_recheck = std::chrono::steady_clock::now() + recheck;
      Status s = UpdateAllUnfinished();
      if (!s.ok()) spdlog::warn("sweeps: re-check failed: {}", s.ToString());
      continue;
    }
    bool changed = false;
    Status s = Update(id, &changed);
    if (!s.ok()) spdlog::warn("sweep {}: update failed (retried later): {}", id, s.ToString());
    if (changed && on_updated_) on_updated_(id);
  }
}

Status SweepCoordinator::Update(const std::string& sweep_id, bool* changed, bool refit_finished) {
  if (changed != nullptr) *changed = false;
  StatusOr<storage::SweepRecord> sweep = store_->GetSweep(sweep_id);
  if (!sweep.ok()) return sweep.status();
  const bool finished = storage::IsTerminal(sweep->state);
  if (finished && !refit_finished) return Status::Ok();
  StatusOr<SweepSpec> spec = SweepSpecFromJson(sweep->spec_json);
  if (!spec.ok()) return spec.status();
  StatusOr<std::vector<storage::RunRecord>> runs = store_->ListSweepRuns(sweep_id);
  if (!runs.ok()) return runs.status();
  if (runs->size() != spec->PointCount()) {
    return Status::DataLoss("sweep " + sweep_id + " has " + std::to_string(runs->size()) +
                            " runs for " + std::to_string(spec->PointCount()) + " points");
  }
  std::vector<PointResult> points;
  for (const storage::RunRecord& r : *runs) points.push_back(PointResultOf(r));

  StatusOr<std::vector<storage::FitRecord>> stored = store_->ListFits(sweep_id);
  if (!stored.ok()) return stored.status();
  std::map<std::pair<std::string, std::string>, std::string> existing;
  for (const storage::FitRecord& f : *stored) existing[{f.kind, f.forcing_key}] = f.result_json;

  // 1. Omega_c per finished forcing.
  std::vector<nlohmann::json> omega_c_fits;
  for (size_t f = 0; f < spec->forcings.size(); ++f) {
    if (!ForcingFinished(*spec, f, points)) continue;
    nlohmann::json fit = OmegaCFitJson(*spec, f, points);
    const std::string text = fit.dump();
    const std::string& key = spec->forcings[f].key;
    auto it = existing.find({kOmegaCFitKind, key});
    if (it == existing.end() || it->second != text) {
      StatusOr<storage::FitRecord> up = store_->UpsertFit(sweep_id, kOmegaCFitKind, key, text);
      if (!up.ok()) return up.status();
      if (changed != nullptr) *changed = true;
      spdlog::info("sweep {}: Omega_c fit for forcing {} ({}{}): {}{}", sweep_id, f, key,
                   spec->forcings[f].label.empty() ? "" : ", set " + spec->forcings[f].label,
                   fit.value("outcome", ""),
                   fit["omega_c"].is_number()
                       ? " at " + std::to_string(fit["omega_c"].get<double>()) + " rpm"
                       : "");
    }
    omega_c_fits.push_back(std::move(fit));
  }

  // 2. The model, once three forcings have a transition.
  std::optional<nlohmann::json> model = ModelFitJson(*spec, omega_c_fits);
  if (model) {
    const std::string text = model->dump();
    auto it = existing.find({kModelFitKind, ""});
    if (it == existing.end() || it->second != text) {
      StatusOr<storage::FitRecord> up = store_->UpsertFit(sweep_id, kModelFitKind, "", text);
      if (!up.ok()) return up.status();
      if (changed != nullptr) *changed = true;
      spdlog::info("sweep {}: model fit over {} forcings{}", sweep_id, (*model)["points"].size(),
                   model->contains("error") ? ": " + (*model)["error"].get<std::string>() : "");
    }
  } else if (existing.count({kModelFitKind, ""}) > 0) {
    // A refit left fewer than three transitions: the stored model fit no longer
    // has the data it needs, so it goes rather than stay stale.
    Status s = store_->DeleteFit(sweep_id, kModelFitKind, "");
    if (!s.ok() && s.code() != StatusCode::kNotFound) return s;
    if (changed != nullptr) *changed = true;
    spdlog::info("sweep {}: model fit removed (fewer than 3 forcings with a transition now)",
                 sweep_id);
  }

  // 3. The sweep's state (a finished sweep keeps its own).
  if (finished) return Status::Ok();
  size_t terminal = 0, succeeded = 0, failed = 0, started = 0;
  for (const PointResult& p : points) {
    if (p.state != storage::RunState::kQueued) ++started;
    if (!storage::IsTerminal(p.state)) continue;
    ++terminal;
    if (p.state == storage::RunState::kSucceeded) ++succeeded;
    if (p.state == storage::RunState::kFailed) ++failed;
  }
  if (terminal == points.size()) {
    storage::RunState final_state = storage::RunState::kSucceeded;
    std::string reason;
    if (succeeded == 0 && failed > 0) {
      final_state = storage::RunState::kFailed;
      reason = failed == points.size() ? "every point failed"
                                       : "no point succeeded (" + std::to_string(failed) +
                                             " failed, the others were cancelled)";
    } else if (succeeded == 0) {
      final_state = storage::RunState::kCancelled;
      reason = "every point was cancelled";
    }
    DRUM_RETURN_IF_ERROR(store_->UpdateSweepState(sweep_id, final_state, reason));
    if (changed != nullptr) *changed = true;
    spdlog::info("sweep {} {} ({} of {} points succeeded, {} failed)", sweep_id,
                 storage::RunStateName(final_state), succeeded, points.size(), failed);
  } else if (started > 0 && sweep->state == storage::RunState::kQueued) {
    DRUM_RETURN_IF_ERROR(store_->UpdateSweepState(sweep_id, storage::RunState::kRunning, ""));
    if (changed != nullptr) *changed = true;
    spdlog::info("sweep {} RUNNING", sweep_id);
  }
  return Status::Ok();
}

}  // namespace drum::server
