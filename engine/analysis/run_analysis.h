// Per-run analysis of a run's sampled time series (docs/science.md section 4): Delta K_min,
// the regime (discrete stick-slip or continuous flow), the avalanches and the surface
// angles around them. This is the only place Delta K_min is computed; the engine's run
// driver calls AnalyzeRun.
//
// Definitions (all energies in J, times in s, angles in degrees). With e(t) = K(t) -
// K_rigid(t) (K = Sample::kinetic_translational) over the samples of the steady window:
//  - Window: the samples with time in [window_start T, window_end T], T = the last
//    sample's time (Sample::time counts from the end of settling, so the run spans
//    [0, T]). Default [0.5, 1.0]: the second of the two turns.
//  - delta_k_min_lowest = min e = e_min. valid = false (and everything else NaN/0) if the window
//  holds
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
//  - Gap minima (the study's "minima of K in steady state"): for each gap between two
//    consecutive excursion peaks, the minimum of e over the samples strictly between
//    them. delta_k_min_lowest = e_min (the operational definition above: the single
//    lowest sample), delta_k_min_gap_mean / _gap_median = the mean / median of the gap
//    minima. Without a gap (fewer than two excursions: a flat series, a build-up longer
//    than the window, a co-rotating bed, or flow that never stops) the window has one
//    minimum and both equal e_min (a slipping bed has none: below). delta_k_min is the one that
//    RegimeCriteria::delta_k_min_definition names (scene key analysis.delta_k_min, docs/analysis.md
//    "Delta K_min as the study defines it").
//  - Strict return test: a gap returns strictly if its minimum is at most
//    vibration_floor + strict_return x energy_scale, where vibration_floor (J) is the
//    mean K - K_rigid of the co-rotating bed under the same forcing (measured by the
//    run driver, engine/vibration_probe.h; 0 when unknown or without vibration).
//    regime_strict is decided as regime is, with this test: with >= 2 excursions
//    discrete iff at least min_return_fraction of the gaps return strictly; with
//    fewer, discrete iff e_min <= that level.
//  - Slipping: if the median over the window of K / K_rigid is below
//    slipping_ratio, the bed does not co-rotate; regime and regime_strict are
//    kSlipping and every Delta K_min statistic is NaN (absent). With the drum's
//    speed known (criteria.omega > 0), only over a window of at least
//    slipping_min_turns turns (a shorter one may be the bed's spin-up).
//  - Onset and end of an excursion: the last sample before its peak, and the first
//    after it, with e <= e_min + base_level P. surface_angle_before is the mean of
//    Sample::surface_angle at the onsets, surface_angle_after at the ends, over
//    excursions whose onset and end both lie inside the window; angles_valid = false
//    (values NaN) when there is none, or the regime is continuous.
#ifndef DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_
#define DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_

#include <limits>
#include <string>
#include <vector>

#include "base/status.h"
#include "engine/sample.h"

