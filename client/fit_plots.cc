#include "client/fit_plots.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>

#include "client/gnuplot_plot.h"
#include "client/length_units.h"

namespace drum::client {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The model's upper and lower branches from A = 0 to a_hi (um).
StatusOr<std::vector<std::vector<double>>> HopfCurve(const analysis::SelkovParams& p, double a_hi) {
  std::vector<std::vector<double>> rows;
  const int n = 400;
  std::vector<double> amps;
  for (int i = 0; i <= n; ++i) amps.push_back(a_hi * i / n);
  // The branches fold steeply just below A_max: resolve that end geometrically.
  StatusOr<double> amax = analysis::MaxDiscreteAmplitude(p);
  if (!amax.ok()) return amax.status();
  for (int j = 2; j <= 40; ++j) amps.push_back(*amax * (1.0 - std::pow(10.0, -0.2 * j)));
  amps.push_back(*amax * (1.0 - 1e-9));
  // A small k makes f = A^k rise steeply from A = 0: resolve that end too.
  for (int j = 1; j <= 40; ++j) amps.push_back(a_hi * std::pow(10.0, -0.1 * j));
  std::sort(amps.begin(), amps.end());
  for (double amp : amps) {
    StatusOr<analysis::HopfCrossings> h = analysis::FindHopfCrossings(amp, p);
    if (!h.ok()) return h.status();
    rows.push_back({amp, h->omega_c_upper_rpm.value_or(kNaN), h->omega_c_lower_rpm.value_or(kNaN)});
  }
  return rows;
}

}  // namespace

std::string Num(double v, int digits) {
  if (!std::isfinite(v)) return "nan";
  std::ostringstream os;
  os.precision(digits);
  os << v;
  return os.str();
}

std::string CaptionNum(double v, int digits) { return std::isfinite(v) ? Num(v, digits) : "n/a"; }

Status WriteTextFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  if (!out) return Status::DataLoss("cannot write " + path);
  out << text;
  if (!out) return Status::DataLoss("cannot write " + path);
  return Status::Ok();
}

std::string HingeText(const analysis::HingeFit& f) {
  std::ostringstream os;
  os << "outcome: " << analysis::HingeOutcomeName(f.outcome) << " (" << f.n << " points, Omega "
     << Num(f.x_min) << " to " << Num(f.x_max) << " rpm)\n";
  switch (f.outcome) {
    case analysis::HingeOutcome::kInsufficientData:
      os << "  the hinge fit needs at least 3 points with 3 distinct Omega values\n";
      return os.str();
    case analysis::HingeOutcome::kContinuousEverywhere:
      os << "  no transition in range: Delta K_min rises linearly over the whole range, "
            "Omega_c <= "
         << Num(f.x_min) << " rpm\n";
      break;
    case analysis::HingeOutcome::kDiscreteEverywhere:
      os << "  no transition in range: Delta K_min is flat over the whole range, Omega_c >= "
         << Num(f.x_max) << " rpm\n";
      break;
    case analysis::HingeOutcome::kTransition: {
      os << "  Omega_c = " << Num(f.omega_c) << " rpm";
      if (std::isfinite(f.interval_low)) {
        os << "   95% profile interval [" << (f.interval_low_bounded ? "" : "<=")
           << Num(f.interval_low) << ", " << (f.interval_high_bounded ? "" : ">=")
           << Num(f.interval_high) << "] rpm";
      }
      if (std::isfinite(f.omega_c_stderr)) {
        os << "   standard error " << Num(f.omega_c_stderr, 3) << " rpm";
      }
      os << "\n";
      break;
    }
  }
  os << "  c = " << Num(f.c) << " J   a = " << Num(f.a) << " J/rpm   SSE = " << Num(f.sse)
     << " J^2\n";
  return os.str();
}

