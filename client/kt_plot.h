// The K(t) plot of one run, shared by `drumsim plot kt` (a samples CSV, with the
// summary.json `drumsim run` writes beside it) and `drumsim plot run` (a drumsimd
// run's stored samples and resolved scene): K(t) and K_rigid(t) with the steady
// window shaded and the run's analysis (Delta K_min, regime, avalanches) in the
// title. Both fill one KtPlotInput in memory; no files are read here.
//
// Units: time in s, energies in J, the window in fractions of the run.
#ifndef DRUM_CLIENT_KT_PLOT_H_
#define DRUM_CLIENT_KT_PLOT_H_

#include <ostream>
#include <string>
#include <vector>

#include "base/status.h"
#include "client/analysis_cli.h"
#include "engine/analysis/run_analysis.h"
#include "engine/sample.h"
#include "engine/scene.h"

namespace drum::client {

struct KtPlotInput {
  // In time order; the plot reads time, kinetic_translational, kinetic_rigid and
  // surface_angle (degrees; NaN when the source has none).
  std::vector<engine::Sample> samples;
  double window_start = analysis::kDefaultWindowStart;  // fraction of the run
  double window_end = analysis::kDefaultWindowEnd;      // fraction of the run
  double energy_scale = kDefaultEnergyScale;            // m g d of the grains, J
  bool linear_y = false;                                // else a logarithmic energy axis
  std::string label;  // "" or what is plotted (e.g. the run id), put before the title
};

// m g d of the scene's grains (J): the natural energy scale of Delta K_min.
double GrainEnergyScale(const engine::Scene& scene);

// The run's own steady window and m g d, from its resolved scene.
void TakeWindowAndScaleFromScene(const engine::Scene& scene, KtPlotInput* input);

// Analyses the samples (analysis::AnalyzeRun) and writes PREFIX.csv
// (time,kinetic_translational,kinetic_rigid,excess,in_window), PREFIX.svg,
// PREFIX.png and PREFIX.gp; prints the files written and the analysis to `log`.
// INVALID_ARGUMENT without samples or for a window or scale the analysis refuses
// (naming --window-start/--window-end/--energy-scale); the errors of
// WriteTextFile and RenderSvgAndPng otherwise.
Status WriteKtPlot(const KtPlotInput& input, const std::string& prefix, std::ostream& log);

}  // namespace drum::client

#endif  // DRUM_CLIENT_KT_PLOT_H_
