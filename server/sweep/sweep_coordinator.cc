#include "server/sweep/sweep_coordinator.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <map>
#include <utility>
#include <vector>

#include "engine/analysis/run_analysis.h"
#include "engine/run_scene.h"
#include "engine/scene.h"
#include "server/sweep/sweep_fits.h"
#include "server/sweep/sweep_spec.h"

namespace drum::server {

namespace {

// The run's strict regime at each threshold of kOnsetBandThresholdsMgd: its
// stored samples analysed again as the run driver did (engine::AnalyzeSamples
// with the run's scene and vibration floor), with only the threshold changed.
StatusOr<std::vector<std::string>> StrictRegimeBand(storage::RunStore* store,
                                                    const storage::RunRecord& run) {
  nlohmann::json scene_json =
      nlohmann::json::parse(run.scene_json, nullptr, /*allow_exceptions=*/false);
  if (!scene_json.is_object()) return Status::DataLoss("run " + run.id + ": scene is not JSON");
  StatusOr<engine::Scene> scene = engine::SceneFromJson(scene_json);
  if (!scene.ok()) return scene.status();
  StatusOr<std::vector<engine::Sample>> samples = store->ReadSamples(run.id, 0, 0);
  if (!samples.ok()) return samples.status();
  engine::RunSummary summary;
  nlohmann::json sj = nlohmann::json::parse(run.summary_json, nullptr, false);
  if (sj.is_object()) {
    if (auto it = sj.find("vibration_floor"); it != sj.end() && it->is_number()) {
      summary.vibration_floor = it->get<double>();
      summary.vibration_floor_measured = true;
    }
  }
  std::vector<std::string> out;
  for (double threshold : kOnsetBandThresholdsMgd) {
    scene->strict_return_threshold = threshold;
    StatusOr<analysis::RunAnalysis> a = engine::AnalyzeSamples(*scene, *samples, summary);
    if (!a.ok()) return a.status();
    out.push_back(a->valid ? analysis::RegimeName(a->regime_strict) : "");
  }
  return out;
}

}  // namespace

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

// One sweep as Update() reads it from the store, and what its phases wrote.
struct SweepCoordinator::SweepUpdate {
  std::string sweep_id;
  storage::SweepRecord sweep;
  bool finished = false;  // the sweep is terminal: fits only, its state stays
  SweepSpec spec;
  std::vector<storage::RunRecord> runs;
  std::vector<PointResult> points;  // one per run, in point order
  // (kind, forcing key) -> the stored fit's result JSON.
  std::map<std::pair<std::string, std::string>, std::string> existing;
  bool changed = false;  // a phase wrote a fit, a point or the state
};

Status SweepCoordinator::Update(const std::string& sweep_id, bool* changed, bool refit_finished) {
  SweepUpdate u;
  Status s = UpdateSweep(sweep_id, refit_finished, &u);
  if (changed != nullptr) *changed = u.changed;
  return s;
}

Status SweepCoordinator::UpdateSweep(const std::string& sweep_id, bool refit_finished,
                                     SweepUpdate* u) {
  u->sweep_id = sweep_id;
  StatusOr<storage::SweepRecord> sweep = store_->GetSweep(sweep_id);
  if (!sweep.ok()) return sweep.status();
  u->sweep = *std::move(sweep);
  u->finished = storage::IsTerminal(u->sweep.state);
  if (u->finished && !refit_finished) return Status::Ok();
  DRUM_RETURN_IF_ERROR(ReadPoints(u));
  if (!u->finished && u->spec.refine == "onset") DRUM_RETURN_IF_ERROR(Refine(u));
  StatusOr<std::vector<storage::FitRecord>> stored = store_->ListFits(sweep_id);
  if (!stored.ok()) return stored.status();
  for (const storage::FitRecord& f : *stored) u->existing[{f.kind, f.forcing_key}] = f.result_json;
  std::vector<nlohmann::json> omega_c_fits;
  for (size_t f = 0; f < u->spec.forcings.size(); ++f) {
    if (!ForcingFinished(u->spec, f, u->points)) continue;
    StatusOr<nlohmann::json> fit = FitForcing(u, f);
    if (!fit.ok()) return fit.status();
    omega_c_fits.push_back(*std::move(fit));
  }
  DRUM_RETURN_IF_ERROR(FitModel(u, omega_c_fits));
  if (u->finished) return Status::Ok();
  return AdvanceState(u);
}

Status SweepCoordinator::ReadPoints(SweepUpdate* u) {
  StatusOr<SweepSpec> spec = SweepSpecFromJson(u->sweep.spec_json);
  if (!spec.ok()) return spec.status();
  u->spec = *std::move(spec);
  StatusOr<std::vector<storage::RunRecord>> runs = store_->ListSweepRuns(u->sweep_id);
  if (!runs.ok()) return runs.status();
  u->runs = *std::move(runs);
  size_t grid = 0;
  for (const storage::RunRecord& r : u->runs) {
    u->points.push_back(PointResultOf(u->spec, r));
    grid += !u->points.back().refinement;
  }
  if (grid != u->spec.PointCount()) {
    return Status::DataLoss("sweep " + u->sweep_id + " has " + std::to_string(grid) +
                            " grid runs for " + std::to_string(u->spec.PointCount()) + " points");
  }
  return Status::Ok();
}

Status SweepCoordinator::Refine(SweepUpdate* u) {
  bool cancelled = false;
  for (const PointResult& p : u->points) cancelled |= p.state == storage::RunState::kCancelled;
  if (cancelled) {
    for (const storage::RunRecord& r : u->runs) {
      if (storage::IsTerminal(r.state) || r.cancel_requested) continue;
      StatusOr<storage::RunRecord> c = store_->RequestCancel(r.id);
      if (!c.ok() && c.status().code() != StatusCode::kFailedPrecondition) return c.status();
      u->changed = true;
    }
    return Status::Ok();
  }
  const SweepSpec& spec = u->spec;
  std::vector<RefinementPoint> next = RefinementPoints(spec, u->points);
  if (next.empty()) return Status::Ok();
  std::vector<storage::NewSweepPoint> add;
  const std::string prefix = spec.name.empty() ? u->sweep_id : spec.name;
  for (const RefinementPoint& r : next) {
    StatusOr<std::string> scene = PointSceneJson(spec, r.forcing, r.seed_index, r.omega_rpm);
    if (!scene.ok()) return scene.status();
    add.push_back({static_cast<int64_t>(r.index), *scene,
                   prefix + "/" + spec.PointLabelAt(r.forcing, r.seed_index, r.omega_rpm)});
  }
  StatusOr<std::vector<storage::RunRecord>> added = store_->AddSweepPoints(u->sweep_id, add);
  if (!added.ok()) return added.status();
  for (const storage::RunRecord& r : *added) {
    u->points.push_back(PointResultOf(spec, r));
    spdlog::info("sweep {}: onset refinement adds point {} (forcing {}, seed index {}) at {} rpm",
                 u->sweep_id, r.sweep_point, u->points.back().forcing, u->points.back().seed_index,
                 u->points.back().omega_rpm);
  }
  if (!added->empty()) u->changed = true;
  std::sort(u->points.begin(), u->points.end(),
            [](const PointResult& a, const PointResult& b) { return a.index < b.index; });
  return Status::Ok();
}

StatusOr<bool> SweepCoordinator::StoreFitIfChanged(SweepUpdate* u, const std::string& kind,
                                                   const std::string& forcing_key,
                                                   const std::string& text) {
  auto it = u->existing.find({kind, forcing_key});
  if (it != u->existing.end() && it->second == text) return false;
  StatusOr<storage::FitRecord> up = store_->UpsertFit(u->sweep_id, kind, forcing_key, text);
  if (!up.ok()) return up.status();
  u->changed = true;
  return true;
}

StatusOr<nlohmann::json> SweepCoordinator::FitForcing(SweepUpdate* u, size_t f) {
  const SweepSpec& spec = u->spec;
  nlohmann::json fit = OmegaCFitJson(spec, f, u->points);
  const std::string& key = spec.forcings[f].key;
  StatusOr<bool> wrote = StoreFitIfChanged(u, kOmegaCFitKind, key, fit.dump());
  if (!wrote.ok()) return wrote.status();
  if (*wrote) {
    spdlog::info("sweep {}: Omega_c fit for forcing {} ({}{}): {}{}", u->sweep_id, f, key,
                 spec.forcings[f].label.empty() ? "" : ", set " + spec.forcings[f].label,
                 fit.value("outcome", ""),
                 fit["omega_c"].is_number()
                     ? " at " + std::to_string(fit["omega_c"].get<double>()) + " rpm"
                     : "");
  }
  FillStrictRegimeBands(u, f);
  nlohmann::json onset = OnsetFitJson(spec, f, u->points);
  StatusOr<bool> wrote_onset = StoreFitIfChanged(u, kOnsetFitKind, key, onset.dump());
  if (!wrote_onset.ok()) return wrote_onset.status();
  if (*wrote_onset) {
    spdlog::info("sweep {}: onset fit for forcing {}: {} (band {} .. {} rpm)", u->sweep_id, f,
                 onset["combined"].dump(), onset["band_low_rpm"].dump(),
                 onset["band_high_rpm"].dump());
  }
  return fit;
}

void SweepCoordinator::FillStrictRegimeBands(SweepUpdate* u, size_t f) {
  for (PointResult& p : u->points) {
    if (p.forcing != f || p.state != storage::RunState::kSucceeded) continue;
    const storage::RunRecord* run = nullptr;
    for (const storage::RunRecord& r : u->runs) {
      if (r.sweep_point == static_cast<int64_t>(p.index)) run = &r;
    }
    if (run == nullptr) continue;  // added by Refine: not finished
    {
      MutexLock lock(band_mu_);
      auto it = band_cache_.find(run->id);
      if (it != band_cache_.end()) {
        p.regime_strict_band = it->second;
        continue;
      }
    }
    StatusOr<std::vector<std::string>> band = StrictRegimeBand(store_, *run);
    if (!band.ok()) {
      spdlog::warn("sweep {}: run {}: no strict regimes for the onset band: {}", u->sweep_id,
                   run->id, band.status().ToString());
      continue;
    }
    p.regime_strict_band = *band;
    MutexLock lock(band_mu_);
    band_cache_[run->id] = *band;
  }
}

Status SweepCoordinator::FitModel(SweepUpdate* u, const std::vector<nlohmann::json>& omega_c_fits) {
  std::optional<nlohmann::json> model = ModelFitJson(u->spec, omega_c_fits);
  if (model) {
    StatusOr<bool> wrote = StoreFitIfChanged(u, kModelFitKind, "", model->dump());
    if (!wrote.ok()) return wrote.status();
    if (*wrote) {
      spdlog::info("sweep {}: model fit over {} forcings{}", u->sweep_id, (*model)["points"].size(),
                   model->contains("error") ? ": " + (*model)["error"].get<std::string>() : "");
    }
  } else if (u->existing.count({kModelFitKind, ""}) > 0) {
    // A refit left fewer than three transitions: the stored model fit no longer
    // has the data it needs, so it goes rather than stay stale.
    Status s = store_->DeleteFit(u->sweep_id, kModelFitKind, "");
    if (!s.ok() && s.code() != StatusCode::kNotFound) return s;
    u->changed = true;
    spdlog::info("sweep {}: model fit removed (fewer than 3 forcings with a transition now)",
                 u->sweep_id);
  }
  return Status::Ok();
}

Status SweepCoordinator::AdvanceState(SweepUpdate* u) {
  const std::string& sweep_id = u->sweep_id;
  const std::vector<PointResult>& points = u->points;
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
    u->changed = true;
    spdlog::info("sweep {} {} ({} of {} points succeeded, {} failed)", sweep_id,
                 storage::RunStateName(final_state), succeeded, points.size(), failed);
  } else if (started > 0 && u->sweep.state == storage::RunState::kQueued) {
    DRUM_RETURN_IF_ERROR(store_->UpdateSweepState(sweep_id, storage::RunState::kRunning, ""));
    u->changed = true;
    spdlog::info("sweep {} RUNNING", sweep_id);
  }
  return Status::Ok();
}

}  // namespace drum::server