namespace drum::analysis {

// The default steady window: the second of the two turns.
inline constexpr double kDefaultWindowStart = 0.5;
inline constexpr double kDefaultWindowEnd = 1.0;

// kSlipping: the bed does not co-rotate (the median over the window of
// K / K_rigid is below RegimeCriteria::slipping_ratio: the wall slides under a
// tilted bed at rest); such a run has no Delta K_min.
enum class Regime { kDiscrete, kContinuous, kSlipping };
const char* RegimeName(Regime r);  // "discrete", "continuous" or "slipping"

// The criterion's constants (see the header comment); defaults are the documented ones.
// Which statistic of the window is "Delta K_min" (scene key analysis.delta_k_min).
enum class DeltaKMinDefinition { kLowest, kGapMean, kGapMedian };
const char* DeltaKMinDefinitionName(DeltaKMinDefinition d);  // "lowest", "gap_mean", "gap_median"
// Parses a name of DeltaKMinDefinitionName; false if it is none of them.
bool ParseDeltaKMinDefinition(const std::string& name, DeltaKMinDefinition* out);

struct RegimeCriteria {
  double peak_level = 0.5;                 // fraction of P above e_min that opens an excursion
  double exit_level = 0.2;                 // fraction of P above e_min that closes it
  double base_level = 0.1;                 // fraction of P above e_min that marks onset/end
  double min_excursion = 5.0;              // P must exceed this many energy scales
  double return_abs = 2.0;                 // return level in energy scales (m g d)
  double return_rel = 0.1;                 // return level as a fraction of e_max
  double min_return_fraction = 2.0 / 3.0;  // share of gaps that must return
  double strict_return = 1.0;              // strict test: energy scales above the vibration floor
  double slipping_ratio = 0.5;             // median K / K_rigid below it: the bed slips
  // rad/s, the drum's speed; when > 0 a window shorter than slipping_min_turns
  // (the bed's spin-up, a bed too short-lived to have co-rotated) is never slipping.
  double omega = 0;
  double slipping_min_turns = 0.05;
  // The library's default is the operational definition; the scene key
  // analysis.delta_k_min defaults to gap_mean (engine/scene.h, docs/analysis.md).
  DeltaKMinDefinition delta_k_min_definition = DeltaKMinDefinition::kLowest;
};

struct Avalanche {
  double peak_time = 0;    // s
  double peak_excess = 0;  // J, max of K - K_rigid
  double onset_time = 0;   // s, NaN if before the window
  double end_time = 0;     // s, NaN if after the window
};

struct RunAnalysis {
  bool valid = false;  // false: the window holds no sample
  int window_samples = 0;
  double window_start_s = 0;  // s, absolute window bounds
  double window_end_s = 0;
  double delta_k_min = 0;                 // J, the statistic criteria.delta_k_min_definition names
  double delta_k_min_lowest = 0;          // J, min over the window of K - K_rigid
  double delta_k_min_time = 0;            // s, where the lowest occurs
  double delta_k_min_gap_mean = 0;        // J, mean of the gap minima (e_min without a gap)
  double delta_k_min_gap_median = 0;      // J, median of the gap minima (e_min without a gap)
  std::vector<double> gap_minima;         // J, one per gap, in time order
  double vibration_floor = 0;             // J, as passed in (0 when unknown)
  bool vibration_floor_measured = false;  // false: no floor was passed in
  double excess_max = 0;                  // J, max over the window of K - K_rigid
  double median_rigid_ratio = 0;          // median over the window of K / K_rigid (NaN: K_rigid 0)
  Regime regime = Regime::kContinuous;
  int avalanche_count = 0;
  double mean_avalanche_period = 0;  // s, NaN if avalanche_count < 2
  int gaps = 0;                      // gaps between consecutive excursions
  int gaps_returned = 0;             // of which returned to K_rigid
  int gaps_returned_strict = 0;      // of which came within strict_return of the floor
  Regime regime_strict = Regime::kContinuous;
  bool angles_valid = false;
  double surface_angle_before = 0;  // deg, mean at onsets (marginal stability)
  double surface_angle_after = 0;   // deg, mean at ends (repose)
  std::vector<Avalanche> avalanches;
};

// Analyses `samples` (time non-decreasing). window_start/end are fractions of the run's
// duration with 0 <= start < end <= 1; energy_scale_j (> 0) is m g d for the run's
// grains. InvalidArgument for bad arguments, non-finite sample values or decreasing
// times; an empty window is not an error (valid = false). vibration_floor_j: the
// run's vibration floor (J, finite), or NaN when unknown (then 0 is used and
// vibration_floor_measured is false).
StatusOr<RunAnalysis> AnalyzeRun(
    const std::vector<engine::Sample>& samples, double window_start, double window_end,
    double energy_scale_j, const RegimeCriteria& criteria = RegimeCriteria(),
    double vibration_floor_j = std::numeric_limits<double>::quiet_NaN());

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_RUN_ANALYSIS_H_
