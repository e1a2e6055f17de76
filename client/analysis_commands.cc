// About 960 lines, not split yet: issue 12 wants its CSV reader, the model,
// fit and plot commands in files of their own (and `plot run`/`plot sweep`
// moved here from client/sweep_commands.cc); until then, this file's sections
// ("---- ... ----") are those concepts.
// drumsim's analysis commands: `model` (simulate, critical, fit), `fit` (the hinge fit
// of Delta K_min(Omega)) and `plot` (kt, hinge, critical, model; SVG + PNG via gnuplot,
// plus the CSV behind each plot). docs/analysis.md documents them with examples.
//
// Exit codes: 0 success, 2 invalid input (the message names the flag or column, the
// value and the allowed range), 1 runtime failure (gnuplot, files).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/fit_plots.h"
#include "client/gnuplot_plot.h"
#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/model_fit.h"
#include "engine/analysis/run_analysis.h"
#include "engine/analysis/selkov_model.h"
#include "engine/sample.h"
#include "engine/scene.h"
#include "engine/status.h"

namespace drum::client {
namespace {

using analysis::SelkovParams;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// m g d for the default grains (d = 1 mm, 2500 kg/m^3): SCIENCE.md section 4.
constexpr double kDefaultEnergyScale = 1.308997e-6 * 9.81 * 1e-3;

int Fail(int code, const std::string& message) {
  std::cerr << "drumsim: error: " << message << "\n";
  return code;
}

int FailStatus(const Status& s) {
  return Fail(s.code() == StatusCode::kInvalidArgument ? 2 : 1, s.message());
}

nlohmann::json JsonNum(double v) {
  if (!std::isfinite(v)) return nullptr;
  return v;
}

// ---- CSV input ----------------------------------------------------------------------

struct CsvTable {
  std::string path;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::vector<int> line_numbers;  // 1-based file line of each row
};

std::string Trim(const std::string& s) {
  size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1]))) --e;
  return s.substr(b, e - b);
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream is(line);
  while (std::getline(is, cell, ',')) out.push_back(Trim(cell));
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

// Reads a comma-separated file with a header row; blank lines and lines starting with
// '#' are skipped.
StatusOr<CsvTable> ReadCsv(const std::string& path, const std::string& flag) {
  std::ifstream in(path);
  if (!in) return Status::InvalidArgument(flag + ": cannot open '" + path + "'");
  CsvTable t;
  t.path = path;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const std::string trimmed = Trim(line);
    if (trimmed.empty() || trimmed[0] == '#') continue;
    std::vector<std::string> cells = SplitCsvLine(trimmed);
    if (t.header.empty()) {
      t.header = cells;
      continue;
    }
    if (cells.size() != t.header.size()) {
      std::ostringstream os;
      os << path << " line " << line_no << ": " << cells.size() << " fields, the header has "
         << t.header.size();
      return Status::InvalidArgument(os.str());
    }
    t.rows.push_back(std::move(cells));
    t.line_numbers.push_back(line_no);
  }
  if (t.header.empty()) return Status::InvalidArgument(path + ": no header row");
  return t;
}

int ColumnIndex(const CsvTable& t, const std::string& name) {
  for (size_t i = 0; i < t.header.size(); ++i) {
    if (t.header[i] == name) return static_cast<int>(i);
  }
  return -1;
}

StatusOr<int> RequireColumn(const CsvTable& t, const std::string& name) {
  const int c = ColumnIndex(t, name);
  if (c < 0) {
    std::string have;
    for (const auto& h : t.header) have += (have.empty() ? "" : ",") + h;
    return Status::InvalidArgument(t.path + ": missing column '" + name + "' (header: " + have +
                                   ")");
  }
  return c;
}

StatusOr<double> CellNumber(const CsvTable& t, size_t row, int col) {
  const std::string& s = t.rows[row][col];
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size() || !std::isfinite(v)) {
    std::ostringstream os;
    os << t.path << " line " << t.line_numbers[row] << ": column '" << t.header[col] << "' value '"
       << s << "' is not a finite number";
    return Status::InvalidArgument(os.str());
  }
  return v;
}

