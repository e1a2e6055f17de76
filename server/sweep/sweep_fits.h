// The service-side fits of a sweep (docs/analysis.md, "Service-side fits"):
//
//  - per forcing, once all of its points are terminal: the Omega_c hinge fit
//    (analysis::FitHinge) on (omega_rpm, delta_k_min) of its SUCCEEDED points with
//    a Delta K_min; every other point is listed in "excluded_points" with its reason;
//  - once at least three forcings have outcome "transition": the model fit
//    (analysis::FitSelkovModel, eps fixed at the spec's model_eps) to (A in um,
//    Omega_c in rpm, sigma), sigma = (interval_high - interval_low)/3.92 when both
//    ends are bounded, else the standard error; unweighted unless every point has
//    a sigma > 0.
//
//  - per forcing, once all of its points are terminal: the onset of continuous
//    flow (kind "onset", analysis::RefineChain / CombineChains) per seed and
//    combined, by the strict regime of the runs, and the same at each strict
//    threshold of kOnsetBandThresholdsMgd (the band);
//  - with refine "onset", the next speeds of every (forcing, seed) chain
//    (RefinementPoints), which the coordinator adds to the sweep.
//
// The results are JSON (the fits table's result_json; keys below). They are
// deterministic functions of the points, so recomputing an unchanged forcing gives
// the identical text and the coordinator can skip the write.
//
// Pure functions, thread-safe.
#ifndef DRUM_SERVER_SWEEP_SWEEP_FITS_H_
#define DRUM_SERVER_SWEEP_SWEEP_FITS_H_

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "engine/analysis/onset_refinement.h"
#include "server/sweep/sweep_spec.h"
#include "storage/run_store.h"

namespace drum::server {

// What a sweep point's run contributes: its state and, from its summary, Delta K_min.
struct PointResult {
  storage::RunState state = storage::RunState::kQueued;
  std::optional<double> delta_k_min;  // J; set for a SUCCEEDED run with a steady window
  std::string regime;                 // "" if not classified
  std::string failure_reason;
  // J, each Delta K_min definition and the vibration floor (docs/analysis.md
  // section 3), when the run's summary has them.
  std::optional<double> delta_k_min_lowest, delta_k_min_gap_mean, delta_k_min_gap_median,
      vibration_floor;
  std::string regime_strict;  // "" if not classified
  std::string build_version;  // the summary's build_version; "" without a summary
  // Where the point sits (PointResultOf(spec, run)): its sweep_point, forcing,
  // seed index and Omega (a refinement point's from its scene).
  size_t index = 0;
  size_t forcing = 0;
  size_t seed_index = 0;
  double omega_rpm = 0;
  bool refinement = false;
  // The strict regime at each threshold of kOnsetBandThresholdsMgd, in order,
  // re-analysed from the run's samples (the coordinator fills it); empty when
  // not known (the point then counts as unclassified in the band).
  std::vector<std::string> regime_strict_band;
};
PointResult PointResultOf(const storage::RunRecord& run);
// The same, with the point's place in `spec`'s sweep.
PointResult PointResultOf(const SweepSpec& spec, const storage::RunRecord& run);

// m g d: the strict return thresholds every onset is also reported at.
inline constexpr double kOnsetBandThresholdsMgd[] = {0.5, 1.0, 2.0};

// The Omega_c fit of forcing `forcing` from `points` (all points of the sweep, in
// point order, points.size() == spec.PointCount()). Keys: forcing_index,
// forcing_key, label, amplitude (m), frequency (Hz), outcome (HingeOutcomeName),
// n, omega_c, c, a, sse, sse_line, sse_constant, omega_c_stderr, interval {low,
// high, low_bounded, high_bounded}, omega_min, omega_max, used_points [index],
// excluded_points [{point, omega_rpm, state, reason}]; NaN as null.
nlohmann::json OmegaCFitJson(const SweepSpec& spec, size_t forcing,
                             const std::vector<PointResult>& points);

// True when every point of `forcing` is terminal.
bool ForcingFinished(const SweepSpec& spec, size_t forcing, const std::vector<PointResult>& points);

// The onset fit of forcing `forcing` (`points`: PointResultOf(spec, run) of every
// run of the sweep, in sweep_point order). Keys: forcing_index, forcing_key,
// label, amplitude (m), frequency (Hz), rule, regime_test ("strict"),
// threshold_mgd (the base scene's analysis.strict_return_threshold),
// tolerance_rpm (0 without refinement), combined {outcome, omega_rpm, low_rpm,
// high_rpm, seeds}, spread {low_rpm, high_rpm}, seeds [{seed, seed_index,
// onset {...}, intermittent_rpm, unclassified_rpm, converged, stalled,
// refinement_points}], band [{threshold_mgd, combined, seeds}], band_low_rpm,
// band_high_rpm; an open end (+-inf) and NaN as null.
nlohmann::json OnsetFitJson(const SweepSpec& spec, size_t forcing,
                            const std::vector<PointResult>& points);

// A point the refinement asks for.
struct RefinementPoint {
  size_t forcing = 0;
  size_t seed_index = 0;
  size_t round = 0;  // refinement points the chain already has
  size_t index = 0;  // spec.RefinementIndex(forcing, seed_index, round)
  double omega_rpm = 0;
};
// The next speeds of every chain of a sweep with refine "onset" (none
// otherwise), forcing-major then seed: a pure function of the finished results.
std::vector<RefinementPoint> RefinementPoints(const SweepSpec& spec,
                                              const std::vector<PointResult>& points);

// The model fit from the Omega_c fits made so far (`omega_c_fits`: the JSON above,
// any order), or nullopt when fewer than three have outcome "transition" (the
// coordinator then removes a stored model fit). excluded_forcings lists the
// forcings without an Omega_c or bound (e.g. insufficient_data), with their
// outcome, so none silently drops out of the fit. Keys:
// eps, r1, r2, k, std_errors [r1, r2, k], std_errors_valid, chi2,
// rms_residual_rpm, converged, weighted, iterations, points [{forcing_index,
// forcing_key, amplitude_um, omega_c_rpm, sigma_rpm, residual_rpm}], and "error"
// (instead of the parameters) when the fit itself failed.
std::optional<nlohmann::json> ModelFitJson(const SweepSpec& spec,
                                           const std::vector<nlohmann::json>& omega_c_fits);

// The fit kinds in the store.
inline constexpr char kOmegaCFitKind[] = "omega_c";
inline constexpr char kModelFitKind[] = "model";
inline constexpr char kOnsetFitKind[] = "onset";

}  // namespace drum::server

#endif  // DRUM_SERVER_SWEEP_SWEEP_FITS_H_
