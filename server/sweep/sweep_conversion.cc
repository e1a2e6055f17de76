#include "server/sweep/sweep_conversion.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "server/records/run_conversion.h"
#include "server/sweep/sweep_fits.h"

namespace drum::server {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A number from `j[key]`; null (NaN in the fit) and absent -> NaN.
double Num(const nlohmann::json& j, const char* key) {
  auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : kNaN;
}

double NumOr0(const nlohmann::json& j, const char* key) {
  const double v = Num(j, key);
  return std::isnan(v) ? 0.0 : v;
}

drum::v1::HingeOutcome OutcomeToProto(const std::string& name) {
  if (name == "transition") return drum::v1::HINGE_OUTCOME_TRANSITION;
  if (name == "continuous_everywhere") return drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE;
  if (name == "discrete_everywhere") return drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE;
  if (name == "insufficient_data") return drum::v1::HINGE_OUTCOME_INSUFFICIENT_DATA;
  return drum::v1::HINGE_OUTCOME_UNSPECIFIED;
}

}  // namespace

drum::v1::SweepPoint SweepPointToProto(const SweepSpec& spec, const storage::RunRecord& run) {
  drum::v1::SweepPoint p;
  const PointResult r = PointResultOf(spec, run);
  p.set_index(static_cast<int32_t>(r.index));
  p.set_forcing_index(static_cast<int32_t>(r.forcing));
  p.set_omega_rpm(r.omega_rpm);
  p.set_seed(spec.seeds > 1 ? spec.base_seed + r.seed_index : spec.base_seed);
  p.set_refinement(r.refinement);
  p.set_build_version(r.build_version);
  p.set_run_id(run.id);
  p.set_run_state(RunStateToProto(run.state));
  if (r.delta_k_min) p.set_delta_k_min(*r.delta_k_min);
  p.set_regime(r.regime);
  if (r.delta_k_min_lowest) p.set_delta_k_min_lowest(*r.delta_k_min_lowest);
  if (r.delta_k_min_gap_mean) p.set_delta_k_min_gap_mean(*r.delta_k_min_gap_mean);
  if (r.delta_k_min_gap_median) p.set_delta_k_min_gap_median(*r.delta_k_min_gap_median);
  if (r.vibration_floor) p.set_vibration_floor(*r.vibration_floor);
  p.set_regime_strict(r.regime_strict);
  p.set_failure_reason(run.failure_reason);
  if (run.state == storage::RunState::kRunning) {
    drum::v1::RunProgress* pr = p.mutable_progress();
    pr->set_phase(run.progress_phase);
    pr->set_sim_time(run.progress_sim_time);
    pr->set_end_time(run.progress_end_time);
    pr->set_steps_per_second(run.progress_steps_per_second);
    pr->set_eta_seconds(run.progress_eta_seconds);
  }
  return p;
}

drum::v1::OmegaCFit OmegaCFitToProto(const nlohmann::json& j, double updated_at) {
  drum::v1::OmegaCFit f;
  f.set_forcing_index(j.value("forcing_index", 0));
  f.set_forcing_key(j.value("forcing_key", ""));
  f.set_outcome(OutcomeToProto(j.value("outcome", "")));
  f.set_omega_c(NumOr0(j, "omega_c"));
  f.set_c(NumOr0(j, "c"));
  f.set_a(NumOr0(j, "a"));
  const nlohmann::json in = j.value("interval", nlohmann::json::object());
  f.set_interval_low(Num(in, "low"));
  f.set_interval_high(Num(in, "high"));
  f.set_interval_low_bounded(in.value("low_bounded", false));
  f.set_interval_high_bounded(in.value("high_bounded", false));
  f.set_omega_c_stderr(Num(j, "omega_c_stderr"));
  f.set_n_points(j.value("n", 0));
  f.set_sse(NumOr0(j, "sse"));
  f.set_omega_min(NumOr0(j, "omega_min"));
  f.set_omega_max(NumOr0(j, "omega_max"));
  for (const auto& p : j.value("used_points", nlohmann::json::array())) {
    if (p.is_number_integer()) f.add_used_points(p.get<int32_t>());
  }
  for (const auto& e : j.value("excluded_points", nlohmann::json::array())) {
    drum::v1::ExcludedPoint* x = f.add_excluded_points();
    x->set_point_index(e.value("point", 0));
    x->set_omega_rpm(NumOr0(e, "omega_rpm"));
    StatusOr<storage::RunState> state = storage::ParseRunState(e.value("state", ""));
    if (state.ok()) x->set_run_state(RunStateToProto(*state));
    x->set_reason(e.value("reason", ""));
  }
  if (updated_at > 0) UnixToTimestamp(updated_at, f.mutable_update_time());
  return f;
}

