// The hinge fit of docs/science.md section 5: Delta K_min(Omega) = max(c, c + a (Omega -
// Omega_c)), a >= 0, fitted by least squares to points (x = Omega [rpm], y = Delta
// K_min [J]); the units pass through (Omega_c in x's unit, c in y's, a in y per x).
//
// Method (exact). For a fixed break x_c the model is linear, y = c + a h(x), h =
// max(0, x - x_c), so (c, a) follow from a 2x2 least-squares solve (with a clamped to
// 0 and c = mean(y) when the unconstrained slope is negative). Between two consecutive
// distinct data x values the set of points right of x_c is fixed and SSE(x_c) is a
// smooth (rational) function; each such segment is minimised by a 64-point scan
// refined by golden section, plus both endpoints and the segment's closed-form
// optimum (the separate fit "constant left, line right" whose intersection falls in
// the segment), so breaks between data points are found exactly.
//
// Outcome (model selection among the hinge and its two limits):
//  - kInsufficientData: fewer than 3 points or fewer than 3 distinct x values.
//  - The two limits: "line" (x_c <= x_min: y = c + a x over the whole range, a >= 0)
//    and "constant" (x_c >= x_max or a = 0). With n >= 4 the hinge is kept only if it
//    beats both by an F test at 95%: (SSE_line - SSE)/(SSE/(n-3)) > F(1, n-3) and
//    ((SSE_const - SSE)/2)/(SSE/(n-3)) > F(2, n-3). Otherwise the better-fitting limit
//    wins: kContinuousEverywhere for the line (the transition lies at or below the
//    smallest Omega) if its slope is significant against the constant
//    ((SSE_const - SSE_line)/(SSE_line/(n-2)) > F(1, n-2)), else kDiscreteEverywhere
//    for the constant (the transition lies at or above the largest Omega).
//    With n = 3 (no residual degrees of freedom) the smallest SSE decides.
//  - kTransition otherwise: omega_c is interior to (x_min, x_max).
// For kContinuousEverywhere omega_c = x_min (an upper bound on the transition) and
// (c, a) are the line's value at x_min and slope; for kDiscreteEverywhere omega_c =
// x_max (a lower bound), a = 0, c = mean(y).
//
// Uncertainty (kTransition, n >= 4):
//  - Profile-likelihood interval: the hull of {x_c : SSE(x_c) <= SSE_min (1 +
//    F(1, n-3; 0.95)/(n-3))} (Bates & Watts' likelihood interval for one parameter of a
//    nonlinear least-squares model). If the set reaches x_min (or x_max), SSE of the
//    limit is within the threshold and the interval is open on that side:
//    interval_low_bounded (interval_high_bounded) is false and the end is x_min (x_max).
//  - Standard error from the linearised 3-parameter model: cov = s^2 (J^T J)^-1,
//    s^2 = SSE/(n-3), J rows (1, max(0, x-x_c), -a [x > x_c]).
// Both are NaN (and the bounded flags false) when not available.
//
// Pure functions, thread-safe.
#ifndef DRUM_ENGINE_ANALYSIS_HINGE_FIT_H_
#define DRUM_ENGINE_ANALYSIS_HINGE_FIT_H_

#include <string>
#include <vector>

#include "base/status.h"

namespace drum::analysis {

enum class HingeOutcome {
  kTransition,            // Omega_c inside (x_min, x_max)
  kContinuousEverywhere,  // linear increase over the whole range: Omega_c <= x_min
  kDiscreteEverywhere,    // flat over the whole range: Omega_c >= x_max
  kInsufficientData,      // < 3 points or < 3 distinct x
};
const char* HingeOutcomeName(HingeOutcome o);  // "transition", "continuous_everywhere", ...

struct HingeFit {
  HingeOutcome outcome = HingeOutcome::kInsufficientData;
  int n = 0;                  // number of points
  double omega_c = 0;         // x of the break (see the outcome rules above)
  double c = 0;               // plateau level, y units
  double a = 0;               // slope right of the break, y per x, >= 0
  double sse = 0;             // residual sum of squares of the chosen model
  double sse_hinge = 0;       // best hinge with x_c interior (equal to sse for kTransition)
  double sse_line = 0;        // best line with a >= 0 (the x_c <= x_min limit)
  double sse_constant = 0;    // constant (the a = 0 limit)
  double omega_c_stderr = 0;  // NaN unless kTransition with n >= 4
  double interval_low = 0;    // profile-likelihood 95% interval for omega_c (NaN if n/a)
  double interval_high = 0;
  bool interval_low_bounded = false;   // false: open below (reaches x_min)
  bool interval_high_bounded = false;  // false: open above (reaches x_max)
  double x_min = 0, x_max = 0;         // data range
};

// Least-squares (c, a >= 0) at a fixed break x_c; returns the SSE.
double HingeSseAt(const std::vector<double>& x, const std::vector<double>& y, double x_c, double* c,
                  double* a);

// Which "no transition in range" answers the data allow. The sweep service clears
// allow_continuous_everywhere when the run at the smallest Omega is itself discrete
// (stick-slip there contradicts "continuous at every Omega"), and
// allow_discrete_everywhere when the run at the largest Omega is continuous. A
// disallowed limit is dropped from the model selection: the hinge then only has to
// beat the allowed one, and if it does not, the allowed limit is the answer. With both
// disallowed (discrete at the slowest, continuous at the fastest: a transition lies in
// range) any interior hinge with a > 0 is kept; only a degenerate one falls back to
// the default rules.
struct HingeOptions {
  bool allow_continuous_everywhere = true;
  bool allow_discrete_everywhere = true;
};

// The runs' own regimes at the ends of the Omega range veto a contradicting "no
// transition" answer (docs/analysis.md section 5): a discrete run at the
// smallest Omega rules out "continuous everywhere", a continuous run at the
// largest rules out "discrete everywhere". regimes[i] belongs to x[i] and is
// "discrete", "continuous" or "" (unknown: no veto); an empty `regimes` gives
// the default options. The service's per-forcing fits and `drumsim fit --csv`
// (optional `regime` column) both decide this way.
HingeOptions HingeOptionsFromRegimes(const std::vector<double>& x,
                                     const std::vector<std::string>& regimes);

// Fits the hinge. InvalidArgument if x and y differ in length or hold non-finite
// values; otherwise OK, with kInsufficientData as a valid outcome.
StatusOr<HingeFit> FitHinge(const std::vector<double>& x, const std::vector<double>& y,
                            const HingeOptions& options = HingeOptions());

// The upper 1-alpha quantile of Fisher's F(d1, d2) distribution (d1, d2 > 0), e.g.
// FQuantile(0.95, 1, 5) = 6.6079. Computed by bisection on the regularised incomplete
// beta function; accurate to ~1e-10 relative.
double FQuantile(double p, double d1, double d2);

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_HINGE_FIT_H_