Status RowError(const CsvTable& t, size_t row, const std::string& column, double value,
                const std::string& allowed) {
  std::ostringstream os;
  os << t.path << " line " << t.line_numbers[row] << ": column '" << column << "' value " << value
     << " is out of range (allowed: " << allowed << ")";
  return Status::InvalidArgument(os.str());
}

// Reads the named numeric columns; row-major result.
StatusOr<std::vector<std::vector<double>>> ReadColumns(const CsvTable& t,
                                                       const std::vector<std::string>& names) {
  std::vector<int> cols;
  for (const auto& n : names) {
    StatusOr<int> c = RequireColumn(t, n);
    if (!c.ok()) return c.status();
    cols.push_back(*c);
  }
  std::vector<std::vector<double>> out;
  for (size_t r = 0; r < t.rows.size(); ++r) {
    std::vector<double> row;
    for (int c : cols) {
      StatusOr<double> v = CellNumber(t, r, c);
      if (!v.ok()) return v.status();
      row.push_back(*v);
    }
    out.push_back(std::move(row));
  }
  return out;
}

// ---- shared option groups -----------------------------------------------------------

void AddModelParamOptions(CLI::App* cmd, SelkovParams* p) {
  cmd->add_option("--eps", p->eps, "model time-scale ratio eps (> 0)")->capture_default_str();
  cmd->add_option("--r1", p->r1, "g(Omega) = r1 (Omega + r2): slope r1, 1/rpm (> 0)")
      ->capture_default_str();
  cmd->add_option("--r2", p->r2, "g(Omega) offset r2, rpm (>= 0: g(Omega) >= 0 for Omega >= 0)")
      ->capture_default_str();
  cmd->add_option("--k", p->k, "f(A) = A^k exponent (> 0)")->capture_default_str();
}

Status CheckRange(const std::string& flag, double v, double lo, double hi,
                  const std::string& allowed) {
  if (!std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream os;
    os << flag << " = " << v << " is out of range (allowed: " << allowed << ")";
    return Status::InvalidArgument(os.str());
  }
  return Status::Ok();
}

// InvalidArgument if one of the files PREFIX + suffixes would overwrite `input`.
Status CheckOutputsSpareInput(const std::string& prefix, const std::vector<std::string>& suffixes,
                              const std::string& input) {
  std::error_code ec;
  const auto in = std::filesystem::weakly_canonical(input, ec);
  for (const auto& suffix : suffixes) {
    std::error_code ec2;
    const auto out = std::filesystem::weakly_canonical(prefix + suffix, ec2);
    if (!ec && !ec2 && in == out) {
      return Status::InvalidArgument("--out " + prefix + " would overwrite the input " + input +
                                     " (choose another prefix)");
    }
  }
  return Status::Ok();
}

// ---- model simulate -----------------------------------------------------------------

struct SimulateArgs {
  SelkovParams params;
  double amplitude = kNaN, omega = kNaN;
  analysis::IntegrationOptions integration;
  int every = 10;
};