namespace {

// What WriteHingePlot builds up over its series: the script, the three CSVs, the
// plot command's terms, the next arrow's number and the series drawn so far.
struct HingePlotParts {
  GnuplotScript gp;
  std::ostringstream csv, fits, drawn_csv;
  std::string plot = "plot ";
  int arrow = 1;
  size_t drawn = 0;
};

// A fitted series' hinge on the plot: at a transition a dotted line at Omega_c
// with its value up the line; the outcome in the key otherwise.
void MarkHingeFit(const analysis::HingeFit& fit, const std::string& colour, HingePlotParts* parts,
                  std::string* label) {
  const std::string lc = " lc rgb '" + colour + "'";
  if (fit.outcome == analysis::HingeOutcome::kTransition) {
    *label += " ({/Symbol W}_c = " + CaptionNum(fit.omega_c, 3) + " rpm)";
    const int n = parts->arrow++;
    parts->gp.AddLine("set arrow " + std::to_string(n) + " from " + Num(fit.omega_c, 10) +
                      ", graph 0 to " + Num(fit.omega_c, 10) + ", graph 1 nohead dt 3" + lc);
    // The line's label: its value, up the line, in the series' colour.
    parts->gp.AddLine("set label " + std::to_string(n) + " " +
                      GnuplotQuote("{/Symbol W}_c = " + CaptionNum(fit.omega_c, 3)) + " at " +
                      Num(fit.omega_c, 10) + ", graph " + Num(0.04 + 0.07 * (n - 1), 3) +
                      " rotate by 90 left offset character -0.8, 0 tc rgb '" + colour + "'");
  } else {
    // "discrete_everywhere" -> "discrete everywhere" ('_' is a subscript in enhanced text).
    std::string outcome = analysis::HingeOutcomeName(fit.outcome);
    std::replace(outcome.begin(), outcome.end(), '_', ' ');
    *label += " (" + outcome + ")";
  }
}

// Series g: its rows in the CSVs, its fit in `log` and the fits CSV, and its
// points and hinge on the plot (none if it has no points).
void AddHingeSeries(const HingeSeries& s, size_t g, double mgd, std::ostream& log,
                    HingePlotParts* parts) {
  const std::string& name = s.name;
  const bool has_fit =
      s.fit.has_value() && s.fit->outcome != analysis::HingeOutcome::kInsufficientData;
  if (s.fit) {
    const analysis::HingeFit& fit = *s.fit;
    log << "forcing " << name << ": " << HingeText(fit);
    parts->fits << name << "," << analysis::HingeOutcomeName(fit.outcome) << ","
                << Num(fit.omega_c, 10) << "," << Num(fit.c, 10) << "," << Num(fit.a, 10) << ","
                << Num(fit.sse, 10) << "," << Num(fit.interval_low, 10) << ","
                << Num(fit.interval_high, 10) << "," << Num(fit.omega_c_stderr, 10) << "\n";
  }
  auto model = [&](double xv) {
    return std::max(s.fit->c, s.fit->c + s.fit->a * (xv - s.fit->omega_c));
  };
  std::vector<std::vector<double>> pts, line;
  for (size_t i = 0; i < s.omega.size(); ++i) {
    pts.push_back({s.omega[i], s.delta_k_min[i] / mgd});
    parts->csv << name << "," << Num(s.omega[i], 10) << "," << Num(s.delta_k_min[i], 10) << ","
               << (has_fit ? Num(model(s.omega[i]), 10) : "nan") << "\n";
    parts->drawn_csv << name << "," << Num(s.omega[i], 10) << "," << Num(s.delta_k_min[i] / mgd, 10)
                     << "," << (has_fit ? Num(model(s.omega[i]) / mgd, 10) : "nan") << ","
                     << Num(mgd, 10) << "\n";
  }
  if (pts.empty()) return;  // nothing to draw (e.g. every point failed)
  const std::string colour = kPlotColours[g % 11];
  const std::string lc = " lc rgb '" + colour + "'";
  const std::string block = "p" + std::to_string(g);
  parts->gp.AddDataBlock(block, pts);
  std::string label = "forcing " + name;
  if (has_fit) {
    const analysis::HingeFit& fit = *s.fit;
    for (double xv : {fit.x_min, std::clamp(fit.omega_c, fit.x_min, fit.x_max), fit.x_max}) {
      line.push_back({xv, model(xv) / mgd});
    }
    parts->gp.AddDataBlock("h" + std::to_string(g), line);
    MarkHingeFit(fit, colour, parts, &label);
  }
  if (parts->drawn++) parts->plot += ", ";
  parts->plot += "$" + block + " using 1:2 with points pt " + std::to_string(kPlotMarkers[g % 11]) +
                 " ps 1.3" + lc + " title " + GnuplotQuote(label);
  if (has_fit)
    parts->plot += ", $h" + std::to_string(g) + " using 1:2 with lines lw 2" + lc + " notitle";
}

// The critical plot's points by kind (hinge Omega_c measured, upper and lower
// bounds; the onset and its band beside them), as rows of (A, Omega_c, low,
// high), and the points CSV.
struct CriticalRows {
  double a_top = 0;  // the largest amplitude (um)
  std::vector<std::vector<double>> rows, upper_rows, lower_rows, onset_rows, band_rows;
  std::ostringstream pcsv;
};

void SortCriticalPoints(const std::vector<CriticalPlotPoint>& points, CriticalRows* r) {
  r->pcsv << "name,amplitude_um,omega_c,omega_c_low,omega_c_high,bound,low_open,high_open,"
             "series\n";
  for (const CriticalPlotPoint& p : points) r->a_top = std::max(r->a_top, p.amplitude_um);
  for (const CriticalPlotPoint& p : points) {
    if (p.series == "onset" || p.series == "band") {
      // Beside the hinge's bar at the same amplitude.
      const double x = p.amplitude_um + 0.015 * std::max(r->a_top, 0.1);
      (p.series == "onset" ? r->onset_rows : r->band_rows)
          .push_back({x, p.omega_c, p.omega_c_low, p.omega_c_high});
      r->pcsv << p.name << "," << Num(p.amplitude_um, 10) << "," << Num(p.omega_c, 10) << ","
              << Num(p.omega_c_low, 10) << "," << Num(p.omega_c_high, 10) << ","
              << (p.bound.empty() ? "measured" : p.bound) << "," << p.low_open << "," << p.high_open
              << "," << p.series << "\n";
      continue;
    }
    auto& target = p.bound == "upper"   ? r->upper_rows
                   : p.bound == "lower" ? r->lower_rows
                                        : r->rows;
    // An open end has an arrow (below) instead of a bar end: the bar stops at Omega_c.
    target.push_back({p.amplitude_um, p.omega_c, p.low_open ? p.omega_c : p.omega_c_low,
                      p.high_open ? p.omega_c : p.omega_c_high});
    r->pcsv << p.name << "," << Num(p.amplitude_um, 10) << "," << Num(p.omega_c, 10) << ","
            << Num(p.omega_c_low, 10) << "," << Num(p.omega_c_high, 10) << ","
            << (p.bound.empty() ? "measured" : p.bound) << "," << p.low_open << "," << p.high_open
            << ",hinge\n";
  }
}

// Open interval ends: an arrow from Omega_c past the end it could not bound.
void AddOpenEndArrows(const std::vector<CriticalPlotPoint>& points, GnuplotScript* gp) {
  int open_arrows = 0;
  for (const CriticalPlotPoint& p : points) {
    if (!p.bound.empty() || !p.series.empty()) continue;
    for (const auto& [open, end] :
         {std::pair{p.low_open, p.omega_c_low}, std::pair{p.high_open, p.omega_c_high}}) {
      if (!open || !std::isfinite(end)) continue;
      gp->AddLine("set arrow " + std::to_string(100 + open_arrows++) + " from " +
                  Num(p.amplitude_um, 10) + ", " + Num(p.omega_c, 10) + " to " +
                  Num(p.amplitude_um, 10) + ", " + Num(end, 10) +
                  " head filled size screen 0.012,20 lw 1.5 lc rgb 'black'");
    }
  }
}

// The data blocks of the points and the plot command's terms that draw them
// ("" when there are none).
std::string AddCriticalPointTerms(const CriticalRows& r, GnuplotScript* gp) {
  std::string plot;
  if (!r.rows.empty()) {
    gp->AddDataBlock("pts", r.rows);
    plot =
        "plot $pts using 1:2:3:4 with yerrorbars pt 7 ps 1.3 lc rgb 'black' title 'DEM "
        "{/Symbol W}_c (95% interval)'";
  }
  if (!r.upper_rows.empty()) {
    gp->AddDataBlock("upper", r.upper_rows);
    plot += plot.empty() ? "plot " : ", ";
    plot +=
        "$upper using 1:2 with points pt 11 ps 1.8 lc rgb 'black' title 'no transition in "
        "range: {/Symbol W}_c <= smallest {/Symbol W}'";
  }
  if (!r.lower_rows.empty()) {
    gp->AddDataBlock("lower", r.lower_rows);
    plot += plot.empty() ? "plot " : ", ";
    plot +=
        "$lower using 1:2 with points pt 9 ps 1.8 lc rgb 'black' title 'discrete everywhere: "
        "{/Symbol W}_c >= largest {/Symbol W}'";
  }
  if (!r.band_rows.empty()) {
    gp->AddDataBlock("band", r.band_rows);
    plot += plot.empty() ? "plot " : ", ";
    plot +=
        "$band using 1:2:3:4 with yerrorbars pt -1 lw 7 lc rgb '#8856B4E9' title 'onset over "
        "strict thresholds 0.5-2 m g d'";
  }
  if (!r.onset_rows.empty()) {
    gp->AddDataBlock("onset", r.onset_rows);
    plot += plot.empty() ? "plot " : ", ";
    plot +=
        "$onset using 1:2:3:4 with yerrorbars pt 5 ps 1.2 lc rgb '#0072B2' title 'strict onset of "
        "continuous flow (bracket)'";
  }
  return plot;
}

// The view: the data with room to spare, and every model's A_max unless a
// model's curve runs far beyond the data (a fit with a small k can reach
// A_max = 20 um; its curve is then clipped rather than squeezing the points).
StatusOr<double> CriticalXMax(const std::vector<ModelCurve>& models, double a_top) {
  double min_amax = std::numeric_limits<double>::infinity(), max_amax = 0;
  for (const auto& m : models) {
    StatusOr<double> amax = analysis::MaxDiscreteAmplitude(m.params);
    if (!amax.ok()) return amax.status();
    min_amax = std::min(min_amax, *amax);
    max_amax = std::max(max_amax, *amax);
  }
  double x_max = a_top > 0 ? 1.6 * a_top : 1.1 * max_amax;
  if (a_top > 0 && std::isfinite(min_amax)) x_max = std::max(x_max, 1.1 * min_amax);
  if (a_top > 0 && max_amax > 0 && max_amax * 1.1 < 3 * a_top)
    x_max = std::max(x_max, 1.1 * max_amax);
  return x_max;
}

// Each model's two branches: their rows in *csv, their blocks in *gp and their
// terms in *plot.
Status AddModelCurves(const std::vector<ModelCurve>& models, double a_top, double x_max,
                      GnuplotScript* gp, std::ostringstream* csv, std::string* plot) {
  const char* const* colors = kPlotColours;  // colour-blind-safe (fit_plots.h)
  for (size_t m = 0; m < models.size(); ++m) {
    const analysis::SelkovParams& p = models[m].params;
    StatusOr<double> amax = analysis::MaxDiscreteAmplitude(p);
    if (!amax.ok()) return amax.status();
    StatusOr<std::vector<std::vector<double>>> curve =
        HopfCurve(p, std::min(std::max(a_top, *amax) * 1.05, 1.05 * x_max) + 1e-9);
    if (!curve.ok()) return curve.status();
    for (const auto& v : *curve) {
      *csv << models[m].tag << "," << p.eps << "," << p.r1 << "," << p.r2 << "," << p.k << ","
           << Num(v[0], 10) << "," << Num(v[1], 10) << "," << Num(v[2], 10) << "\n";
    }
    const std::string block = "m" + std::to_string(m);
    gp->AddDataBlock(block, *curve);
    const std::string lc = std::string(" lc rgb '") + colors[m % 11] + "'";
    std::ostringstream label;
    label << models[m].label << ": r_1=" << CaptionNum(p.r1, 4) << ", r_2=" << CaptionNum(p.r2, 4)
          << ", k=" << CaptionNum(p.k, 4) << ", A_{max}=" << CaptionNum(*amax, 4) << " "
          << kPlotMicrometre;
    *plot += plot->empty() ? "plot " : ", ";
    *plot +=
        "$" + block + " using 1:2 with lines lw 2" + lc + " title " + GnuplotQuote(label.str());
    *plot += ", $" + block + " using 1:3 with lines lw 2 dt 2" + lc + " title 'lower branch'";
  }
  return Status::Ok();
}

}  // namespace

