#include "server/sweep/sweep_fits.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <iterator>
#include <utility>

#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/model_fit.h"
#include "engine/analysis/selkov_model.h"

namespace drum::server {

namespace {

nlohmann::json JsonNum(double v) {
  if (!std::isfinite(v)) return nullptr;
  return v;
}

double NumOr(const nlohmann::json& j, const char* key, double fallback) {
  auto it = j.find(key);
  return it != j.end() && it->is_number() ? it->get<double>() : fallback;
}

}  // namespace

PointResult PointResultOf(const storage::RunRecord& run) {
  PointResult p;
  p.state = run.state;
  p.failure_reason = run.failure_reason;
  if (run.summary_json.empty()) return p;
  nlohmann::json j = nlohmann::json::parse(run.summary_json, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return p;
  if (auto it = j.find("delta_k_min");
      it != j.end() && it->is_number() && run.state == storage::RunState::kSucceeded) {
    p.delta_k_min = it->get<double>();
  }
  if (auto it = j.find("regime"); it != j.end() && it->is_string())
    p.regime = it->get<std::string>();
  if (run.state == storage::RunState::kSucceeded) {
    for (auto [key, field] :
         {std::pair{"delta_k_min_lowest", &PointResult::delta_k_min_lowest},
          std::pair{"delta_k_min_gap_mean", &PointResult::delta_k_min_gap_mean},
          std::pair{"delta_k_min_gap_median", &PointResult::delta_k_min_gap_median},
          std::pair{"vibration_floor", &PointResult::vibration_floor}}) {
      if (auto it = j.find(key); it != j.end() && it->is_number()) p.*field = it->get<double>();
    }
  }
  if (auto it = j.find("regime_strict"); it != j.end() && it->is_string())
    p.regime_strict = it->get<std::string>();
  if (auto it = j.find("build_version"); it != j.end() && it->is_string())
    p.build_version = it->get<std::string>();
  return p;
}

PointResult PointResultOf(const SweepSpec& spec, const storage::RunRecord& run) {
  PointResult p = PointResultOf(run);
  p.index = run.sweep_point < 0 ? 0 : static_cast<size_t>(run.sweep_point);
  p.refinement = spec.IsRefinement(p.index);
  p.forcing = spec.ForcingOfAny(p.index);
  p.seed_index = spec.SeedIndexOfAny(p.index);
  if (!p.refinement) {
    p.omega_rpm = spec.OmegaOf(p.index);
  } else {
    nlohmann::json scene =
        nlohmann::json::parse(run.scene_json, nullptr, /*allow_exceptions=*/false);
    p.omega_rpm = scene.is_object() ? scene.value("/drum/omega_rpm"_json_pointer, 0.0) : 0.0;
  }
  return p;
}

namespace {

nlohmann::json BracketJson(const analysis::OnsetBracket& b) {
  return {{"outcome", analysis::OnsetOutcomeName(b.outcome)},
          {"omega_rpm", JsonNum(b.omega_rpm)},
          {"low_rpm", JsonNum(b.low_rpm)},
          {"high_rpm", JsonNum(b.high_rpm)}};
}

// The chain of forcing f, seed index k: its points with the regime `regime_of` gives.
std::vector<analysis::ChainPoint> Chain(
    const std::vector<PointResult>& points, size_t f, size_t k,
    const std::function<std::string(const PointResult&)>& regime_of, size_t* refinement_points) {
  std::vector<analysis::ChainPoint> chain;
  if (refinement_points != nullptr) *refinement_points = 0;
  for (const PointResult& p : points) {
    if (p.forcing != f || p.seed_index != k) continue;
    analysis::ChainPoint c;
    c.omega_rpm = p.omega_rpm;
    c.finished = storage::IsTerminal(p.state);
    c.regime = p.state == storage::RunState::kSucceeded
                   ? analysis::PointRegimeFromName(regime_of(p))
                   : analysis::PointRegime::kUnclassified;
    chain.push_back(c);
    if (p.refinement && refinement_points != nullptr) ++*refinement_points;
  }
  return chain;
}

// Per seed and combined, by `regime_of`: {"combined", "spread", "seeds"} into *j.
void OnsetsInto(const SweepSpec& spec, size_t f, const std::vector<PointResult>& points,
                const std::function<std::string(const PointResult&)>& regime_of, double tolerance,
                nlohmann::json* j) {
  std::vector<analysis::OnsetBracket> brackets;
  nlohmann::json seeds = nlohmann::json::array();
  for (size_t k = 0; k < static_cast<size_t>(spec.seeds); ++k) {
    size_t refined = 0;
    const analysis::ChainOnset c =
        analysis::RefineChain(Chain(points, f, k, regime_of, &refined), tolerance);
    brackets.push_back(c.onset);
    seeds.push_back({{"seed", spec.base_seed + k},
                     {"seed_index", k},
                     {"onset", BracketJson(c.onset)},
                     {"intermittent_rpm", c.intermittent_rpm},
                     {"unclassified_rpm", c.unclassified_rpm},
                     {"converged", c.converged},
                     {"stalled", c.stalled},
                     {"refinement_points", refined}});
  }
  const analysis::CombinedOnset combined = analysis::CombineChains(brackets);
  nlohmann::json cj = BracketJson(combined.onset);
  cj["seeds"] = combined.seeds;
  (*j)["combined"] = cj;
  (*j)["spread"] = {{"low_rpm", JsonNum(combined.spread_low_rpm)},
                    {"high_rpm", JsonNum(combined.spread_high_rpm)}};
  (*j)["seeds"] = seeds;
}

}  // namespace

nlohmann::json OnsetFitJson(const SweepSpec& spec, size_t forcing,
                            const std::vector<PointResult>& points) {
  const SweepForcing& f = spec.forcings[forcing];
  const double threshold =
      spec.base_scene.value("/analysis/strict_return_threshold"_json_pointer, 1.0);
  const double tolerance = spec.refine.empty() ? 0.0 : spec.refine_tolerance_rpm;
  nlohmann::json j;
  j["forcing_index"] = forcing;
  j["forcing_key"] = f.key;
  j["label"] = f.label;
  j["amplitude"] = f.amplitude;
  j["frequency"] = f.frequency;
  j["regime_test"] = "strict";
  j["threshold_mgd"] = threshold;
  j["tolerance_rpm"] = tolerance;
  j["rule"] =
      "strict regime (a gap returns within analysis.strict_return_threshold m g d of the "
      "vibration floor); per seed: the lowest speed from which every higher speed is "
      "continuous, bracket (the highest discrete speed, it]; seeds combined: the "
      "ceil(S/2)-th smallest end of the seeds' brackets" +
      std::string(tolerance > 0 ? "; refined by bisection of the top-most change" : "");
  OnsetsInto(
      spec, forcing, points, [](const PointResult& p) { return p.regime_strict; },
      tolerance > 0 ? tolerance : 1e300, &j);
  nlohmann::json band = nlohmann::json::array();
  double lo = INFINITY, hi = -INFINITY;
  for (size_t t = 0; t < std::size(kOnsetBandThresholdsMgd); ++t) {
    nlohmann::json b;
    b["threshold_mgd"] = kOnsetBandThresholdsMgd[t];
    OnsetsInto(
        spec, forcing, points,
        [t](const PointResult& p) {
          return t < p.regime_strict_band.size() ? p.regime_strict_band[t] : std::string();
        },
        1e300, &b);
    const nlohmann::json& c = b["combined"];
    if (c["omega_rpm"].is_number() && c["outcome"] != "no_data") {
      lo = std::min(lo, c["omega_rpm"].get<double>());
      hi = std::max(hi, c["omega_rpm"].get<double>());
    }
    band.push_back(std::move(b));
  }
  j["band"] = band;
  j["band_low_rpm"] = JsonNum(lo);
  j["band_high_rpm"] = JsonNum(hi);
  return j;
}

std::vector<RefinementPoint> RefinementPoints(const SweepSpec& spec,
                                              const std::vector<PointResult>& points) {
  std::vector<RefinementPoint> out;
  if (spec.refine != "onset") return out;
  for (size_t f = 0; f < spec.forcings.size(); ++f) {
    for (size_t k = 0; k < static_cast<size_t>(spec.seeds); ++k) {
      size_t refined = 0;
      const analysis::ChainOnset c = analysis::RefineChain(
          Chain(
              points, f, k, [](const PointResult& p) { return p.regime_strict; }, &refined),
          spec.refine_tolerance_rpm);
      if (!c.next_rpm) continue;
      RefinementPoint r;
      r.forcing = f;
      r.seed_index = k;
      r.round = refined;
      r.index = spec.RefinementIndex(f, k, refined);
      r.omega_rpm = *c.next_rpm;
      out.push_back(r);
    }
  }
  return out;
}

bool ForcingFinished(const SweepSpec& spec, size_t forcing,
                     const std::vector<PointResult>& points) {
  size_t seen = 0;
  for (const PointResult& p : points) {
    if (p.forcing != forcing) continue;
    if (!storage::IsTerminal(p.state)) return false;
    seen += !p.refinement;
  }
  return seen == spec.PointsPerForcing();
}

nlohmann::json OmegaCFitJson(const SweepSpec& spec, size_t forcing,
                             const std::vector<PointResult>& points) {
  const SweepForcing& f = spec.forcings[forcing];
  // Every seed's point enters the fit: the scatter between seeds is then the
  // residual the profile interval is made from.
  std::vector<double> x, y;
  std::vector<std::string> regimes;
  nlohmann::json used = nlohmann::json::array();
  nlohmann::json excluded = nlohmann::json::array();
  for (const PointResult& r : points) {
    if (r.forcing != forcing) continue;
    const size_t p = r.index;
    const double omega = r.omega_rpm;
    std::string reason;
    if (r.state != storage::RunState::kSucceeded) {
      reason = std::string(storage::RunStateName(r.state));
      if (!r.failure_reason.empty()) reason += ": " + r.failure_reason;
    } else if (!r.delta_k_min.has_value() || !std::isfinite(*r.delta_k_min)) {
      reason = "no Delta K_min (empty steady window)";
    }
    if (!reason.empty()) {
      excluded.push_back({{"point", p},
                          {"omega_rpm", omega},
                          {"state", storage::RunStateName(r.state)},
                          {"reason", reason}});
      continue;
    }
    x.push_back(omega);
    y.push_back(*r.delta_k_min);
    regimes.push_back(r.regime);
    used.push_back(p);
  }
  nlohmann::json j;
  j["forcing_index"] = forcing;
  j["forcing_key"] = f.key;
  j["label"] = f.label;
  j["amplitude"] = f.amplitude;
  j["frequency"] = f.frequency;
  j["used_points"] = used;
  j["excluded_points"] = excluded;
  // The runs' own regimes at the ends of the range rule out a contradicting
  // "no transition" answer (analysis::HingeOptions).
  const analysis::HingeOptions hinge_options = analysis::HingeOptionsFromRegimes(x, regimes);
  j["continuous_everywhere_allowed"] = hinge_options.allow_continuous_everywhere;
  j["discrete_everywhere_allowed"] = hinge_options.allow_discrete_everywhere;
  StatusOr<analysis::HingeFit> fit = analysis::FitHinge(x, y, hinge_options);
  if (!fit.ok()) {
    // Only non-finite inputs make FitHinge refuse; they were excluded above, so
    // this is a defensive answer rather than an expected one.
    j["outcome"] = analysis::HingeOutcomeName(analysis::HingeOutcome::kInsufficientData);
    j["n"] = x.size();
    j["error"] = fit.status().message();
    return j;
  }
  j["outcome"] = analysis::HingeOutcomeName(fit->outcome);
  j["n"] = fit->n;
  j["omega_c"] = JsonNum(fit->omega_c);
  j["c"] = JsonNum(fit->c);
  j["a"] = JsonNum(fit->a);
  j["sse"] = JsonNum(fit->sse);
  j["sse_line"] = JsonNum(fit->sse_line);
  j["sse_constant"] = JsonNum(fit->sse_constant);
  j["omega_c_stderr"] = JsonNum(fit->omega_c_stderr);
  j["interval"] = {{"low", JsonNum(fit->interval_low)},
                   {"high", JsonNum(fit->interval_high)},
                   {"low_bounded", fit->interval_low_bounded},
                   {"high_bounded", fit->interval_high_bounded}};
  j["omega_min"] = JsonNum(fit->x_min);
  j["omega_max"] = JsonNum(fit->x_max);
  return j;
}

namespace {

// An Omega_c fit the model fit uses: a measured Omega_c, or a bound.
struct ModelFitEntry {
  nlohmann::json fit;
  analysis::CriticalBound kind;
};

// Measured Omega_c from forcings with a transition; bounds from forcings with none
// in range (continuous everywhere: Omega_c <= the smallest Omega; discrete
// everywhere: Omega_c >= the largest); in forcing order. *measured counts the
// transitions; *excluded lists the forcings the fit cannot use, and why.
std::vector<ModelFitEntry> ModelFitEntries(const std::vector<nlohmann::json>& omega_c_fits,
                                           size_t* measured, nlohmann::json* excluded) {
  const std::string transition = analysis::HingeOutcomeName(analysis::HingeOutcome::kTransition);
  const std::string continuous =
      analysis::HingeOutcomeName(analysis::HingeOutcome::kContinuousEverywhere);
  const std::string discrete =
      analysis::HingeOutcomeName(analysis::HingeOutcome::kDiscreteEverywhere);
  std::vector<ModelFitEntry> entries;
  *measured = 0;
  *excluded = nlohmann::json::array();
  for (const nlohmann::json& f : omega_c_fits) {
    const std::string outcome = f.value("outcome", "");
    if (!f.contains("omega_c") || !f["omega_c"].is_number()) {
      excluded->push_back({{"forcing_index", f.value("forcing_index", 0)},
                           {"forcing_key", f.value("forcing_key", "")},
                           {"label", f.value("label", "")},
                           {"outcome", outcome.empty() ? "no fit" : outcome}});
      continue;
    }
    if (outcome == transition) {
      entries.push_back({f, analysis::CriticalBound::kMeasured});
      ++*measured;
    } else if (outcome == continuous) {
      entries.push_back({f, analysis::CriticalBound::kUpper});
    } else if (outcome == discrete) {
      entries.push_back({f, analysis::CriticalBound::kLower});
    }
  }
  std::sort(entries.begin(), entries.end(), [](const ModelFitEntry& a, const ModelFitEntry& b) {
    return a.fit.value("forcing_index", 0) < b.fit.value("forcing_index", 0);
  });
  return entries;
}

// A measured Omega_c's sigma (rpm): its bounded interval's width / 3.92, else its
// standard error; 0 when it has neither.
double MeasuredSigma(const nlohmann::json& f) {
  const nlohmann::json& in = f.contains("interval") ? f["interval"] : nlohmann::json::object();
  const double lo = NumOr(in, "low", NAN), hi = NumOr(in, "high", NAN);
  if (in.value("low_bounded", false) && in.value("high_bounded", false) && std::isfinite(lo) &&
      std::isfinite(hi) && hi > lo) {
    return (hi - lo) / 3.92;
  }
  const double se = NumOr(f, "omega_c_stderr", NAN);
  return std::isfinite(se) && se > 0 ? se : 0;
}

// The fit's points, weighted: a bound carries the median uncertainty of the
// measured points (the scale on which a violation is judged); all unweighted when
// any measured point lacks a sigma. Returns whether they are weighted.
bool ModelFitPoints(const std::vector<ModelFitEntry>& entries,
                    std::vector<analysis::CriticalPoint>* points) {
  std::vector<double> measured_sigmas;
  bool all_sigma = true;
  for (const ModelFitEntry& e : entries) {
    analysis::CriticalPoint cp;
    cp.amplitude_um = NumOr(e.fit, "amplitude", 0) * 1e6;
    cp.omega_c_rpm = e.fit["omega_c"].get<double>();
    cp.bound = e.kind;
    if (cp.bound == analysis::CriticalBound::kMeasured) {
      cp.sigma_rpm = MeasuredSigma(e.fit);
      all_sigma = all_sigma && cp.sigma_rpm > 0;
      if (cp.sigma_rpm > 0) measured_sigmas.push_back(cp.sigma_rpm);
    }
    points->push_back(cp);
  }
  double bound_sigma = 0;
  if (all_sigma && !measured_sigmas.empty()) {
    std::sort(measured_sigmas.begin(), measured_sigmas.end());
    const size_t m = measured_sigmas.size();
    bound_sigma = m % 2 ? measured_sigmas[m / 2]
                        : 0.5 * (measured_sigmas[m / 2 - 1] + measured_sigmas[m / 2]);
  }
  for (auto& p : *points) {
    if (!all_sigma) {
      p.sigma_rpm = 0;
    } else if (p.bound != analysis::CriticalBound::kMeasured) {
      p.sigma_rpm = bound_sigma;
    }
  }
  return all_sigma;
}

// The fit's parameters and diagnostics into j.
void AddModelFitResult(const analysis::ModelFitResult& fit, nlohmann::json* j) {
  (*j)["r1"] = JsonNum(fit.params.r1);
  (*j)["r2"] = JsonNum(fit.params.r2);
  (*j)["k"] = JsonNum(fit.params.k);
  (*j)["std_errors"] = {JsonNum(fit.std_errors[0]), JsonNum(fit.std_errors[1]),
                        JsonNum(fit.std_errors[2])};
  (*j)["std_errors_valid"] = fit.std_errors_valid;
  (*j)["chi2"] = JsonNum(fit.chi2);
  (*j)["rms_residual_rpm"] = JsonNum(fit.rms_residual_rpm);
  (*j)["converged"] = fit.converged;
  (*j)["r2_at_bound"] = fit.r2_at_bound;
  (*j)["iterations"] = fit.iterations;
  (*j)["bounds_violated"] = fit.bounds_violated;
}

}  // namespace

std::optional<nlohmann::json> ModelFitJson(const SweepSpec& spec,
                                           const std::vector<nlohmann::json>& omega_c_fits) {
  size_t measured = 0;
  nlohmann::json excluded;
  const std::vector<ModelFitEntry> entries = ModelFitEntries(omega_c_fits, &measured, &excluded);
  if (measured < 3) return std::nullopt;
  std::vector<analysis::CriticalPoint> points;
  const bool weighted = ModelFitPoints(entries, &points);
  analysis::ModelFitOptions options;
  options.initial.eps = spec.model_eps;
  nlohmann::json j;
  j["eps"] = spec.model_eps;
  j["weighted"] = weighted;
  nlohmann::json pts = nlohmann::json::array();
  StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(points, options);
  for (size_t i = 0; i < entries.size(); ++i) {
    const nlohmann::json& f = entries[i].fit;
    nlohmann::json p = {{"forcing_index", f.value("forcing_index", 0)},
                        {"forcing_key", f.value("forcing_key", "")},
                        {"amplitude_um", points[i].amplitude_um},
                        {"omega_c_rpm", points[i].omega_c_rpm},
                        {"sigma_rpm", points[i].sigma_rpm},
                        {"bound", CriticalBoundName(points[i].bound)}};
    p["residual_rpm"] = fit.ok() && i < fit->residuals_rpm.size() ? JsonNum(fit->residuals_rpm[i])
                                                                  : nlohmann::json(nullptr);
    pts.push_back(std::move(p));
  }
  j["points"] = pts;
  j["excluded_forcings"] = excluded;
  if (!fit.ok()) {
    j["error"] = fit.status().message();
    j["converged"] = false;
    return j;
  }
  AddModelFitResult(*fit, &j);
  return j;
}

}  // namespace drum::server