drum::v1::ModelFit ModelFitToProto(const nlohmann::json& j, double updated_at) {
  drum::v1::ModelFit m;
  m.set_eps(NumOr0(j, "eps"));
  m.set_r1(NumOr0(j, "r1"));
  m.set_r2(NumOr0(j, "r2"));
  m.set_k(NumOr0(j, "k"));
  const nlohmann::json se = j.value("std_errors", nlohmann::json::array());
  auto at = [&se](size_t i) {
    return i < se.size() && se[i].is_number() ? se[i].get<double>() : kNaN;
  };
  m.set_r1_stderr(at(0));
  m.set_r2_stderr(at(1));
  m.set_k_stderr(at(2));
  m.set_std_errors_valid(j.value("std_errors_valid", false));
  m.set_chi2(NumOr0(j, "chi2"));
  m.set_rms_residual_rpm(NumOr0(j, "rms_residual_rpm"));
  m.set_converged(j.value("converged", false));
  m.set_weighted(j.value("weighted", false));
  for (const auto& p : j.value("points", nlohmann::json::array())) {
    drum::v1::ModelFitPoint* out = m.add_points();
    out->set_forcing_index(p.value("forcing_index", 0));
    out->set_amplitude_um(NumOr0(p, "amplitude_um"));
    out->set_omega_c_rpm(NumOr0(p, "omega_c_rpm"));
    out->set_sigma_rpm(NumOr0(p, "sigma_rpm"));
    out->set_residual_rpm(Num(p, "residual_rpm"));
    out->set_bound(p.value("bound", "measured"));
  }
  m.set_bounds_violated(j.value("bounds_violated", 0));
  m.set_r2_at_bound(j.value("r2_at_bound", false));
  if (auto it = j.find("excluded_forcings"); it != j.end() && it->is_array()) {
    for (const auto& e : *it) {
      if (e.is_object())
        m.add_excluded_forcings(e.value("label", "") + ": " + e.value("outcome", ""));
    }
  }
  m.set_error(j.value("error", ""));
  if (updated_at > 0) UnixToTimestamp(updated_at, m.mutable_update_time());
  return m;
}

namespace {

// An onset bracket; a null end is open (-inf low, +inf high).
void BracketToProto(const nlohmann::json& j, drum::v1::OnsetBracket* out) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  out->set_outcome(j.value("outcome", "no_data"));
  out->set_omega_rpm(NumOr0(j, "omega_rpm"));
  const double lo = Num(j, "low_rpm"), hi = Num(j, "high_rpm");
  out->set_low_rpm(std::isnan(lo) ? -kInf : lo);
  out->set_high_rpm(std::isnan(hi) ? kInf : hi);
}

void SeedsToProto(const nlohmann::json& seeds,
                  google::protobuf::RepeatedPtrField<drum::v1::SeedOnset>* out) {
  if (!seeds.is_array()) return;
  for (const auto& s : seeds) {
    drum::v1::SeedOnset* o = out->Add();
    o->set_seed(s.value("seed", uint64_t{0}));
    BracketToProto(s.value("onset", nlohmann::json::object()), o->mutable_onset());
    for (const auto& w : s.value("intermittent_rpm", nlohmann::json::array()))
      if (w.is_number()) o->add_intermittent_rpm(w.get<double>());
    for (const auto& w : s.value("unclassified_rpm", nlohmann::json::array()))
      if (w.is_number()) o->add_unclassified_rpm(w.get<double>());
    o->set_converged(s.value("converged", false));
    o->set_stalled(s.value("stalled", false));
    o->set_refinement_points(s.value("refinement_points", 0));
  }
}

}  // namespace