int RunSimulate(const SimulateArgs& a) {
  if (std::isnan(a.amplitude)) return Fail(2, "--amplitude is required (A in um, >= 0)");
  if (std::isnan(a.omega)) return Fail(2, "--omega is required (Omega in rpm, >= 0)");
  for (const Status& s :
       {CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"),
        CheckRange("--omega", a.omega, 0, 1e4, "0 <= Omega <= 10000 rpm"),
        CheckRange("--t-end", a.integration.t_end, 1e-12, 1e9, "0 < t_end <= 1e9"),
        CheckRange("--dt", a.integration.dt, 1e-12, a.integration.t_end, "0 < dt <= t_end"),
        CheckRange("--every", a.every, 1, 1e9, "integer >= 1"),
        analysis::ValidateSelkovParams(a.params)}) {
    if (!s.ok()) return FailStatus(s);
  }
  analysis::IntegrationOptions opt = a.integration;
  opt.output_every = a.every;
  opt.estimate_error = true;
  StatusOr<analysis::Trajectory> t = analysis::IntegrateSelkov(a.amplitude, a.omega, a.params, opt);
  if (!t.ok()) return FailStatus(t.status());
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
  if (Status s = analysis::ValidateSelkovParams(a.params); !s.ok()) return FailStatus(s);
  std::vector<double> amps;
  const bool single = !std::isnan(a.amplitude);
  const bool range = !std::isnan(a.amplitude_min) || !std::isnan(a.amplitude_max);
  if (single == range) {
    return Fail(2, "give either --amplitude A or --amplitude-min/--amplitude-max (A in um)");
  }
  if (single) {
    if (Status s = CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"); !s.ok())
      return FailStatus(s);
    amps.push_back(a.amplitude);
  } else {
    if (std::isnan(a.amplitude_min) || std::isnan(a.amplitude_max)) {
      return Fail(2, "a range needs both --amplitude-min and --amplitude-max (A in um)");
    }
    for (const Status& s :
         {CheckRange("--amplitude-min", a.amplitude_min, 0, 1e3, "0 <= A <= 1000 um"),
          CheckRange("--amplitude-max", a.amplitude_max, a.amplitude_min, 1e3,
                     "--amplitude-min <= A <= 1000 um"),
          CheckRange("--points", a.points, 2, 100000, "2 <= points <= 100000")}) {
      if (!s.ok()) return FailStatus(s);
    }
    for (int i = 0; i < a.points; ++i) {
      amps.push_back(a.amplitude_min + (a.amplitude_max - a.amplitude_min) * i / (a.points - 1));
    }
  }
  StatusOr<double> amax = analysis::MaxDiscreteAmplitude(a.params);
  if (!amax.ok()) return FailStatus(amax.status());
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
    if (!h.ok()) return FailStatus(h.status());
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
    return Fail(2, "--csv FILE is required (columns amplitude,omega_c[,sigma][,bound])");
  if (a.output != "text" && a.output != "json") {
    return Fail(2, "-o/--output = '" + a.output + "' is invalid (allowed: text, json)");
  }
  StatusOr<std::vector<analysis::CriticalPoint>> pts = ReadCriticalPoints(a.csv, "--csv");
  if (!pts.ok()) return FailStatus(pts.status());
  analysis::ModelFitOptions opt;
  opt.initial = a.params;
  StatusOr<analysis::ModelFitResult> fit = analysis::FitSelkovModel(*pts, opt);
  if (!fit.ok()) return FailStatus(fit.status());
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

// The optional `regime` column (discrete, continuous, or empty) of a hinge CSV:
// the runs' own regimes, which veto a contradicting "no transition" answer as
// the service's fits do (analysis::HingeOptionsFromRegimes). Empty when absent.
StatusOr<std::vector<std::string>> ReadRegimes(const CsvTable& t, const std::vector<size_t>& rows) {
  std::vector<std::string> regimes;
  const int col = ColumnIndex(t, "regime");
  if (col < 0) return regimes;
  for (size_t r : rows) {
    const std::string& v = t.rows[r][col];
    if (v != "" && v != "discrete" && v != "continuous") {
      return Status::InvalidArgument(t.path + " line " + std::to_string(t.line_numbers[r]) +
                                     ": regime = '" + v +
                                     "' is invalid (allowed: discrete, continuous, or empty)");
    }
    regimes.push_back(v);
  }
  return regimes;
}

// ---- fit (hinge) --------------------------------------------------------------------

nlohmann::json HingeJson(const analysis::HingeFit& f) {
  nlohmann::json j;
  j["outcome"] = analysis::HingeOutcomeName(f.outcome);
  j["n"] = f.n;
  j["omega_c"] = JsonNum(f.omega_c);
  j["c"] = JsonNum(f.c);
  j["a"] = JsonNum(f.a);
  j["sse"] = JsonNum(f.sse);
  j["sse_line"] = JsonNum(f.sse_line);
  j["sse_constant"] = JsonNum(f.sse_constant);
  j["omega_c_stderr"] = JsonNum(f.omega_c_stderr);
  j["interval"] = {{"low", JsonNum(f.interval_low)},
                   {"high", JsonNum(f.interval_high)},
                   {"low_bounded", f.interval_low_bounded},
                   {"high_bounded", f.interval_high_bounded}};
  j["omega_min"] = f.x_min;
  j["omega_max"] = f.x_max;
  return j;
}

struct HingeArgs {
  std::string csv;
  std::string output = "text";
};

int RunHingeFit(const HingeArgs& a) {
  if (a.csv.empty()) return Fail(2, "--csv FILE is required (columns omega,delta_k_min)");
  if (a.output != "text" && a.output != "json") {
    return Fail(2, "-o/--output = '" + a.output + "' is invalid (allowed: text, json)");
  }
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return FailStatus(t.status());
  StatusOr<std::vector<std::vector<double>>> rows = ReadColumns(*t, {"omega", "delta_k_min"});
  if (!rows.ok()) return FailStatus(rows.status());
  std::vector<double> x, y;
  std::vector<size_t> all_rows;
  for (size_t r = 0; r < rows->size(); ++r) {
    if ((*rows)[r][0] < 0) return FailStatus(RowError(*t, r, "omega", (*rows)[r][0], ">= 0 rpm"));
    x.push_back((*rows)[r][0]);
    y.push_back((*rows)[r][1]);
    all_rows.push_back(r);
  }
  StatusOr<std::vector<std::string>> regimes = ReadRegimes(*t, all_rows);
  if (!regimes.ok()) return FailStatus(regimes.status());
  StatusOr<analysis::HingeFit> fit =
      analysis::FitHinge(x, y, analysis::HingeOptionsFromRegimes(x, *regimes));
  if (!fit.ok()) return FailStatus(fit.status());
  if (a.output == "json") {
    std::cout << HingeJson(*fit).dump(2) << "\n";
  } else {
    std::cout << HingeText(*fit);
  }
  return 0;
}

// ---- plot kt ------------------------------------------------------------------------

struct PlotKtArgs {
  std::string samples, out;
  double window_start = analysis::kDefaultWindowStart;
  double window_end = analysis::kDefaultWindowEnd;
  double energy_scale = kDefaultEnergyScale;
  bool linear = false;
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
  if (!a->window_given) {
    a->window_start = scene->steady_window_start;
    a->window_end = scene->steady_window_end;
    std::cerr << "steady window " << a->window_start << "-" << a->window_end << " of the run, from "
              << summary.string() << "\n";
  }
  const double mgd =
      scene->ParticleMass() * engine::Norm(scene->gravity) * scene->particle_diameter;
  if (!a->energy_scale_given && mgd > 0) a->energy_scale = mgd;
}

int RunPlotKt(PlotKtArgs a) {
  if (a.samples.empty()) return Fail(2, "--samples FILE is required");
  if (a.out.empty()) return Fail(2, "--out PREFIX is required");
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", ".svg", ".png", ".gp"}, a.samples); !s.ok())
    return FailStatus(s);
  StatusOr<CsvTable> t = ReadCsv(a.samples, "--samples");
  if (!t.ok()) return FailStatus(t.status());
  TakeWindowFromSummary(&a);
  StatusOr<std::vector<std::vector<double>>> rows =
      ReadColumns(*t, {"time", "kinetic_translational", "kinetic_rigid"});
  if (!rows.ok()) return FailStatus(rows.status());
  const int angle_col = ColumnIndex(*t, "surface_angle");
  std::vector<engine::Sample> samples;
  for (size_t r = 0; r < rows->size(); ++r) {
    engine::Sample s;
    s.index = static_cast<int64_t>(r);
    s.time = (*rows)[r][0];
    s.kinetic_translational = (*rows)[r][1];
    s.kinetic_rigid = (*rows)[r][2];
    if (angle_col >= 0) {
      StatusOr<double> ang = CellNumber(*t, r, angle_col);
      if (!ang.ok()) return FailStatus(ang.status());
      s.surface_angle = *ang;
    } else {
      s.surface_angle = kNaN;
    }
    samples.push_back(s);
  }
  if (samples.empty()) return Fail(2, a.samples + ": no data rows");
  StatusOr<analysis::RunAnalysis> ra =
      analysis::AnalyzeRun(samples, a.window_start, a.window_end, a.energy_scale);
  if (!ra.ok()) {
    return FailStatus(Status::InvalidArgument("--window-start/--window-end/--energy-scale: " +
                                              ra.status().message()));
  }
  std::ostringstream csv;
  csv << "time,kinetic_translational,kinetic_rigid,excess,in_window\n";
  std::vector<std::vector<double>> data;
  for (const auto& s : samples) {
    const bool in = s.time >= ra->window_start_s && s.time <= ra->window_end_s;
    csv << Num(s.time, 10) << "," << Num(s.kinetic_translational, 10) << ","
        << Num(s.kinetic_rigid, 10) << "," << Num(s.kinetic_translational - s.kinetic_rigid, 10)
        << "," << (in ? 1 : 0) << "\n";
    data.push_back({s.time, s.kinetic_translational, s.kinetic_rigid});
  }
  if (Status s = WriteTextFile(a.out + ".csv", csv.str()); !s.ok()) return FailStatus(s);

  GnuplotScript gp;
  gp.AddDataBlock("kt", data);
  std::ostringstream title;
  title << "K(t) and K_{rigid}(t); steady window " << Num(ra->window_start_s, 4) << "-"
        << Num(ra->window_end_s, 4) << " s: {/Symbol D}K_{min} = " << Num(ra->delta_k_min, 3)
        << " J, " << analysis::RegimeName(ra->regime) << ", " << ra->avalanche_count
        << " avalanches";
  if (std::isfinite(ra->mean_avalanche_period)) {
    title << ", period " << Num(ra->mean_avalanche_period, 3) << " s";
  }
  gp.AddLine("set title " + GnuplotQuote(title.str()));
  gp.AddLine("set xlabel 'time t (s)'");
  gp.AddLine("set ylabel 'kinetic energy (J)'");
  gp.AddLine("set grid");
  gp.AddLine("set key top right opaque box");
  if (!a.linear) gp.AddLine("set logscale y");
  gp.AddLine("set format y '%.0e'");
  gp.AddLine("set object 1 rect from " + Num(ra->window_start_s, 10) + ", graph 0 to " +
             Num(ra->window_end_s, 10) +
             ", graph 1 fillcolor rgb '#dde8f5' fillstyle solid 1.0 noborder behind");
  gp.AddLine(
      "plot $kt using 1:2 with lines lw 1.5 lc rgb '#c0392b' title 'K (translational)', "
      "$kt using 1:3 with lines lw 2 dt 2 lc rgb '#1f3b73' title 'K_{rigid} (co-rotating bed)', "
      "NaN with boxes fillcolor rgb '#dde8f5' fillstyle solid title 'steady window'");
  if (Status s = RenderSvgAndPng(gp, a.out); !s.ok()) return FailStatus(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv, " << a.out
            << ".gp\n";
  std::cout << "delta_k_min = " << Num(ra->delta_k_min) << " J, regime "
            << analysis::RegimeName(ra->regime) << ", avalanches " << ra->avalanche_count
            << ", mean period " << Num(ra->mean_avalanche_period) << " s\n";
  return 0;
}

// ---- plot hinge ---------------------------------------------------------------------

struct PlotHingeArgs {
  std::string csv, out;
};

int RunPlotHinge(const PlotHingeArgs& a) {
  if (a.csv.empty()) return Fail(2, "--csv FILE is required (columns forcing,omega,delta_k_min)");
  if (a.out.empty()) return Fail(2, "--out PREFIX is required");
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", "_fits.csv", ".svg", ".png", ".gp"}, a.csv);
      !s.ok())
    return FailStatus(s);
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return FailStatus(t.status());
  StatusOr<int> fcol = RequireColumn(*t, "forcing");
  if (!fcol.ok()) return FailStatus(fcol.status());
  StatusOr<std::vector<std::vector<double>>> rows = ReadColumns(*t, {"omega", "delta_k_min"});
  if (!rows.ok()) return FailStatus(rows.status());
  std::vector<std::string> order;
  std::map<std::string, std::vector<size_t>> groups;
  for (size_t r = 0; r < rows->size(); ++r) {
    if ((*rows)[r][0] < 0) return FailStatus(RowError(*t, r, "omega", (*rows)[r][0], ">= 0 rpm"));
    const std::string& f = t->rows[r][*fcol];
    if (!groups.count(f)) order.push_back(f);
    groups[f].push_back(r);
  }
  if (order.empty()) return Fail(2, a.csv + ": no data rows");
  std::vector<HingeSeries> series;
  for (const std::string& name : order) {
    HingeSeries hs;
    hs.name = name;
    for (size_t r : groups[name]) {
      hs.omega.push_back((*rows)[r][0]);
      hs.delta_k_min.push_back((*rows)[r][1]);
    }
    StatusOr<std::vector<std::string>> regimes = ReadRegimes(*t, groups[name]);
    if (!regimes.ok()) return FailStatus(regimes.status());
    StatusOr<analysis::HingeFit> fit = analysis::FitHinge(
        hs.omega, hs.delta_k_min, analysis::HingeOptionsFromRegimes(hs.omega, *regimes));
    if (!fit.ok()) return FailStatus(fit.status());
    hs.fit = *fit;
    series.push_back(std::move(hs));
  }
  if (Status s = WriteHingePlot(series, a.out, std::cout); !s.ok()) return FailStatus(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv, " << a.out
            << "_fits.csv, " << a.out << ".gp\n";
  return 0;
}

// ---- plot critical ------------------------------------------------------------------

struct PlotCriticalArgs {
  SelkovParams params;
  std::string csv, out;
  bool fit = false;
};

int RunPlotCritical(const PlotCriticalArgs& a) {
  if (a.csv.empty()) {
    return Fail(2, "--csv FILE is required (columns amplitude,omega_c,omega_c_low,omega_c_high)");
  }
  if (a.out.empty()) return Fail(2, "--out PREFIX is required");
  if (Status s = analysis::ValidateSelkovParams(a.params); !s.ok()) return FailStatus(s);
  if (Status s = CheckOutputsSpareInput(a.out, {".csv", ".svg", ".png", ".gp"}, a.csv); !s.ok())
    return FailStatus(s);
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return FailStatus(t.status());
  StatusOr<std::vector<std::vector<double>>> rows =
      ReadColumns(*t, {"amplitude", "omega_c", "omega_c_low", "omega_c_high"});
  if (!rows.ok()) return FailStatus(rows.status());
  for (size_t r = 0; r < rows->size(); ++r) {
    const auto& v = (*rows)[r];
    if (v[0] < 0) return FailStatus(RowError(*t, r, "amplitude", v[0], ">= 0 um"));
    if (v[2] > v[1]) return FailStatus(RowError(*t, r, "omega_c_low", v[2], "<= omega_c"));
    if (v[3] < v[1]) return FailStatus(RowError(*t, r, "omega_c_high", v[3], ">= omega_c"));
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
    if (!fit.ok()) return FailStatus(fit.status());
    std::cout << "fitted: r1 = " << Num(fit->params.r1) << " +- " << Num(fit->std_errors[0], 3)
              << ", r2 = " << Num(fit->params.r2) << " +- " << Num(fit->std_errors[1], 3)
              << ", k = " << Num(fit->params.k) << " +- " << Num(fit->std_errors[2], 3)
              << " (eps = " << fit->params.eps << ", rms residual " << Num(fit->rms_residual_rpm, 3)
              << " rpm" << (fit->converged ? "" : ", NOT converged") << ")\n";
    models.push_back({"model fitted to these points", fit->params});
  }
  std::vector<CriticalPlotPoint> points;
  for (const auto& v : *rows) points.push_back({"", v[0], v[1], v[2], v[3], ""});
  std::vector<ModelCurve> curves;
  for (size_t m = 0; m < models.size(); ++m) {
    curves.push_back({models[m].first, m == 0 ? "given" : "fitted", models[m].second});
  }
  if (Status s = WriteCriticalPlot(points, curves, a.out, /*points_csv=*/false); !s.ok())
    return FailStatus(s);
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
  if (std::isnan(a.amplitude)) return Fail(2, "--amplitude is required (A in um, >= 0)");
  if (a.omegas.empty()) return Fail(2, "--omega is required (Omega in rpm; repeat for more)");
  if (a.out.empty()) return Fail(2, "--out PREFIX is required");
  for (const Status& s : {CheckRange("--amplitude", a.amplitude, 0, 1e3, "0 <= A <= 1000 um"),
                          CheckRange("--t-end", a.t_end, 1e-9, 1e7, "0 < t_end <= 1e7"),
                          CheckRange("--dt", a.dt, 1e-9, a.t_end, "0 < dt <= t_end"),
                          analysis::ValidateSelkovParams(a.params)}) {
    if (!s.ok()) return FailStatus(s);
  }
  for (double w : a.omegas) {
    if (Status s = CheckRange("--omega", w, 0, 1e4, "0 <= Omega <= 10000 rpm"); !s.ok())
      return FailStatus(s);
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
    if (!t.ok()) return FailStatus(t.status());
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
  if (Status s = WriteTextFile(a.out + ".csv", csv.str()); !s.ok()) return FailStatus(s);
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
  gp.AddLine("set title " + GnuplotQuote("Self-oscillation model u(t) at A = " + Num(a.amplitude) +
                                         " {/Symbol m}m ({/Symbol e}=" + Num(a.params.eps) +
                                         ", r_1=" + Num(a.params.r1) + ", r_2=" + Num(a.params.r2) +
                                         ", k=" + Num(a.params.k) + ")"));
  gp.AddLine("set xlabel 'model time t (dimensionless)'");
  gp.AddLine("set ylabel 'u (potential-energy variable, dimensionless)'");
  gp.AddLine("set grid");
  gp.AddLine("set key top right opaque box");
  gp.AddLine(plot);
  if (Status s = RenderSvgAndPng(gp, a.out); !s.ok()) return FailStatus(s);
  std::cout << "wrote " << a.out << ".svg, " << a.out << ".png, " << a.out << ".csv, " << a.out
            << ".gp\n";
  return 0;
}

}  // namespace

int PlotKtOfSamples(const std::string& samples_csv, const std::string& out_prefix) {
  PlotKtArgs a;
  a.samples = samples_csv;
  a.out = out_prefix;
  return RunPlotKt(a);
}

void AddAnalysisCommands(CLI::App& app, int* exit_code) {
  // ---- model ----
  CLI::App* model =
      app.add_subcommand("model", "the self-oscillation (Sel'kov) model: A in um, Omega in rpm");
  model->require_subcommand(1);

  auto sim = std::make_shared<SimulateArgs>();
  CLI::App* simulate = model->add_subcommand(
      "simulate",
      "integrate the model with RK4; CSV t,u,v on stdout, the step-doubling error estimate "
      "on stderr as '# error_estimate=...'");
  simulate->add_option("--amplitude", sim->amplitude, "vibration amplitude A (um, >= 0)");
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
  critical->add_option("--amplitude", crit->amplitude, "one amplitude A (um, >= 0)");
  critical->add_option("--amplitude-min", crit->amplitude_min, "range start (um)");
  critical->add_option("--amplitude-max", crit->amplitude_max, "range end (um)");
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

  // ---- fit ----
  auto hfit = std::make_shared<HingeArgs>();
  CLI::App* fit = app.add_subcommand(
      "fit",
      "hinge fit Delta K_min = max(c, c + a (Omega - Omega_c)) to a CSV with columns "
      "omega (rpm), delta_k_min (J), and optionally regime (discrete/continuous: the runs' own "
      "regimes, which veto a contradicting 'no transition' answer exactly as drumsimd's sweep "
      "fits do)");
  fit->add_option("--csv", hfit->csv, "input CSV file (header row)");
  fit->add_option("-o,--output", hfit->output, "text or json")->capture_default_str();
  fit->callback([hfit, exit_code] { *exit_code = RunHingeFit(*hfit); });

  // ---- plot ----
  CLI::App* plot = app.add_subcommand(
      "plot", "plots as PREFIX.svg and PREFIX.png via gnuplot, plus PREFIX.csv (the data)");
  plot->require_subcommand(1);

  auto kt = std::make_shared<PlotKtArgs>();
  CLI::App* plot_kt = plot->add_subcommand(
      "kt",
      "K(t) and K_rigid(t) of a run (samples CSV with columns time (s), "
      "kinetic_translational (J), kinetic_rigid (J)) with the steady window shaded");
  plot_kt->add_option("--samples", kt->samples, "samples CSV file");
  CLI::Option* kt_start =
      plot_kt->add_option("--window-start", kt->window_start,
                          "steady window start (fraction of run; default: the run's own from "
                          "summary.json beside the samples, else 0.5)");
  CLI::Option* kt_end =
      plot_kt->add_option("--window-end", kt->window_end,
                          "steady window end (fraction of run; default: the run's own, else 1)");
  CLI::Option* kt_scale = plot_kt->add_option("--energy-scale", kt->energy_scale,
                                              "natural energy scale m g d (J) for the regime test "
                                              "(default: the run's grains, else 1.284e-8)");
  plot_kt->add_flag("--linear-y", kt->linear, "linear instead of logarithmic energy axis");
  plot_kt->add_option("--out", kt->out, "output prefix");
  plot_kt->callback([kt, kt_start, kt_end, kt_scale, exit_code] {
    kt->window_given = kt_start->count() > 0 || kt_end->count() > 0;
    kt->energy_scale_given = kt_scale->count() > 0;
    *exit_code = RunPlotKt(*kt);
  });

  auto ph = std::make_shared<PlotHingeArgs>();
  CLI::App* plot_hinge =
      plot->add_subcommand("hinge",
                           "Delta K_min(Omega) per forcing with hinge fits and Omega_c marked (CSV "
                           "columns forcing, omega (rpm), delta_k_min (J))");
  plot_hinge->add_option("--csv", ph->csv, "input CSV file");
  plot_hinge->add_option("--out", ph->out, "output prefix");
  plot_hinge->callback([ph, exit_code] { *exit_code = RunPlotHinge(*ph); });

  auto pc = std::make_shared<PlotCriticalArgs>();
  CLI::App* plot_critical = plot->add_subcommand(
      "critical",
      "DEM critical speeds with error bars and the model's Hopf curve (CSV columns "
      "amplitude (um), omega_c, omega_c_low, omega_c_high (rpm))");
  plot_critical->add_option("--csv", pc->csv, "input CSV file");
  plot_critical->add_option("--out", pc->out, "output prefix");
  plot_critical->add_flag("--fit", pc->fit,
                          "also fit r1, r2, k to the points (weights from the intervals) and "
                          "draw the fitted curve");
  AddModelParamOptions(plot_critical, &pc->params);
  plot_critical->callback([pc, exit_code] { *exit_code = RunPlotCritical(*pc); });

  auto pm = std::make_shared<PlotModelArgs>();
  CLI::App* plot_model = plot->add_subcommand(
      "model", "u(t) of the model at one amplitude (um) and one or more drum speeds (rpm)");
  plot_model->add_option("--amplitude", pm->amplitude, "vibration amplitude A (um, >= 0)");
  plot_model->add_option("--omega", pm->omegas, "drum speed Omega (rpm); repeat for more curves");
  plot_model->add_option("--t-end", pm->t_end, "end time (model units)")->capture_default_str();
  plot_model->add_option("--dt", pm->dt, "RK4 step (model units)")->capture_default_str();
  plot_model->add_option("--u0", pm->u0, "initial u")->capture_default_str();
  plot_model->add_option("--v0", pm->v0, "initial v")->capture_default_str();
  plot_model->add_option("--out", pm->out, "output prefix");
  AddModelParamOptions(plot_model, &pm->params);
  plot_model->callback([pm, exit_code] { *exit_code = RunPlotModel(*pm); });
}

}  // namespace drum::client
