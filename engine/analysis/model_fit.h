// Fitting the self-oscillation model's critical curve to measured critical speeds
// (the last step of docs/science.md section 6): find (r1, r2, k), eps fixed, minimising
//
//   chi^2 = sum_i ((Omega_c,model(A_i; r1, r2, k) - Omega_c,i) / sigma_i)^2
//
// with Omega_c,model the upper Hopf branch continued past its fold
// (UpperCriticalOmegaExtended: G(A^k)/r1 - r2 on the branch, G the Hopf root in g;
// beyond the fold it keeps falling, so the objective stays continuous when a trial
// parameter set puts a point beyond A_max, and a measured transition there costs more
// the further past the fold it lies).
//
// A bound point (a forcing with no transition in the sweep's range) is censored data:
// its residual is max(0, model - bound) for an upper bound and max(0, bound - model)
// for a lower one, so it costs nothing while the model respects it and pulls like a
// measured point when it does not. Beyond A_max the extended branch is far below any
// positive upper bound, so "no discrete regime at this A" is respected there.
//
// Method: Levenberg-Marquardt (Marquardt's diagonal scaling) on (r1, r2, k) with the
// Jacobian d/dr1 = -G/r1^2, d/dr2 = -1 analytic and d/dk by central differences of G;
// steps leaving r1 > 0, k > 0 are rejected (lambda raised); steps are projected onto
// r2 >= 0 (g(Omega) = r1 (Omega + r2) >= 0 for Omega >= 0: a negative g would make the
// potential-energy stand-in u* negative at slow drums). Restarts from the given
// initial guess and from a grid of 8 further starts (r1 x {0.5, 2}, r2 +- 2, k x {0.5,
// 2}); the lowest chi^2 wins. converged: the best run stopped on a relative chi^2
// change < 1e-12 or a relative step < 1e-10 (not on the iteration cap).
// Standard errors: sqrt(diag((J^T W J)^-1)) over the measured points and the active
// (violated) bounds, scaled by chi^2/(n-3) when no sigmas are given (n: those points;
// NaN for n = 3 then); with sigmas they are taken as absolute.
//
// Pure, thread-safe.
#ifndef DRUM_ENGINE_ANALYSIS_MODEL_FIT_H_
#define DRUM_ENGINE_ANALYSIS_MODEL_FIT_H_

#include <array>
#include <vector>

#include "base/status.h"
#include "engine/analysis/selkov_model.h"

namespace drum::analysis {

// What a point says about Omega_c at its amplitude.
enum class CriticalBound {
  kMeasured,  // Omega_c = omega_c_rpm (a hinge fit with a transition in range)
  kUpper,     // Omega_c <= omega_c_rpm (continuous at every Omega of the sweep)
  kLower,     // Omega_c >= omega_c_rpm (discrete at every Omega of the sweep)
};

// "measured", "upper", "lower".
const char* CriticalBoundName(CriticalBound b);

struct CriticalPoint {
  double amplitude_um = 0;  // A, um, >= 0
  double omega_c_rpm = 0;   // measured Omega_c (or the bound), rpm
  double sigma_rpm = 0;     // its standard uncertainty, rpm; <= 0 or NaN: not given
  CriticalBound bound = CriticalBound::kMeasured;
};

struct ModelFitOptions {
  SelkovParams initial;      // eps is held fixed at initial.eps
  int max_iterations = 200;  // per start
  bool restarts = true;      // also try the 8 perturbed starts
};

struct ModelFitResult {
  SelkovParams params;                 // best fit (eps as given)
  double chi2 = 0;                     // weighted SSE at the optimum (rpm^2 if unweighted)
  double rms_residual_rpm = 0;         // sqrt(mean of squared unweighted residuals over the
                                       // measured points and the violated bounds)
  std::vector<double> residuals_rpm;   // model - measured, per point, rpm (a bound: its
                                       // violation, 0 when respected)
  int bounds_violated = 0;             // bound points the optimum does not respect
  std::array<double, 3> std_errors{};  // r1, r2, k; NaN if unavailable
  bool std_errors_valid = false;
  bool converged = false;
  bool r2_at_bound = false;  // the optimum sits on r2 = 0 (the constraint is active)
  int iterations = 0;        // of the winning start
  bool weighted = false;
};

// InvalidArgument if fewer than 3 measured points, a non-finite or negative amplitude, a
// non-finite Omega_c, sigmas given for some points but not others, or bad initial
// parameters. Internal if no start produced a finite objective.
StatusOr<ModelFitResult> FitSelkovModel(const std::vector<CriticalPoint>& points,
                                        const ModelFitOptions& options = ModelFitOptions());

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_MODEL_FIT_H_