drum::v1::OnsetFit OnsetFitToProto(const nlohmann::json& j, double updated_at) {
  drum::v1::OnsetFit f;
  f.set_forcing_index(j.value("forcing_index", 0));
  f.set_forcing_key(j.value("forcing_key", ""));
  f.set_rule(j.value("rule", ""));
  f.set_tolerance_rpm(NumOr0(j, "tolerance_rpm"));
  f.set_threshold_mgd(NumOr0(j, "threshold_mgd"));
  BracketToProto(j.value("combined", nlohmann::json::object()), f.mutable_combined());
  SeedsToProto(j.value("seeds", nlohmann::json::array()), f.mutable_seeds());
  const nlohmann::json spread = j.value("spread", nlohmann::json::object());
  f.set_spread_low_rpm(Num(spread, "low_rpm"));
  f.set_spread_high_rpm(Num(spread, "high_rpm"));
  for (const auto& b : j.value("band", nlohmann::json::array())) {
    drum::v1::ThresholdOnset* t = f.add_band();
    t->set_threshold_mgd(NumOr0(b, "threshold_mgd"));
    BracketToProto(b.value("combined", nlohmann::json::object()), t->mutable_combined());
    SeedsToProto(b.value("seeds", nlohmann::json::array()), t->mutable_seeds());
  }
  f.set_band_low_rpm(Num(j, "band_low_rpm"));
  f.set_band_high_rpm(Num(j, "band_high_rpm"));
  if (updated_at > 0) UnixToTimestamp(updated_at, f.mutable_update_time());
  return f;
}

drum::v1::Sweep SweepToProto(const storage::SweepRecord& record, const SweepSpec& spec,
                             const std::vector<storage::RunRecord>& runs,
                             const std::vector<storage::FitRecord>& fits) {
  drum::v1::Sweep s;
  s.set_id(record.id);
  s.set_state(RunStateToProto(record.state));
  s.set_failure_reason(record.failure_reason);
  s.set_owner(record.owner);
  s.set_name(spec.name);
  if (record.created_at > 0) UnixToTimestamp(record.created_at, s.mutable_create_time());
  if (record.finished_at > 0) UnixToTimestamp(record.finished_at, s.mutable_finish_time());
  s.set_base_scene_json(spec.base_scene.dump());
  for (const SweepForcing& f : spec.forcings) {
    drum::v1::Forcing* out = s.add_forcings();
    out->set_amplitude(f.amplitude);
    out->set_frequency(f.frequency);
    out->set_label(f.label);
  }
  for (double w : spec.omega_rpm) s.add_omega_rpm(w);
  s.set_request_id(record.request_id);
  s.set_preset(spec.preset);
  s.set_model_eps(spec.model_eps);
  s.set_seeds(spec.seeds);
  s.set_refine(spec.refine);
  s.set_refine_tolerance_rpm(spec.refine_tolerance_rpm);
  for (const storage::RunRecord& run : runs) *s.add_points() = SweepPointToProto(spec, run);
  std::vector<drum::v1::OmegaCFit> omega_c;
  std::vector<drum::v1::OnsetFit> onset;
  for (const storage::FitRecord& fit : fits) {
    nlohmann::json j = nlohmann::json::parse(fit.result_json, nullptr, /*allow_exceptions=*/false);
    if (!j.is_object()) continue;
    if (fit.kind == kOmegaCFitKind) {
      omega_c.push_back(OmegaCFitToProto(j, fit.updated_at));
    } else if (fit.kind == kOnsetFitKind) {
      onset.push_back(OnsetFitToProto(j, fit.updated_at));
    } else if (fit.kind == kModelFitKind) {
      *s.mutable_model_fit() = ModelFitToProto(j, fit.updated_at);
    }
  }
  std::sort(omega_c.begin(), omega_c.end(),
            [](const auto& a, const auto& b) { return a.forcing_index() < b.forcing_index(); });
  for (auto& f : omega_c) *s.add_omega_c_fits() = std::move(f);
  std::sort(onset.begin(), onset.end(),
            [](const auto& a, const auto& b) { return a.forcing_index() < b.forcing_index(); });
  for (auto& f : onset) *s.add_onset_fits() = std::move(f);
  return s;
}

StatusOr<drum::v1::Sweep> LoadSweep(storage::RunStore* store, const std::string& sweep_id) {
  StatusOr<storage::SweepRecord> record = store->GetSweep(sweep_id);
  if (!record.ok()) return record.status();
  StatusOr<SweepSpec> spec = SweepSpecFromJson(record->spec_json);
  if (!spec.ok()) return spec.status();
  StatusOr<std::vector<storage::RunRecord>> runs = store->ListSweepRuns(sweep_id);
  if (!runs.ok()) return runs.status();
  StatusOr<std::vector<storage::FitRecord>> fits = store->ListFits(sweep_id);
  if (!fits.ok()) return fits.status();
  return SweepToProto(*record, *spec, *runs, *fits);
}

}  // namespace drum::server
