// The two fit plots shared by `drumsim plot hinge|critical` (data from CSV files)
// and `drumsim plot sweep` (data from a drumsimd sweep): Delta K_min(Omega) per
// forcing with its hinge fit and Omega_c marked, and Omega_c(A) with error bars and
// the model's Hopf curve(s). Each writes PREFIX.svg, PREFIX.png, PREFIX.gp (via
// client/gnuplot_plot.h) and the CSVs behind the plot (documented per function and
// in docs/analysis.md).
//
// Units: Omega in rpm, Delta K_min in J, A in um. Not thread-safe with respect to
// the files written (callers pick distinct prefixes).
#ifndef DRUM_CLIENT_FIT_PLOTS_H_
#define DRUM_CLIENT_FIT_PLOTS_H_

#include <optional>
#include <ostream>
#include <string>
#include <utility>
#include <vector>

#include "base/status.h"
#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/selkov_model.h"

namespace drum::client {

// `v` with `digits` significant digits; "nan" for non-finite values.
std::string Num(double v, int digits = 6);
// For plot captions and legends: Num, but "n/a" for a non-finite value (no
// caption says "nan").
std::string CaptionNum(double v, int digits = 6);

// The plots' colours: Okabe and Ito's colour-blind-safe eight (black last) and
// three of Paul Tol's, distinct for up to 11 series (forcings a-k); and as many
// distinct gnuplot point types (filled, then open shapes).
inline constexpr const char* kPlotColours[11] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7",
                                                 "#E69F00", "#56B4E9", "#F0E442", "#000000",
                                                 "#882255", "#44AA99", "#999999"};
inline constexpr int kPlotMarkers[11] = {7, 5, 9, 11, 13, 6, 4, 8, 10, 12, 14};

// The hinge fit as the text `drumsim fit` prints (outcome, Omega_c with its
// interval and standard error, c, a, SSE).
std::string HingeText(const analysis::HingeFit& fit);

// One forcing's points and (if made) its fit.
struct HingeSeries {
  std::string name;                       // legend / CSV "forcing" column
  std::vector<double> omega;              // rpm
  std::vector<double> delta_k_min;        // J
  std::optional<analysis::HingeFit> fit;  // none: points only
};

// Writes the Delta K_min(Omega) plot in units of m g d (`energy_scale`, J > 0,
// as docs/reproduction.md's tables): one colour and marker per series (kPlotColours,
// kPlotMarkers), its hinge (solid) and for a transition a dotted line at Omega_c
// labelled with its value. CSVs: PREFIX.csv (forcing,omega,delta_k_min,fitted; J),
// PREFIX_mgd.csv (forcing,omega,delta_k_min_mgd,fitted_mgd,mgd_j: what is drawn)
// and PREFIX_fits.csv (forcing,outcome,omega_c,c,a,sse,interval_low,interval_high,
// omega_c_stderr). Prints each fit's text to `log`.
Status WriteHingePlot(const std::vector<HingeSeries>& series, const std::string& prefix,
                      std::ostream& log, double energy_scale);

// One DEM critical speed with its uncertainty: rpm, A in um.
struct CriticalPlotPoint {
  std::string name;  // e.g. the forcing; "" for CSV input
  double amplitude_um = 0;
  double omega_c = 0;
  double omega_c_low = 0;   // lower end of the error bar
  double omega_c_high = 0;  // upper end
  // "" (a measured Omega_c), "upper" (Omega_c <= omega_c: continuous at every Omega of
  // the sweep) or "lower" (Omega_c >= omega_c): drawn as down / up triangles.
  std::string bound;
  // An interval end the fit could not bound (the profile did not rise enough
  // within the speeds tried): drawn as an arrow past the value, not a bar end.
  bool low_open = false, high_open = false;
  // "" (the hinge Omega_c), "onset" (the strict onset of continuous flow and its
  // bracket) or "band" (the onset's range over the strict thresholds): each
  // series is drawn in its own style, the onset and band beside the hinge.
  std::string series;
};

// A model curve to draw: legend prefix, CSV tag ("given", "fitted", "study"), params.
struct ModelCurve {
  std::string label;
  std::string tag;
  analysis::SelkovParams params;
};

// Writes the Omega_c(A) plot: the points with error bars and, per model, the upper
// (solid) and lower (dashed) Hopf branches up to past A_max. CSV PREFIX.csv: the
// curves (model,eps,r1,r2,k,amplitude,omega_c_upper,omega_c_lower); with
// `points_csv`, also PREFIX_points.csv (name,amplitude_um,omega_c,omega_c_low,
// omega_c_high,bound,low_open,high_open). An open interval end is an arrow.
Status WriteCriticalPlot(const std::vector<CriticalPlotPoint>& points,
                         const std::vector<ModelCurve>& models, const std::string& prefix,
                         bool points_csv);

// Writes `text` to `path`; DataLoss if it cannot.
Status WriteTextFile(const std::string& path, const std::string& text);

}  // namespace drum::client

#endif  // DRUM_CLIENT_FIT_PLOTS_H_
