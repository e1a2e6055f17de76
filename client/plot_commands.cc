// drumsim's `plot` commands: SVG + PNG via gnuplot (client/gnuplot_plot.h) plus the
// CSV behind each plot, from CSV files (`plot kt|hinge|critical|model`) or from
// drumsimd (`plot run` of a stored run, `plot sweep` of a sweep's points and fits).
// The drawings are client/kt_plot.h and client/fit_plots.h; units: time in s,
// energies in J, A in um, Omega in rpm. docs/analysis.md has examples; errors and
// exit codes: client/cli_errors.h.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "base/status.h"
#include "client/analysis_cli.h"
#include "client/csv_table.h"
#include "client/drum_client.h"
#include "client/fit_plots.h"
#include "client/gnuplot_plot.h"
#include "client/kt_plot.h"
#include "client/length_units.h"
#include "client/service_cli.h"
#include "client/sweep_view.h"
#include "convert/sample_conversion.h"
#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/model_fit.h"
#include "engine/analysis/selkov_model.h"
#include "engine/analysis/study_forcings.h"
#include "engine/sample.h"
#include "engine/scene.h"

namespace drum::client {
namespace {

using analysis::SelkovParams;

// ---- plot kt ------------------------------------------------------------------------

struct PlotKtArgs {
  std::string samples, out;
  KtPlotInput plot;
  bool window_given = false, energy_scale_given = false;  // flags on the command line
};

// `drumsim run` writes summary.json next to samples.csv, with the resolved
// scene: its steady window and m g d are the run's own, so a plot of that run
// shows the window its Delta K_min was taken over (flags still win).
void TakeWindowFromSummary(PlotKtArgs* a) {
  const std::filesystem::path summary =
      std::filesystem::path(a->samples).parent_path() / "summary.json";
  std::ifstream in(summary);
  if (!in) return;
  nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || !j.contains("scene")) return;
  StatusOr<engine::Scene> scene = engine::SceneFromJson(j["scene"]);
  if (!scene.ok()) return;
  KtPlotInput own;
  TakeWindowAndScaleFromScene(*scene, &own);
  if (!a->window_given) {
    a->plot.window_start = own.window_start;
    a->plot.window_end = own.window_end;
    std::cerr << "steady window " << own.window_start << "-" << own.window_end
              << " of the run, from " << summary.string() << "\n";
  }
  if (!a->energy_scale_given) a->plot.energy_scale = own.energy_scale;
}

int RunPlotKt(PlotKtArgs a) {
  if (a.samples.empty()) return FailUsage("--samples FILE is required");
  if (a.out.empty()) return FailUsage("--out PREFIX is required");
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", ".svg", ".png", ".gp"}, a.samples); !s.ok())
    return Fail(s);
  StatusOr<CsvTable> t = ReadCsv(a.samples, "--samples");
  if (!t.ok()) return Fail(t.status());
  TakeWindowFromSummary(&a);
  StatusOr<std::vector<std::vector<double>>> rows =
      ReadColumns(*t, {"time", "kinetic_translational", "kinetic_rigid"});
  if (!rows.ok()) return Fail(rows.status());
  const int angle_col = ColumnIndex(*t, "surface_angle");
  for (size_t r = 0; r < rows->size(); ++r) {
    engine::Sample s;
    s.index = static_cast<int64_t>(r);
    s.time = (*rows)[r][0];
    s.kinetic_translational = (*rows)[r][1];
    s.kinetic_rigid = (*rows)[r][2];
    if (angle_col >= 0) {
      StatusOr<double> ang = CellNumber(*t, r, angle_col);
      if (!ang.ok()) return Fail(ang.status());
      s.surface_angle = *ang;
    } else {
      s.surface_angle = kNaN;
    }
    a.plot.samples.push_back(s);
  }
  if (a.plot.samples.empty()) return FailUsage(a.samples + ": no data rows");
  if (Status s = WriteKtPlot(a.plot, a.out, std::cout); !s.ok()) return Fail(s);
  return 0;
}

// ---- plot run -----------------------------------------------------------------------

// `plot run`: `plot kt` of a drumsimd run, its stored samples and the steady
// window and grains of its resolved scene taken from the daemon's reply.
int PlotRun(DrumClient& client, const std::string& id, const std::string& out) {
  KtPlotInput plot;
  StatusOr<drum::v1::Run> run = ReadStoredSamples(
      client, id, [&](const drum::v1::Sample& s) { plot.samples.push_back(SampleFromProto(s)); });
  if (!run.ok()) return Fail(run.status());
  if (plot.samples.empty()) {
    return Fail(Status::FailedPrecondition("run " + id + " has no samples yet"));
  }
  plot.label = run->name().empty() ? id : run->name() + " (" + id + ")";
  nlohmann::json scene_json = nlohmann::json::parse(run->scene_json(), nullptr, false);
  if (StatusOr<engine::Scene> scene = engine::SceneFromJson(scene_json); scene.ok()) {
    TakeWindowAndScaleFromScene(*scene, &plot);
    std::cerr << "steady window " << plot.window_start << "-" << plot.window_end
              << " of the run, from run " << id << "\n";
  }
  if (Status s = WriteKtPlot(plot, out, std::cout); !s.ok()) return Fail(s);
  return kExitOk;
}

// ---- plot hinge ---------------------------------------------------------------------

struct PlotHingeArgs {
  std::string csv, out;
  double energy_scale = kDefaultEnergyScale;  // J, m g d: the plot's unit of Delta K_min
};

int RunPlotHinge(const PlotHingeArgs& a) {
  if (a.csv.empty()) return FailUsage("--csv FILE is required (columns forcing,omega,delta_k_min)");
  if (a.out.empty()) return FailUsage("--out PREFIX is required");
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", "_fits.csv", ".svg", ".png", ".gp"}, a.csv);
      !s.ok())
    return Fail(s);
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return Fail(t.status());
  StatusOr<int> fcol = RequireColumn(*t, "forcing");
  if (!fcol.ok()) return Fail(fcol.status());
  StatusOr<std::vector<std::vector<double>>> rows = ReadColumns(*t, {"omega", "delta_k_min"});
  if (!rows.ok()) return Fail(rows.status());
  std::vector<std::string> order;
  std::map<std::string, std::vector<size_t>> groups;
  for (size_t r = 0; r < rows->size(); ++r) {
    if ((*rows)[r][0] < 0) return Fail(RowError(*t, r, "omega", (*rows)[r][0], ">= 0 rpm"));
    const std::string& f = t->rows[r][*fcol];
    if (!groups.count(f)) order.push_back(f);
    groups[f].push_back(r);
  }
  if (order.empty()) return FailUsage(a.csv + ": no data rows");
  std::vector<HingeSeries> series;
  for (const std::string& name : order) {
    HingeSeries hs;
    hs.name = name;
    for (size_t r : groups[name]) {
      hs.omega.push_back((*rows)[r][0]);
      hs.delta_k_min.push_back((*rows)[r][1]);
    }
    StatusOr<std::vector<std::string>> regimes = ReadRegimes(*t, groups[name]);
    if (!regimes.ok()) return Fail(regimes.status());
    StatusOr<analysis::HingeFit> fit = analysis::FitHinge(
        hs.omega, hs.delta_k_min, analysis::HingeOptionsFromRegimes(hs.omega, *regimes));
    if (!fit.ok()) return Fail(fit.status());
    hs.fit = *fit;
    series.push_back(std::move(hs));
  }
  if (Status s = WriteHingePlot(series, a.out, std::cout, a.energy_scale); !s.ok()) return Fail(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv, " << a.out
            << "_mgd.csv, " << a.out << "_fits.csv, " << a.out << ".gp\n";
  return 0;
}

// ---- plot critical ------------------------------------------------------------------

struct PlotCriticalArgs {
  SelkovParams params;
  std::string csv, out;
  bool fit = false;
  std::vector<std::string> sweeps;
};

// The hinge Omega_c of each forcing of `s` with its interval (bounds as triangles).
void AddHingePoints(const drum::v1::Sweep& s, std::vector<CriticalPlotPoint>* points) {
  for (const auto& f : s.omega_c_fits()) {
    CriticalPlotPoint p;
    p.name = ForcingName(s, f.forcing_index());
    p.amplitude_um = AmplitudeUm(s, f.forcing_index());
    p.omega_c = f.omega_c();
    if (f.outcome() == drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE ||
        f.outcome() == drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE) {
      p.bound = f.outcome() == drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE ? "upper" : "lower";
      p.omega_c_low = p.omega_c_high = p.omega_c;
      points->push_back(p);
      continue;
    }
    if (f.outcome() != drum::v1::HINGE_OUTCOME_TRANSITION) continue;
    const double se = std::isfinite(f.omega_c_stderr()) ? 1.96 * f.omega_c_stderr() : 0.0;
    p.omega_c_low = std::isfinite(f.interval_low()) ? f.interval_low() : f.omega_c() - se;
    p.omega_c_high = std::isfinite(f.interval_high()) ? f.interval_high() : f.omega_c() + se;
    p.low_open = std::isfinite(f.interval_low()) && !f.interval_low_bounded();
    p.high_open = std::isfinite(f.interval_high()) && !f.interval_high_bounded();
    points->push_back(p);
  }
}

// One stored onset (a sweep's combined strict onset of one forcing).
struct OnsetForFit {
  std::string sweep_id, forcing;
  double amplitude_um = 0, frequency_hz = 0;
  drum::v1::OnsetBracket bracket;
};

// The onsets at the study's forcings as the fit's points (*in_fit: which of
// `onsets` are among them), each weighted as FitModelToOnsets says.
std::vector<analysis::CriticalPoint> OnsetFitPoints(const std::vector<OnsetForFit>& onsets,
                                                    std::vector<bool>* in_fit) {
  std::vector<analysis::CriticalPoint> pts;
  for (const OnsetForFit& o : onsets) {
    const bool study = analysis::FindStudyForcing(o.amplitude_um, o.frequency_hz) != nullptr;
    const drum::v1::OnsetBracket& b = o.bracket;
    in_fit->push_back(study);
    if (!study) continue;
    analysis::CriticalPoint p;
    p.amplitude_um = o.amplitude_um;
    p.omega_c_rpm = b.omega_rpm();
    if (b.outcome() == "between") {
      p.sigma_rpm = (b.high_rpm() - b.low_rpm()) / std::sqrt(12.0);
    } else {
      p.bound = b.outcome() == "always" ? analysis::CriticalBound::kUpper
                                        : analysis::CriticalBound::kLower;
    }
    pts.push_back(p);
  }
  // The fit takes sigmas for every point or none: a bound is weighted as a
  // bracket of the mean width; unweighted when a bracket is degenerate.
  bool all_sigma = true;
  double sigma_sum = 0;
  int measured = 0;
  for (const auto& p : pts) {
    if (p.bound != analysis::CriticalBound::kMeasured) continue;
    all_sigma = all_sigma && p.sigma_rpm > 0;
    sigma_sum += p.sigma_rpm;
    ++measured;
  }
  for (auto& p : pts) {
    if (!all_sigma || measured == 0) {
      p.sigma_rpm = 0;
    } else if (p.bound != analysis::CriticalBound::kMeasured) {
      p.sigma_rpm = sigma_sum / measured;
    }
  }
  return pts;
}

// Per onset, the given and the fitted model's Omega_c; then the rms of onset -
// model of each over the bracketed onsets in the fit.
Status PrintOnsetsAgainstModels(const std::vector<OnsetForFit>& onsets,
                                const std::vector<bool>& in_fit, const SelkovParams& given,
                                const SelkovParams& q) {
  std::printf("%-20s %-8s %8s %6s %-9s %12s %12s %12s\n", "SWEEP", "FORCING", "A_um", "STUDY",
              "ONSET", "OMEGA_RPM", "GIVEN_MODEL", "FITTED_MODEL");
  double sq_given = 0, sq_fitted = 0;
  int n_given = 0, n_fitted = 0;
  for (size_t i = 0; i < onsets.size(); ++i) {
    const OnsetForFit& o = onsets[i];
    StatusOr<std::optional<double>> mg = analysis::UpperCriticalOmegaIfAny(o.amplitude_um, given);
    StatusOr<std::optional<double>> mf = analysis::UpperCriticalOmegaIfAny(o.amplitude_um, q);
    if (!mg.ok()) return mg.status();
    if (!mf.ok()) return mf.status();
    const bool measured = o.bracket.outcome() == "between";
    if (in_fit[i] && measured && mg->has_value()) {
      sq_given += std::pow(o.bracket.omega_rpm() - **mg, 2);
      ++n_given;
    }
    if (in_fit[i] && measured && mf->has_value()) {
      sq_fitted += std::pow(o.bracket.omega_rpm() - **mf, 2);
      ++n_fitted;
    }
    std::printf("%-20s %-8s %8.4g %6s %-9s %12s %12s %12s\n", o.sweep_id.c_str(), o.forcing.c_str(),
                o.amplitude_um, in_fit[i] ? "yes" : "no", o.bracket.outcome().c_str(),
                Num(o.bracket.omega_rpm(), 4).c_str(),
                mg->has_value() ? Num(**mg, 4).c_str() : "none",
                mf->has_value() ? Num(**mf, 4).c_str() : "none");
  }
  auto rms = [](double sq, int n) { return n > 0 ? Num(std::sqrt(sq / n), 4) : std::string("-"); };
  std::printf("rms(onset - given model) at the study's forcings: %s rpm over %d onsets\n",
              rms(sq_given, n_given).c_str(), n_given);
  std::printf("rms(onset - fitted model) at the study's forcings: %s rpm over %d onsets\n",
              rms(sq_fitted, n_fitted).c_str(), n_fitted);
  return Status::Ok();
}

// `plot critical --sweep ... --fit`: (r1, r2, k) fitted to the onsets at the
// study's forcings (engine/analysis/study_forcings.h; others, such as h+, are
// listed but neither fitted nor in the rms), eps and the start from `given`.
// A bracketed onset is a measured point at its midpoint with the standard
// deviation of a uniform spread over the bracket (width / sqrt 12); "always" is
// an upper bound, "never" a lower one, each with the brackets' mean sigma. Prints the fit beside
// `given` and, per onset, both models' Omega_c; the rms in rpm of onset - model over the bracketed
// onsets at study forcings where the model has a critical speed.
StatusOr<analysis::SelkovParams> FitModelToOnsets(const std::vector<OnsetForFit>& onsets,
                                                  const SelkovParams& given) {
  std::vector<bool> in_fit;
  std::vector<analysis::CriticalPoint> pts = OnsetFitPoints(onsets, &in_fit);
  analysis::ModelFitOptions opt;
  opt.initial = given;
  StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(pts, opt);
  if (!fit.ok()) {
    return Status(fit.status().code(),
                  "model fit to the onsets at the study's forcings: " + fit.status().message());
  }
  const SelkovParams& q = fit->params;
  std::printf("\nmodel fitted to %zu onsets at the study's forcings (%s):\n", pts.size(),
              fit->weighted ? "weighted by the brackets" : "unweighted");
  std::printf("  fitted: r1 = %s +- %s, r2 = %s +- %s, k = %s +- %s (eps = %g%s)\n",
              Num(q.r1).c_str(), Num(fit->std_errors[0], 3).c_str(), Num(q.r2).c_str(),
              Num(fit->std_errors[1], 3).c_str(), Num(q.k).c_str(),
              Num(fit->std_errors[2], 3).c_str(), q.eps, fit->converged ? "" : ", NOT converged");
  std::printf("  given:  r1 = %s, r2 = %s, k = %s\n", Num(given.r1).c_str(), Num(given.r2).c_str(),
              Num(given.k).c_str());
  DRUM_RETURN_IF_ERROR(PrintOnsetsAgainstModels(onsets, in_fit, given, q));
  return q;
}

// `plot critical --sweep ID...`: Fig. 3b from the store: per forcing of every
// sweep the strict onset with its bracket and its band over the strict
// thresholds (onset fits), the hinge Omega_c (hinge fits), and the model's
// curve with the given (default: the study's) parameters.
int PlotCriticalFromSweeps(DrumClient& client, const PlotCriticalArgs& a) {
  if (a.out.empty()) return FailUsage("--out PREFIX is required");
  if (Status s = analysis::ValidateSelkovParams(a.params); !s.ok()) return Fail(s);
  std::vector<CriticalPlotPoint> points;
  std::vector<OnsetForFit> onsets;
  std::printf("%-20s %-8s %8s  %-28s %-20s %s\n", "SWEEP", "FORCING", "A_um", "ONSET (rpm)",
              "BAND 0.5-2 m g d", "HINGE OMEGA_C (rpm)");
  for (const std::string& id : a.sweeps) {
    StatusOr<drum::v1::Sweep> sweep = client.GetSweep(id);
    if (!sweep.ok()) return Fail(sweep.status());
    const drum::v1::Sweep& s = *sweep;
    AddHingePoints(s, &points);
    for (const auto& f : s.onset_fits()) {
      const drum::v1::OnsetBracket& b = f.combined();
      CriticalPlotPoint p;
      p.name = ForcingName(s, f.forcing_index());
      p.amplitude_um = AmplitudeUm(s, f.forcing_index());
      p.omega_c = b.omega_rpm();
      p.series = "onset";
      if (b.outcome() == "between") {
        p.omega_c_low = b.low_rpm();
        p.omega_c_high = b.high_rpm();
      } else if (b.outcome() == "always" || b.outcome() == "never") {
        p.bound = b.outcome() == "always" ? "upper" : "lower";
        p.omega_c_low = p.omega_c_high = p.omega_c;
      } else {
        continue;
      }
      points.push_back(p);
      const double f_hz = f.forcing_index() >= 0 && f.forcing_index() < s.forcings_size()
                              ? s.forcings(f.forcing_index()).frequency()
                              : 0.0;
      onsets.push_back({id, p.name, p.amplitude_um, f_hz, b});
      // The band as a bar only when every threshold has a bracketed onset.
      bool band_measured = f.band_size() > 0;
      for (const auto& t : f.band()) band_measured &= t.combined().outcome() == "between";
      if (band_measured && std::isfinite(f.band_low_rpm()) && std::isfinite(f.band_high_rpm())) {
        CriticalPlotPoint band = p;
        band.series = "band";
        band.bound.clear();
        band.omega_c = 0.5 * (f.band_low_rpm() + f.band_high_rpm());
        band.omega_c_low = f.band_low_rpm();
        band.omega_c_high = f.band_high_rpm();
        points.push_back(band);
      }
      std::string hinge = "-";
      for (const auto& h : s.omega_c_fits()) {
        if (h.forcing_index() == f.forcing_index()) hinge = Num(h.omega_c(), 4);
      }
      const std::string band_text =
          std::isfinite(f.band_low_rpm())
              ? "[" + Num(f.band_low_rpm(), 4) + ", " + Num(f.band_high_rpm(), 4) + "]"
              : "-";
      std::printf("%-20s %-8s %8.4g  %-28s %-20s %s\n", id.c_str(), p.name.c_str(), p.amplitude_um,
                  OnsetText(b).c_str(), band_text.c_str(), hinge.c_str());
    }
  }
  if (points.empty()) {
    return Fail(Status::FailedPrecondition("no onset or hinge fit in the sweeps yet"));
  }
  std::vector<ModelCurve> curves = {{"model (given parameters)", "given", a.params}};
  if (a.fit) {
    StatusOr<analysis::SelkovParams> fitted = FitModelToOnsets(onsets, a.params);
    if (!fitted.ok()) return Fail(fitted.status());
    curves.push_back({"model fitted to the onsets", "fitted", *fitted});
  }
  if (Status st = WriteCriticalPlot(points, curves, a.out, /*points_csv=*/true); !st.ok())
    return Fail(st);
  std::cout << "wrote " << a.out << ".{svg,png,gp,csv}, " << a.out << "_points.csv\n";
  return kExitOk;
}

int RunPlotCritical(const PlotCriticalArgs& a) {
  if (a.csv.empty()) {
    return FailUsage("--csv FILE is required (columns amplitude,omega_c,omega_c_low,omega_c_high)");
  }
  if (a.out.empty()) return FailUsage("--out PREFIX is required");
  if (Status s = analysis::ValidateSelkovParams(a.params); !s.ok()) return Fail(s);
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", ".svg", ".png", ".gp"}, a.csv); !s.ok())
    return Fail(s);
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return Fail(t.status());
  StatusOr<std::vector<std::vector<double>>> rows =
      ReadColumns(*t, {"amplitude", "omega_c", "omega_c_low", "omega_c_high"});
  if (!rows.ok()) return Fail(rows.status());
  for (size_t r = 0; r < rows->size(); ++r) {
    const auto& v = (*rows)[r];
    if (v[0] < 0) return Fail(RowError(*t, r, "amplitude", v[0], ">= 0 um"));
    if (v[2] > v[1]) return Fail(RowError(*t, r, "omega_c_low", v[2], "<= omega_c"));
    if (v[3] < v[1]) return Fail(RowError(*t, r, "omega_c_high", v[3], ">= omega_c"));
  }
  std::vector<std::pair<std::string, SelkovParams>> models = {
      {"model (given parameters)", a.params}};
  if (a.fit) {
    std::vector<analysis::CriticalPoint> pts;
    for (const auto& v : *rows) pts.push_back({v[0], v[1], (v[3] - v[2]) / 3.92});
    bool all_sigma = true;
    for (const auto& p : pts) all_sigma = all_sigma && p.sigma_rpm > 0;
    if (!all_sigma) {
      for (auto& p : pts) p.sigma_rpm = 0;  // unweighted when any interval is degenerate
    }
    analysis::ModelFitOptions opt;
    opt.initial = a.params;
    StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(pts, opt);
    if (!fit.ok()) return Fail(fit.status());
    std::cout << "fitted: r1 = " << Num(fit->params.r1) << " +- " << Num(fit->std_errors[0], 3)
              << ", r2 = " << Num(fit->params.r2) << " +- " << Num(fit->std_errors[1], 3)
              << ", k = " << Num(fit->params.k) << " +- " << Num(fit->std_errors[2], 3)
              << " (eps = " << fit->params.eps << ", rms residual " << Num(fit->rms_residual_rpm, 3)
              << " rpm" << (fit->converged ? "" : ", NOT converged") << ")\n";
    models.push_back({"model fitted to these points", fit->params});
  }
  std::vector<CriticalPlotPoint> points;
  // Optional columns low_open, high_open (0/1; plot sweep's PREFIX_critical_points.csv
  // has them): an interval end the fit could not bound, drawn as an arrow.
  const int low_open_col = ColumnIndex(*t, "low_open");
  const int high_open_col = ColumnIndex(*t, "high_open");
  for (size_t r = 0; r < rows->size(); ++r) {
    const auto& v = (*rows)[r];
    CriticalPlotPoint p{"", v[0], v[1], v[2], v[3], ""};
    for (const auto& [col, flag] :
         {std::pair{low_open_col, &p.low_open}, std::pair{high_open_col, &p.high_open}}) {
      if (col < 0) continue;
      StatusOr<double> open = CellNumber(*t, r, col);
      if (!open.ok()) return Fail(open.status());
      if (*open != 0 && *open != 1) {
        return Fail(RowError(*t, r, t->header[col], *open, "0 or 1"));
      }
      *flag = *open == 1;
    }
    points.push_back(p);
  }
  std::vector<ModelCurve> curves;
  for (size_t m = 0; m < models.size(); ++m) {
    curves.push_back({models[m].first, m == 0 ? "given" : "fitted", models[m].second});
  }
  if (Status s = WriteCriticalPlot(points, curves, a.out, /*points_csv=*/false); !s.ok())
    return Fail(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv (model curve), "
            << a.out << ".gp\n";
  return 0;
}

// ---- plot model ---------------------------------------------------------------------

struct PlotModelArgs {
  SelkovParams params;
  double amplitude = kNaN;
  std::vector<double> omegas;
  double t_end = 150, dt = 0.01, u0 = 0, v0 = 0;
  std::string out;
};

int RunPlotModel(const PlotModelArgs& a) {
  if (std::isnan(a.amplitude)) return FailUsage("--amplitude is required (A in um, >= 0)");
  if (a.omegas.empty()) return FailUsage("--omega is required (Omega in rpm; repeat for more)");
  if (a.out.empty()) return FailUsage("--out PREFIX is required");
  for (const Status& s : {CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"),
                          CheckRange("--t-end", a.t_end, 1e-9, 1e7, "0 < t_end <= 1e7"),
                          CheckRange("--dt", a.dt, 1e-9, a.t_end, "0 < dt <= t_end"),
                          analysis::ValidateSelkovParams(a.params)}) {
    if (!s.ok()) return Fail(s);
  }
  for (double w : a.omegas) {
    if (Status s = CheckRange("--omega", w, 0, 1e4, "0 <= Omega <= 10000 rpm"); !s.ok())
      return Fail(s);
  }
  analysis::IntegrationOptions opt;
  opt.t_end = a.t_end;
  opt.dt = a.dt;
  opt.u0 = a.u0;
  opt.v0 = a.v0;
  opt.estimate_error = false;
  const double steps = std::ceil(a.t_end / a.dt);
  opt.output_every = std::max(1, static_cast<int>(steps / 6000));
  std::vector<analysis::Trajectory> runs;
  for (double w : a.omegas) {
    StatusOr<analysis::Trajectory> t = analysis::IntegrateSelkov(a.amplitude, w, a.params, opt);
    if (!t.ok()) return Fail(t.status());
    runs.push_back(std::move(*t));
  }
  std::ostringstream csv;
  csv << "t";
  for (double w : a.omegas) csv << ",u_omega_" << Num(w);
  csv << "\n";
  std::vector<std::vector<double>> data;
  for (size_t i = 0; i < runs[0].t.size(); ++i) {
    std::vector<double> row = {runs[0].t[i]};
    csv << Num(runs[0].t[i], 10);
    for (const auto& r : runs) {
      row.push_back(r.u[i]);
      csv << "," << Num(r.u[i], 10);
    }
    csv << "\n";
    data.push_back(std::move(row));
  }
  if (Status s = WriteTextFile(a.out + ".csv", csv.str()); !s.ok()) return Fail(s);
  GnuplotScript gp;
  gp.AddDataBlock("u", data);
  std::string plot = "plot ";
  for (size_t k = 0; k < a.omegas.size(); ++k) {
    const analysis::FixedPoint fp = analysis::ComputeFixedPoint(a.amplitude, a.omegas[k], a.params);
    if (k) plot += ", ";
    plot += "$u using 1:" + std::to_string(k + 2) + " with lines lw 1.8 lc " +
            std::to_string(k + 1) + " title " +
            GnuplotQuote(
                "{/Symbol W} = " + Num(a.omegas[k]) + " rpm (" +
                (fp.unstable ? "limit cycle: discrete" : "stable fixed point: continuous") + ")");
  }
  gp.AddLine("set title " +
             GnuplotQuote("Self-oscillation model u(t) at A = " + Num(a.amplitude) + " " +
                          std::string(kPlotMicrometre) + " ({/Symbol e}=" + Num(a.params.eps) +
                          ", r_1=" + Num(a.params.r1) + ", r_2=" + Num(a.params.r2) +
                          ", k=" + Num(a.params.k) + ")"));
  gp.AddLine("set xlabel 'model time t (dimensionless)'");
  gp.AddLine("set ylabel 'u (potential-energy variable, dimensionless)'");
  gp.AddLine("set grid");
  gp.AddLine("set key top right opaque box");
  gp.AddLine(plot);
  if (Status s = RenderSvgAndPng(gp, a.out); !s.ok()) return Fail(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv, " << a.out
            << ".gp\n";
  return 0;
}

// ---- plot sweep ---------------------------------------------------------------------

// `plot sweep`: PREFIX_hinge.* and PREFIX_critical.* from the sweep's points and fits.
int PlotSweep(DrumClient& client, const std::string& id, const std::string& out) {
  if (out.empty()) return Fail(Status::InvalidArgument("--out PREFIX is required"));
  StatusOr<drum::v1::Sweep> sweep = client.GetSweep(id);
  if (!sweep.ok()) return Fail(sweep.status());
  const drum::v1::Sweep& s = *sweep;
  std::vector<HingeSeries> series;
  for (int i = 0; i < s.forcings_size(); ++i) {
    HingeSeries hs;
    hs.name = ForcingName(s, i) + " (A=" + CaptionNum(AmplitudeUm(s, i), 4) + " " +
              kPlotMicrometre + ", f=" + CaptionNum(s.forcings(i).frequency(), 4) + " Hz)";
    for (const auto& p : s.points()) {
      if (p.forcing_index() != i || p.run_state() != drum::v1::RUN_STATE_SUCCEEDED ||
          !p.has_delta_k_min()) {
        continue;
      }
      hs.omega.push_back(p.omega_rpm());
      hs.delta_k_min.push_back(p.delta_k_min());
    }
    for (const auto& f : s.omega_c_fits()) {
      if (f.forcing_index() == i) hs.fit = ToHingeFit(f);
    }
    series.push_back(std::move(hs));
  }
  const std::string hinge_prefix = out + "_hinge";
  // Delta K_min in units of m g d of the sweep's grains.
  double mgd = kDefaultEnergyScale;
  if (StatusOr<engine::Scene> base =
          engine::SceneFromJson(nlohmann::json::parse(s.base_scene_json(), nullptr, false));
      base.ok() && GrainEnergyScale(*base) > 0) {
    mgd = GrainEnergyScale(*base);
  }
  if (Status st = WriteHingePlot(series, hinge_prefix, std::cout, mgd); !st.ok()) return Fail(st);

  std::vector<CriticalPlotPoint> points;
  AddHingePoints(s, &points);
  std::vector<ModelCurve> curves;
  analysis::SelkovParams study;
  study.eps = s.model_eps() > 0 ? s.model_eps() : study.eps;
  if (s.has_model_fit() && s.model_fit().error().empty() && s.model_fit().r1() > 0 &&
      s.model_fit().k() > 0) {
    analysis::SelkovParams fitted;
    fitted.eps = s.model_fit().eps();
    fitted.r1 = s.model_fit().r1();
    fitted.r2 = s.model_fit().r2();
    fitted.k = s.model_fit().k();
    curves.push_back({"model fitted to this sweep", "fitted", fitted});
    curves.push_back({"the study's parameters", "study", study});
  } else {
    curves.push_back({"model, the study's parameters (no fit yet)", "study", study});
  }
  const std::string critical_prefix = out + "_critical";
  if (Status st = WriteCriticalPlot(points, curves, critical_prefix, /*points_csv=*/true); !st.ok())
    return Fail(st);
  std::cout << "wrote " << hinge_prefix << ".{svg,png,gp,csv}, " << hinge_prefix << "_mgd.csv, "
            << hinge_prefix << "_fits.csv, " << critical_prefix << ".{svg,png,gp,csv}, "
            << critical_prefix << "_points.csv\n";
  return kExitOk;
}

void AddPlotKtCommand(CLI::App* plot, int* exit_code) {
  auto kt = std::make_shared<PlotKtArgs>();
  CLI::App* plot_kt = plot->add_subcommand(
      "kt",
      "K(t) and K_rigid(t) of a run (samples CSV with columns time (s), "
      "kinetic_translational (J), kinetic_rigid (J)) with the steady window shaded");
  plot_kt->add_option("--samples", kt->samples, "samples CSV file");
  CLI::Option* kt_start =
      plot_kt->add_option("--window-start", kt->plot.window_start,
                          "steady window start (fraction of run; default: the run's own from "
                          "summary.json beside the samples, else 0.5)");
  CLI::Option* kt_end =
      plot_kt->add_option("--window-end", kt->plot.window_end,
                          "steady window end (fraction of run; default: the run's own, else 1)");
  CLI::Option* kt_scale = plot_kt->add_option("--energy-scale", kt->plot.energy_scale,
                                              "natural energy scale m g d (J) for the regime test "
                                              "(default: the run's grains, else 1.284e-8)");
  plot_kt->add_flag("--linear-y", kt->plot.linear_y, "linear instead of logarithmic energy axis");
  plot_kt->add_option("--out", kt->out, "output prefix");
  plot_kt->callback([kt, kt_start, kt_end, kt_scale, exit_code] {
    kt->window_given = kt_start->count() > 0 || kt_end->count() > 0;
    kt->energy_scale_given = kt_scale->count() > 0;
    *exit_code = RunPlotKt(*kt);
  });
}

void AddPlotHingeCommand(CLI::App* plot, int* exit_code) {
  auto ph = std::make_shared<PlotHingeArgs>();
  CLI::App* plot_hinge =
      plot->add_subcommand("hinge",
                           "Delta K_min(Omega) per forcing with hinge fits and Omega_c marked (CSV "
                           "columns forcing, omega (rpm), delta_k_min (J))");
  plot_hinge->add_option("--csv", ph->csv, "input CSV file");
  plot_hinge->add_option("--out", ph->out, "output prefix");
  plot_hinge->add_option("--energy-scale", ph->energy_scale,
                         "m g d of the grains (J): Delta K_min is drawn in its units (default "
                         "the paper's grains, 1.284e-8)");
  plot_hinge->callback([ph, exit_code] { *exit_code = RunPlotHinge(*ph); });
}

void AddPlotCriticalCommand(CLI::App* plot, int* exit_code) {
  auto pc = std::make_shared<PlotCriticalArgs>();
  CLI::App* plot_critical = plot->add_subcommand(
      "critical",
      "DEM critical speeds with error bars and the model's Hopf curve (CSV columns "
      "amplitude (um), omega_c, omega_c_low, omega_c_high (rpm))");
  auto pc_common = std::make_shared<Common>();
  plot_critical->add_option("--csv", pc->csv, "input CSV file");
  plot_critical->add_option(
      "--sweep", pc->sweeps,
      "instead of --csv: draw Fig. 3b from these drumsimd sweeps' stored fits (the strict "
      "onset with its bracket and its band over thresholds 0.5-2 m g d, the hinge Omega_c) "
      "with the model's curve; repeatable");
  AddCommon(plot_critical, pc_common);
  plot_critical->add_option("--out", pc->out, "output prefix");
  plot_critical->add_flag("--fit", pc->fit,
                          "also fit r1, r2, k to the points (weights from the intervals) and "
                          "draw the fitted curve; with --sweep: to the onsets at the study's "
                          "forcings, printing the rms of onset - model there");
  AddModelParamOptions(plot_critical, &pc->params);
  plot_critical->callback([pc, pc_common, exit_code] {
    if (!pc->sweeps.empty()) {
      if (!pc->csv.empty()) {
        *exit_code = FailUsage("--sweep and --csv exclude each other");
        return;
      }
      DrumClient client(pc_common->ClientOptions());
      *exit_code = PlotCriticalFromSweeps(client, *pc);
      return;
    }
    *exit_code = RunPlotCritical(*pc);
  });
}

void AddPlotModelCommand(CLI::App* plot, int* exit_code) {
  auto pm = std::make_shared<PlotModelArgs>();
  CLI::App* plot_model = plot->add_subcommand(
      "model", "u(t) of the model at one amplitude (um) and one or more drum speeds (rpm)");
  plot_model
      ->add_option("--amplitude", pm->amplitude,
                   "vibration amplitude A (um, >= 0; or with a unit: 0.8um, 800nm, 8e-7m)")
      ->transform(AmplitudeInMicrometres());
  plot_model->add_option("--omega", pm->omegas, "drum speed Omega (rpm); repeat for more curves");
  plot_model->add_option("--t-end", pm->t_end, "end time (model units)")->capture_default_str();
  plot_model->add_option("--dt", pm->dt, "RK4 step (model units)")->capture_default_str();
  plot_model->add_option("--u0", pm->u0, "initial u")->capture_default_str();
  plot_model->add_option("--v0", pm->v0, "initial v")->capture_default_str();
  plot_model->add_option("--out", pm->out, "output prefix");
  AddModelParamOptions(plot_model, &pm->params);
  plot_model->callback([pm, exit_code] { *exit_code = RunPlotModel(*pm); });
}

// `plot NAME ID --out PREFIX` against the daemon: the common client flags, the
// required id and prefix; `body` gets a client, the id and the prefix and
// returns the exit code.
void AddPlotFromDaemonCommand(
    CLI::App* plot, const std::string& name, const std::string& help, const std::string& id_help,
    int* exit_code, std::function<int(DrumClient&, const std::string&, const std::string&)> body) {
  auto* sub = plot->add_subcommand(name, help);
  auto common = std::make_shared<Common>();
  auto id = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  AddCommon(sub, common);
  sub->add_option("id", *id, id_help)->required();
  sub->add_option("--out", *out, "output prefix")->required();
  sub->callback([common, id, out, exit_code, body = std::move(body)] {
    DrumClient client(common->ClientOptions());
    *exit_code = body(client, *id, *out);
  });
}

void AddPlotSweepCommand(CLI::App* plot, int* exit_code) {
  AddPlotFromDaemonCommand(
      plot, "sweep",
      "a drumsimd sweep's plots: PREFIX_hinge (Delta K_min vs Omega with the hinge fits, "
      "Omega_c marked) and PREFIX_critical (Omega_c vs A in um with the model's Hopf curve), "
      "each .svg/.png/.gp/.csv",
      "sweep id", exit_code, PlotSweep);
}

// plot run: K(t) of a stored run with its own steady window.
void AddPlotRunCommand(CLI::App* plot, int* exit_code) {
  AddPlotFromDaemonCommand(
      plot, "run",
      "K(t) and K_rigid(t) of a drumsimd run with the steady window of its scene shaded and its "
      "Delta K_min and regime in the title: PREFIX.svg/.png/.gp/.csv (as plot kt)",
      "run id", exit_code, PlotRun);
}

}  // namespace

void AddPlotCommands(CLI::App& app, int* exit_code) {
  CLI::App* plot = app.add_subcommand(
      "plot", "plots as PREFIX.svg and PREFIX.png via gnuplot, plus PREFIX.csv (the data)");
  plot->require_subcommand(1);
  AddPlotKtCommand(plot, exit_code);
  AddPlotHingeCommand(plot, exit_code);
  AddPlotCriticalCommand(plot, exit_code);
  AddPlotModelCommand(plot, exit_code);
  AddPlotSweepCommand(plot, exit_code);
  AddPlotRunCommand(plot, exit_code);
}

}  // namespace drum::client
