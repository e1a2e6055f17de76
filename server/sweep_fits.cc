#include "server/sweep_fits.h"

#include <algorithm>
#include <cmath>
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
  if (auto it = j.find("delta_k_min"); it != j.end() && it->is_number() &&
                                      run.state == storage::RunState::kSucceeded) {
    p.delta_k_min = it->get<double>();
  }
  if (auto it = j.find("regime"); it != j.end() && it->is_string()) p.regime = it->get<std::string>();
  return p;
}

bool ForcingFinished(const SweepSpec& spec, size_t forcing, const std::vector<PointResult>& points) {
  const size_t n = spec.omega_rpm.size();
  for (size_t k = 0; k < n; ++k) {
    const size_t p = forcing * n + k;
    if (p >= points.size() || !storage::IsTerminal(points[p].state)) return false;
  }
  return true;
}

nlohmann::json OmegaCFitJson(const SweepSpec& spec, size_t forcing,
                             const std::vector<PointResult>& points) {
  const SweepForcing& f = spec.forcings[forcing];
  const size_t n = spec.omega_rpm.size();
  std::vector<double> x, y;
  nlohmann::json used = nlohmann::json::array();
  nlohmann::json excluded = nlohmann::json::array();
  for (size_t k = 0; k < n; ++k) {
    const size_t p = forcing * n + k;
    const double omega = spec.omega_rpm[k];
    const PointResult& r = points[p];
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
  StatusOr<analysis::HingeFit> fit = analysis::FitHinge(x, y);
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

std::optional<nlohmann::json> ModelFitJson(const SweepSpec& spec,
                                           const std::vector<nlohmann::json>& omega_c_fits) {
  const std::string transition = analysis::HingeOutcomeName(analysis::HingeOutcome::kTransition);
  std::vector<nlohmann::json> fits;
  for (const nlohmann::json& f : omega_c_fits) {
    if (f.value("outcome", "") == transition && f.contains("omega_c") && f["omega_c"].is_number()) {
      fits.push_back(f);
    }
  }
  if (fits.size() < 3) return std::nullopt;
  std::sort(fits.begin(), fits.end(), [](const nlohmann::json& a, const nlohmann::json& b) {
    return a.value("forcing_index", 0) < b.value("forcing_index", 0);
  });
  std::vector<analysis::CriticalPoint> points;
  bool all_sigma = true;
  for (const nlohmann::json& f : fits) {
    analysis::CriticalPoint cp;
    cp.amplitude_um = NumOr(f, "amplitude", 0) * 1e6;
    cp.omega_c_rpm = f["omega_c"].get<double>();
    double sigma = 0;
    const nlohmann::json& in = f.contains("interval") ? f["interval"] : nlohmann::json::object();
    const double lo = NumOr(in, "low", NAN), hi = NumOr(in, "high", NAN);
    if (in.value("low_bounded", false) && in.value("high_bounded", false) && std::isfinite(lo) &&
        std::isfinite(hi) && hi > lo) {
      sigma = (hi - lo) / 3.92;
    } else {
      const double se = NumOr(f, "omega_c_stderr", NAN);
      if (std::isfinite(se) && se > 0) sigma = se;
    }
    all_sigma = all_sigma && sigma > 0;
    cp.sigma_rpm = sigma;
    points.push_back(cp);
  }
  if (!all_sigma) {
    for (auto& p : points) p.sigma_rpm = 0;
  }
  analysis::ModelFitOptions options;
  options.initial.eps = spec.model_eps;
  nlohmann::json j;
  j["eps"] = spec.model_eps;
  j["weighted"] = all_sigma;
  nlohmann::json pts = nlohmann::json::array();
  StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(points, options);
  for (size_t i = 0; i < fits.size(); ++i) {
    nlohmann::json p = {{"forcing_index", fits[i].value("forcing_index", 0)},
                        {"forcing_key", fits[i].value("forcing_key", "")},
                        {"amplitude_um", points[i].amplitude_um},
                        {"omega_c_rpm", points[i].omega_c_rpm},
                        {"sigma_rpm", points[i].sigma_rpm}};
    p["residual_rpm"] = fit.ok() && i < fit->residuals_rpm.size()
                            ? JsonNum(fit->residuals_rpm[i])
                            : nlohmann::json(nullptr);
    pts.push_back(std::move(p));
  }
  j["points"] = pts;
  if (!fit.ok()) {
    j["error"] = fit.status().message();
    j["converged"] = false;
    return j;
  }
  j["r1"] = JsonNum(fit->params.r1);
  j["r2"] = JsonNum(fit->params.r2);
  j["k"] = JsonNum(fit->params.k);
  j["std_errors"] = {JsonNum(fit->std_errors[0]), JsonNum(fit->std_errors[1]),
                     JsonNum(fit->std_errors[2])};
  j["std_errors_valid"] = fit->std_errors_valid;
  j["chi2"] = JsonNum(fit->chi2);
  j["rms_residual_rpm"] = JsonNum(fit->rms_residual_rpm);
  j["converged"] = fit->converged;
  j["iterations"] = fit->iterations;
  return j;
}

}  // namespace drum::server