Status WriteHingePlot(const std::vector<HingeSeries>& series, const std::string& prefix,
                      std::ostream& log, double energy_scale) {
  if (!(energy_scale > 0) || !std::isfinite(energy_scale)) {
    return Status::InvalidArgument("--energy-scale: value " + Num(energy_scale) +
                                   " is out of range; allowed > 0 J (m g d of the grains)");
  }
  const double mgd = energy_scale;
  HingePlotParts parts;
  parts.csv << "forcing,omega,delta_k_min,fitted\n";
  parts.drawn_csv << "forcing,omega,delta_k_min_mgd,fitted_mgd,mgd_j\n";
  parts.fits << "forcing,outcome,omega_c,c,a,sse,interval_low,interval_high,omega_c_stderr\n";
  for (size_t g = 0; g < series.size(); ++g) AddHingeSeries(series[g], g, mgd, log, &parts);
  if (parts.drawn == 0) return Status::InvalidArgument("no points to plot");
  DRUM_RETURN_IF_ERROR(WriteTextFile(prefix + ".csv", parts.csv.str()));
  DRUM_RETURN_IF_ERROR(WriteTextFile(prefix + "_fits.csv", parts.fits.str()));
  DRUM_RETURN_IF_ERROR(WriteTextFile(prefix + "_mgd.csv", parts.drawn_csv.str()));
  GnuplotScript& gp = parts.gp;
  gp.AddLine(
      "set title '{/Symbol D}K_{min}({/Symbol W}) with hinge fits max(c, c + a({/Symbol W} - "
      "{/Symbol W}_c)); dotted: {/Symbol W}_c'");
  gp.AddLine("set xlabel 'drum speed {/Symbol W} (rpm)'");
  gp.AddLine("set ylabel " +
             GnuplotQuote("{/Symbol D}K_{min} / (m g d),  m g d = " + Num(mgd, 4) + " J"));
  gp.AddLine("set grid");
  gp.AddLine("set key top left opaque box");
  gp.AddLine("set format y '%g'");
  gp.AddLine(parts.plot);
  return RenderSvgAndPng(gp, prefix);
}

