// drumsim's `model` commands: the self-oscillation (Sel'kov) model of docs/science.md
// s.6 -- `model simulate` (RK4 solution u(t), v(t)), `model critical` (its Hopf
// curve Omega_c(A)) and `model fit` (r1, r2, k fitted to measured critical speeds).
// Units: A in um, Omega in rpm, model time dimensionless. docs/analysis.md has
// examples; errors and exit codes: client/cli_errors.h.
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "base/status.h"
#include "client/analysis_cli.h"
#include "client/csv_table.h"
#include "client/fit_plots.h"
#include "client/length_units.h"
#include "engine/analysis/model_fit.h"
#include "engine/analysis/selkov_model.h"

namespace drum::client {
namespace {

using analysis::SelkovParams;

// ---- model simulate -----------------------------------------------------------------

struct SimulateArgs {
  SelkovParams params;
  double amplitude = kNaN, omega = kNaN;
  analysis::IntegrationOptions integration;
  int every = 10;
};

int RunSimulate(const SimulateArgs& a) {
  if (std::isnan(a.amplitude)) return FailUsage("--amplitude is required (A in um, >= 0)");
  if (std::isnan(a.omega)) return FailUsage("--omega is required (Omega in rpm, >= 0)");
  for (const Status& s :
       {CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"),
        CheckRange("--omega", a.omega, 0, 1e4, "0 <= Omega <= 10000 rpm"),
        CheckRange("--t-end", a.integration.t_end, 1e-12, 1e9, "0 < t_end <= 1e9"),
        CheckRange("--dt", a.integration.dt, 1e-12, a.integration.t_end, "0 < dt <= t_end"),
        CheckRange("--every", a.every, 1, 1e9, "integer >= 1"),
        analysis::ValidateSelkovParams(a.params)}) {
    if (!s.ok()) return Fail(s);
  }
  analysis::IntegrationOptions opt = a.integration;
  opt.output_every = a.every;
  opt.estimate_error = true;
  StatusOr<analysis::Trajectory> t = analysis::IntegrateSelkov(a.amplitude, a.omega, a.params, opt);
  if (!t.ok()) return Fail(t.status());
  std::string out = "t,u,v\n";
  char buf[96];
  for (size_t i = 0; i < t->t.size(); ++i) {
    std::snprintf(buf, sizeof buf, "%.10g,%.10g,%.10g\n", t->t[i], t->u[i], t->v[i]);
    out += buf;
  }
  std::fwrite(out.data(), 1, out.size(), stdout);
  std::fflush(stdout);
  std::fprintf(stderr,
               "# error_estimate=%.3e (step doubling: max |y_dt - y_dt/2|/15 over the run; the "
               "rows are the dt/2 solution)\n",
               t->error_estimate);
  return 0;
}

// ---- model critical -----------------------------------------------------------------

struct CriticalArgs {
  SelkovParams params;
  double amplitude = kNaN, amplitude_min = kNaN, amplitude_max = kNaN;
  int points = 11;
  bool csv = false;
};

int RunCritical(const CriticalArgs& a) {
  if (Status s = analysis::ValidateSelkovParams(a.params); !s.ok()) return Fail(s);
  std::vector<double> amps;
  const bool single = !std::isnan(a.amplitude);
  const bool range = !std::isnan(a.amplitude_min) || !std::isnan(a.amplitude_max);
  if (single == range) {
    return FailUsage("give either --amplitude A or --amplitude-min/--amplitude-max (A in um)");
  }
  if (single) {
    if (Status s = CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"); !s.ok())
      return Fail(s);
    amps.push_back(a.amplitude);
  } else {
    if (std::isnan(a.amplitude_min) || std::isnan(a.amplitude_max)) {
      return FailUsage("a range needs both --amplitude-min and --amplitude-max (A in um)");
    }
    for (const Status& s :
         {CheckRange("--amplitude-min", a.amplitude_min, 0, 1e3, "0 <= A <= 1000 um"),
          CheckRange("--amplitude-max", a.amplitude_max, a.amplitude_min, 1e3,
                     "--amplitude-min <= A <= 1000 um"),
          CheckRange("--points", a.points, 2, 100000, "2 <= points <= 100000")}) {
      if (!s.ok()) return Fail(s);
    }
    for (int i = 0; i < a.points; ++i) {
      amps.push_back(a.amplitude_min + (a.amplitude_max - a.amplitude_min) * i / (a.points - 1));
    }
  }
  StatusOr<double> amax = analysis::MaxDiscreteAmplitude(a.params);
  if (!amax.ok()) return Fail(amax.status());
  std::ostringstream os;
  if (a.csv) {
    os << "amplitude,omega_c_upper,omega_c_lower,discrete\n";
  } else {
    os << "# Hopf curve of the self-oscillation model (eps=" << a.params.eps
       << ", r1=" << a.params.r1 << ", r2=" << a.params.r2 << ", k=" << a.params.k << ")\n";
    os << "# A in um, Omega in rpm; discrete (limit cycle) where the fixed point's trace > 0\n";
    os << "# A_max = " << Num(*amax) << " um: no discrete regime for any Omega >= 0 above it\n";
    char head[160];
    std::snprintf(head, sizeof head, "%10s  %16s  %16s  %s\n", "A_um", "omega_c_upper_rpm",
                  "omega_c_lower_rpm", "regime");
    os << head;
  }
  for (double amp : amps) {
    StatusOr<analysis::HopfCrossings> h = analysis::FindHopfCrossings(amp, a.params);
    if (!h.ok()) return Fail(h.status());
    const double up = h->omega_c_upper_rpm.value_or(kNaN);
    const double lo = h->omega_c_lower_rpm.value_or(kNaN);
    if (a.csv) {
      os << Num(amp, 10) << "," << Num(up, 10) << "," << Num(lo, 10) << ","
         << (h->AnyDiscrete() ? 1 : 0) << "\n";
      continue;
    }
    std::string words;
    if (!h->AnyDiscrete()) {
      words = "continuous for every Omega >= 0 (no discrete regime for any Omega >= 0 above A = " +
              Num(*amax) + " um)";
    } else {
      for (const auto& [r0, r1] : h->discrete_ranges_rpm) {
        if (!words.empty()) words += " and ";
        words += (r0 > 0 ? Num(r0) + " < " : std::string()) + "Omega < " + Num(r1);
      }
      words = "discrete for " + words + " rpm, continuous above";
    }
    char line[400];
    std::snprintf(line, sizeof line, "%10.4f  %16s  %16s  %s\n", amp,
                  std::isfinite(up) ? Num(up).c_str() : "-",
                  std::isfinite(lo) ? Num(lo).c_str() : "-", words.c_str());
    os << line;
  }
  std::cout << os.str();
  return 0;
}

// ---- model fit ----------------------------------------------------------------------

struct ModelFitArgs {
  SelkovParams params;
  std::string csv;
  std::string output = "text";
};

// Reads (A, Omega_c, sigma) points: columns amplitude, omega_c, and either sigma or
// omega_c_low/omega_c_high (a 95% interval: sigma = (high - low) / 3.92) or neither;
// optionally a column bound: "" or "measured" (omega_c is the measured value),
// "upper" (Omega_c <= omega_c: continuous at every speed tried) or "lower"
// (Omega_c >= omega_c: discrete at every speed tried).
StatusOr<std::vector<analysis::CriticalPoint>> ReadCriticalPoints(const std::string& path,
                                                                  const std::string& flag) {
  StatusOr<CsvTable> t = ReadCsv(path, flag);
  if (!t.ok()) return t.status();
  StatusOr<std::vector<std::vector<double>>> cols = ReadColumns(*t, {"amplitude", "omega_c"});
  if (!cols.ok()) return cols.status();
  const bool has_sigma = ColumnIndex(*t, "sigma") >= 0;
  const bool has_interval =
      ColumnIndex(*t, "omega_c_low") >= 0 && ColumnIndex(*t, "omega_c_high") >= 0;
  std::vector<std::vector<double>> extra;
  if (has_sigma || has_interval) {
    StatusOr<std::vector<std::vector<double>>> e =
        has_sigma ? ReadColumns(*t, {"sigma"}) : ReadColumns(*t, {"omega_c_low", "omega_c_high"});
    if (!e.ok()) return e.status();
    extra = *e;
  }
  const int bound_col = ColumnIndex(*t, "bound");
  std::vector<analysis::CriticalPoint> pts;
  for (size_t r = 0; r < cols->size(); ++r) {
    analysis::CriticalPoint p{(*cols)[r][0], (*cols)[r][1], 0.0};
    if (p.amplitude_um < 0) return RowError(*t, r, "amplitude", p.amplitude_um, ">= 0 um");
    if (bound_col >= 0 && static_cast<size_t>(bound_col) < t->rows[r].size()) {
      const std::string b = Trim(t->rows[r][bound_col]);
      if (b == "upper") {
        p.bound = analysis::CriticalBound::kUpper;
      } else if (b == "lower") {
        p.bound = analysis::CriticalBound::kLower;
      } else if (!b.empty() && b != "measured") {
        return Status::InvalidArgument(t->path + " line " + std::to_string(t->line_numbers[r]) +
                                       ": column 'bound' value '" + b +
                                       "' is invalid (allowed: measured, upper, lower or empty)");
      }
    }
    if (has_sigma) {
      p.sigma_rpm = extra[r][0];
      if (p.sigma_rpm <= 0) return RowError(*t, r, "sigma", p.sigma_rpm, "> 0 rpm");
    } else if (has_interval) {
      p.sigma_rpm = (extra[r][1] - extra[r][0]) / 3.92;
      if (!(p.sigma_rpm > 0)) {
        return RowError(*t, r, "omega_c_high", extra[r][1], "> omega_c_low");
      }
    }
    pts.push_back(p);
  }
  return pts;
}

int RunModelFit(const ModelFitArgs& a) {
  if (a.csv.empty())
    return FailUsage("--csv FILE is required (columns amplitude,omega_c[,sigma][,bound])");
  if (a.output != "text" && a.output != "json") {
    return FailUsage("-o/--output = '" + a.output + "' is invalid (allowed: text, json)");
  }
  StatusOr<std::vector<analysis::CriticalPoint>> pts = ReadCriticalPoints(a.csv, "--csv");
  if (!pts.ok()) return Fail(pts.status());
  analysis::ModelFitOptions opt;
  opt.initial = a.params;
  StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(*pts, opt);
  if (!fit.ok()) return Fail(fit.status());
  if (a.output == "json") {
    nlohmann::json j;
    j["eps"] = fit->params.eps;
    j["r1"] = fit->params.r1;
    j["r2"] = fit->params.r2;
    j["k"] = fit->params.k;
    j["std_errors"] = {{"r1", JsonNum(fit->std_errors[0])},
                       {"r2", JsonNum(fit->std_errors[1])},
                       {"k", JsonNum(fit->std_errors[2])}};
    j["chi2"] = fit->chi2;
    j["rms_residual_rpm"] = fit->rms_residual_rpm;
    j["weighted"] = fit->weighted;
    j["converged"] = fit->converged;
    j["r2_at_bound"] = fit->r2_at_bound;
    j["n"] = pts->size();
    j["bounds_violated"] = fit->bounds_violated;
    j["residuals_rpm"] = fit->residuals_rpm;
    std::cout << j.dump(2) << "\n";
  } else {
    std::cout << "model fit (eps fixed at " << fit->params.eps << ", " << pts->size() << " points, "
              << (fit->weighted ? "weighted by 1/sigma^2" : "unweighted")
              << (fit->converged ? ", converged" : ", NOT converged") << ")\n";
    const char* names[] = {"r1", "r2", "k"};
    const double vals[] = {fit->params.r1, fit->params.r2, fit->params.k};
    for (int i = 0; i < 3; ++i) {
      std::cout << "  " << names[i] << " = " << Num(vals[i]);
      if (i == 1 && fit->r2_at_bound) {
        std::cout << " (on its bound: the fit keeps r2 >= 0, g(Omega) >= 0)\n";
      } else {
        std::cout << " +- " << Num(fit->std_errors[i], 3) << "\n";
      }
    }
    std::cout << "  chi2 = " << Num(fit->chi2) << ", rms residual = " << Num(fit->rms_residual_rpm)
              << " rpm\n";
    for (size_t i = 0; i < pts->size(); ++i) {
      const analysis::CriticalPoint& p = (*pts)[i];
      const char* kind = p.bound == analysis::CriticalBound::kUpper   ? "Omega_c <="
                         : p.bound == analysis::CriticalBound::kLower ? "Omega_c >="
                                                                      : "Omega_c =";
      std::cout << "  A = " << Num(p.amplitude_um, 4) << " um: " << kind << " "
                << Num(p.omega_c_rpm, 4) << " rpm, model - data = " << Num(fit->residuals_rpm[i], 3)
                << " rpm\n";
    }
  }
  return 0;
}

}  // namespace

void AddModelCommands(CLI::App& app, int* exit_code) {
  CLI::App* model =
      app.add_subcommand("model", "the self-oscillation (Sel'kov) model: A in um, Omega in rpm");
  model->require_subcommand(1);

  auto sim = std::make_shared<SimulateArgs>();
  CLI::App* simulate = model->add_subcommand(
      "simulate",
      "integrate the model with RK4; CSV t,u,v on stdout, the step-doubling error estimate "
      "on stderr as '# error_estimate=...'");
  simulate
      ->add_option("--amplitude", sim->amplitude,
                   "vibration amplitude A (um, >= 0; or with a unit: 0.8um, 800nm, 8e-7m)")
      ->transform(AmplitudeInMicrometres());
  simulate->add_option("--omega", sim->omega, "drum speed Omega (rpm, >= 0)");
  simulate->add_option("--t-end", sim->integration.t_end, "end time (model units)")
      ->capture_default_str();
  simulate->add_option("--dt", sim->integration.dt, "RK4 step (model units)")
      ->capture_default_str();
  simulate->add_option("--u0", sim->integration.u0, "initial u")->capture_default_str();
  simulate->add_option("--v0", sim->integration.v0, "initial v")->capture_default_str();
  simulate->add_option("--every", sim->every, "print every N-th step")->capture_default_str();
  AddModelParamOptions(simulate, &sim->params);
  simulate->callback([sim, exit_code] { *exit_code = RunSimulate(*sim); });

  auto crit = std::make_shared<CriticalArgs>();
  CLI::App* critical = model->add_subcommand(
      "critical",
      "the Hopf curve Omega_c(A) (rpm) at one amplitude or over a range (A in um), both "
      "branches; discrete below the upper branch");
  critical
      ->add_option("--amplitude", crit->amplitude,
                   "one amplitude A (um, >= 0; or with a unit: 0.8um, 800nm, 8e-7m)")
      ->transform(AmplitudeInMicrometres());
  critical->add_option("--amplitude-min", crit->amplitude_min, "range start (um, or with a unit)")
      ->transform(AmplitudeInMicrometres());
  critical->add_option("--amplitude-max", crit->amplitude_max, "range end (um, or with a unit)")
      ->transform(AmplitudeInMicrometres());
  critical->add_option("--points", crit->points, "number of amplitudes in the range (>= 2)")
      ->capture_default_str();
  critical->add_flag("--csv", crit->csv,
                     "CSV amplitude,omega_c_upper,omega_c_lower,discrete instead of a table");
  AddModelParamOptions(critical, &crit->params);
  critical->callback([crit, exit_code] { *exit_code = RunCritical(*crit); });

  auto mfit = std::make_shared<ModelFitArgs>();
  CLI::App* model_fit = model->add_subcommand(
      "fit",
      "fit r1, r2, k (eps fixed) to measured critical speeds: CSV columns amplitude (um), "
      "omega_c (rpm), and optionally sigma (rpm) or omega_c_low,omega_c_high (95% interval), "
      "and bound (upper: Omega_c <= omega_c, continuous at every speed tried; lower: "
      "Omega_c >= omega_c; empty or measured: a measured Omega_c)");
  model_fit->add_option("--csv", mfit->csv, "input CSV file");
  model_fit->add_option("-o,--output", mfit->output, "text or json")->capture_default_str();
  AddModelParamOptions(model_fit, &mfit->params);
  model_fit->callback([mfit, exit_code] { *exit_code = RunModelFit(*mfit); });
}

}  // namespace drum::client
