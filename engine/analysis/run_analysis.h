// Per-run analysis of a run's sampled time series (SCIENCE.md section 4): Delta K_min,
// the regime (discrete stick-slip or continuous flow), the avalanches and the surface
// angles around them. This is the only place Delta K_min is computed; the engine's run
// driver calls AnalyzeRun.
//
// Definitions (all energies in J, times in s, angles in degrees). With e(t) = K(t) -
// K_rigid(t) (K = Sample::kinetic_translational) over the samples of the steady window:
//  - Window: the samples with time in [window_start T, window_end T], T = the last
//    sample's time (Sample::time counts from the end of settling, so the run spans
//    [0, T]). Default [0.5, 1.0]: the second of the two turns.
//  - delta_k_min = min e. valid = false (and everything else NaN/0) if the window holds
//    no sample.
//  - Excursions ("avalanche peaks"): with e_min, e_max over the window and P = e_max -
//    e_min, an excursion starts when e rises above e_min + peak_level P and ends when it
//    falls below e_min + exit_level P (hysteresis, so noise near one level does not split
//    a peak). None are detected if P < min_excursion x energy_scale (a flat series).
//    avalanche_count is the number of excursions (including ones cut by the window's
//    edges); mean_avalanche_period = (time of last peak - time of first peak) /
//    (count - 1), NaN for count < 2.
//  - Return test: the gap between two consecutive excursions "returns to K_rigid" if
//    min e over the gap <= return_level = max(return_abs x energy_scale, return_rel x
//    e_max): K came back close to the rigid-body energy on the natural scale m g d or
//    relative to the peak height.
//  - Regime: with avalanche_count >= 2, kDiscrete iff at least min_return_fraction of
//    the gaps return. With fewer than two excursions (a build-up longer than the
//    window, or one avalanche and its build-up), kDiscrete iff the bed co-rotates
//    somewhere in the window: e_min <= return_level. Otherwise kContinuous (the flow
//    never stops).
//  - Onset and end of an excursion: the last sample before its peak, and the first
//    after it, with e <= e_min + base_level P. surface_angle_before is the mean of
//    Sample::surface_angle at the onsets, surface_angle_after at the ends, over
//    excursions whose onset and end both lie inside the window; angles_valid = false
//    (values NaN) when there is none, or the regime is continuous.
#ifndef DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_
#define DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_

#include <vector>

#include "engine/sample.h"
#include "engine/status.h"

namespace drum::analysis {

// The default steady window: the second of the two turns.
inline constexpr double kDefaultWindowStart = 0.5;
inline constexpr double kDefaultWindowEnd = 1.0;

enum class Regime { kDiscrete, kContinuous };
const char* RegimeName(Regime r);  // "discrete" or "continuous"

// The criterion's constants (see the header comment); defaults are the documented ones.
struct RegimeCriteria {
  double peak_level = 0.5;       // fraction of P above e_min that opens an excursion
  double exit_level = 0.2;       // fraction of P above e_min that closes it
  double base_level = 0.1;       // fraction of P above e_min that marks onset/end
  double min_excursion = 5.0;    // P must exceed this many energy scales
  double return_abs = 2.0;       // return level in energy scales (m g d)
  double return_rel = 0.1;       // return level as a fraction of e_max
  double min_return_fraction = 2.0 / 3.0;  // share of gaps that must return
};

struct Avalanche {
  double peak_time = 0;      // s
  double peak_excess = 0;    // J, max of K - K_rigid
  double onset_time = 0;     // s, NaN if before the window
  double end_time = 0;       // s, NaN if after the window
};

struct RunAnalysis {
  bool valid = false;        // false: the window holds no sample
  int window_samples = 0;
  double window_start_s = 0;  // s, absolute window bounds
  double window_end_s = 0;
  double delta_k_min = 0;     // J, min over the window of K - K_rigid
  double delta_k_min_time = 0;  // s, where it occurs
  double excess_max = 0;      // J, max over the window of K - K_rigid
  Regime regime = Regime::kContinuous;
  int avalanche_count = 0;
  double mean_avalanche_period = 0;  // s, NaN if avalanche_count < 2
  int gaps = 0;                      // gaps between consecutive excursions
  int gaps_returned = 0;             // of which returned to K_rigid
  bool angles_valid = false;
  double surface_angle_before = 0;   // deg, mean at onsets (marginal stability)
  double surface_angle_after = 0;    // deg, mean at ends (repose)
  std::vector<Avalanche> avalanches;
};

// Analyses `samples` (time non-decreasing). window_start/end are fractions of the run's
// duration with 0 <= start < end <= 1; energy_scale_j (> 0) is m g d for the run's
// grains. InvalidArgument for bad arguments, non-finite sample values or decreasing
// times; an empty window is not an error (valid = false).
StatusOr<RunAnalysis> AnalyzeRun(const std::vector<engine::Sample>& samples,
                                 double window_start, double window_end,
                                 double energy_scale_j,
                                 const RegimeCriteria& criteria = RegimeCriteria());

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_