Status WriteCriticalPlot(const std::vector<CriticalPlotPoint>& points,
                         const std::vector<ModelCurve>& models, const std::string& prefix,
                         bool points_csv) {
  CriticalRows rows;
  SortCriticalPoints(points, &rows);
  GnuplotScript gp;
  AddOpenEndArrows(points, &gp);
  std::string plot = AddCriticalPointTerms(rows, &gp);
  std::ostringstream csv;
  csv << "model,eps,r1,r2,k,amplitude,omega_c_upper,omega_c_lower\n";
  StatusOr<double> x_max = CriticalXMax(models, rows.a_top);
  if (!x_max.ok()) return x_max.status();
  DRUM_RETURN_IF_ERROR(AddModelCurves(models, rows.a_top, *x_max, &gp, &csv, &plot));
  if (plot.empty()) return Status::InvalidArgument("nothing to plot");
  DRUM_RETURN_IF_ERROR(WriteTextFile(prefix + ".csv", csv.str()));
  if (points_csv) DRUM_RETURN_IF_ERROR(WriteTextFile(prefix + "_points.csv", rows.pcsv.str()));
  gp.AddLine(
      "set title 'Critical drum speed {/Symbol W}_c(A): discrete avalanches below, continuous "
      "flow above'");
  gp.AddLine(std::string("set xlabel 'vibration amplitude A (") + kPlotMicrometre + ")'");
  gp.AddLine("set ylabel 'critical speed {/Symbol W}_c (rpm)'");
  gp.AddLine("set grid");
  gp.AddLine("set yrange [0:*]");
  if (*x_max > 0) gp.AddLine("set xrange [0:" + Num(*x_max, 6) + "]");
  // Headroom above the data for the key, so it never hides a point.
  gp.AddLine("set offsets 0, 0, graph 0.45, 0");
  gp.AddLine("set key top right opaque box");
  gp.AddLine(plot);
  return RenderSvgAndPng(gp, prefix);
}

}  // namespace drum::client
