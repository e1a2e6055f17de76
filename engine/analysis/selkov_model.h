// The self-oscillation (modified Sel'kov) model of the study (docs/science.md section 6):
//
//   du/dt = eps (g(Omega) - (1 + v^2) u)
//   dv/dt = f(A) - v + (1 + v^2) u
//   f(A) = A^k,  g(Omega) = r1 (Omega + r2)
//
// u stands for the bed's potential energy, v for its kinetic energy; both and the
// model time t are dimensionless. A is the vibration amplitude in micrometres (um)
// and Omega the drum speed in rpm: the fitted constants r1, r2, k carry those units
// implicitly, so callers must pass A in um and Omega in rpm.
//
// Stability. The fixed point v* = f + g, u* = g / (1 + v*^2) is unique. Its Jacobian
// has determinant eps (1 + v*^2) > 0 and trace 2 u* v* - 1 - eps (1 + v*^2); the fixed
// point is unstable (limit cycle: discrete avalanches) where the trace is > 0 and
// stable (continuous flow) where it is < 0. With w = 1 + v*^2 the trace has the sign of
//
//   H(f, g) = 2 v* g - w (1 + eps w),   v* = f + g,
//
// the Hopf condition H = 0. H depends on (A, Omega) only through (f, g), H(f, 0) < 0,
// H < 0 for v* >= 1/sqrt(eps), and dH/df < 0 everywhere (so a larger amplitude always
// shrinks the discrete region). At fixed A the discrete region in Omega is therefore
// bounded: a band between a lower and an upper Hopf crossing (the lower one usually
// lies at Omega < 0 and so is not reported); the upper crossing is the study's
// critical speed Omega_c(A): discrete below, continuous above.
//
// All functions are pure and thread-safe.
#ifndef DRUM_ENGINE_ANALYSIS_SELKOV_MODEL_H_
#define DRUM_ENGINE_ANALYSIS_SELKOV_MODEL_H_

#include <optional>
#include <utility>
#include <vector>

#include "base/status.h"

namespace drum::analysis {

// The model constants; defaults are the study's fit.
struct SelkovParams {
  double eps = 0.01;   // time-scale ratio, dimensionless, > 0
  double r1 = 1.4109;  // g slope, 1/rpm, > 0
  double r2 = 2.7767;  // g offset, rpm
  double k = 5.6663;   // f exponent, dimensionless, > 0
};

// InvalidArgument unless eps > 0, r1 > 0, k > 0 and all are finite.
Status ValidateSelkovParams(const SelkovParams& p);

// f(A) = A^k for A >= 0 (A in um); 0 at A = 0.
double ForcingF(double amplitude_um, const SelkovParams& p);
// g(Omega) = r1 (Omega + r2) (Omega in rpm).
double RotationG(double omega_rpm, const SelkovParams& p);

struct FixedPoint {
  double u = 0;            // u* = g / (1 + v*^2)
  double v = 0;            // v* = f + g
  double trace = 0;        // 2 u* v* - 1 - eps (1 + v*^2)
  double determinant = 0;  // eps (1 + v*^2), always > 0
  bool unstable = false;   // trace > 0: limit cycle (discrete regime)
};

// The unique fixed point and its Jacobian invariants at (A [um], Omega [rpm]).
FixedPoint ComputeFixedPoint(double amplitude_um, double omega_rpm, const SelkovParams& p);

// The trace's sign function H(f, g) = 2 (f+g) g - w (1 + eps w), w = 1 + (f+g)^2.
double HopfFunction(double f, double g, double eps);

// The model's right-hand side at (u, v).
struct SelkovState {
  double u = 0;
  double v = 0;
};
SelkovState SelkovRhs(const SelkovState& s, double f, double g, double eps);

// One classical RK4 step of size dt.
SelkovState Rk4Step(const SelkovState& s, double f, double g, double eps, double dt);

// A sampled trajectory: t[i], u[i], v[i], i = 0..n (t[0] = 0).
struct Trajectory {
  std::vector<double> t;
  std::vector<double> u;
  std::vector<double> v;
  // Step-doubling (Richardson) estimate of the largest global error of the returned
  // series: max over the common time points of max(|u_dt - u_dt/2|, |v_dt - v_dt/2|)/15.
  // NaN when not requested.
  double error_estimate = 0;
};

struct IntegrationOptions {
  double t_end = 200;  // model time units, > 0 (the study's limit cycle: period ~14)
  double dt = 0.01;    // step, 0 < dt <= t_end
  double u0 = 0;       // initial u
  double v0 = 0;       // initial v
  // Output every `output_every` steps of size dt (t_end is always the last row).
  int output_every = 1;
  // If true, also integrate with dt/2 and return *that* (finer) solution sampled at
  // the dt grid, with error_estimate = max |y_dt - y_dt/2| / 15 (the finer solution's
  // error for a fourth-order scheme). If false, the plain dt solution, error NaN.
  bool estimate_error = true;
};

// Integrates the model from (u0, v0) with classical RK4. InvalidArgument for bad
// parameters or options (non-finite, dt <= 0, more than 5e7 steps); Diverged if the
// state becomes non-finite.
StatusOr<Trajectory> IntegrateSelkov(double amplitude_um, double omega_rpm, const SelkovParams& p,
                                     const IntegrationOptions& opt);

// The Hopf crossings in Omega >= 0 at one amplitude.
struct HopfCrossings {
  double amplitude_um = 0;
  // Every Omega >= 0 (rpm, ascending) where the trace changes sign.
  std::vector<double> crossings_rpm;
  // The Omega ranges (rpm) where the trace is > 0 (discrete regime), ascending; a range
  // starting at 0 means the regime is discrete down to Omega = 0.
  std::vector<std::pair<double, double>> discrete_ranges_rpm;
  // The upper branch: the end of the last discrete range (the study's Omega_c(A):
  // discrete just below, continuous above). Empty if no discrete range exists.
  std::optional<double> omega_c_upper_rpm;
  // The lower branch: the start of the first discrete range, if it is > 0 (continuous
  // again below it). Empty if the discrete range reaches Omega = 0 or does not exist.
  std::optional<double> omega_c_lower_rpm;
  bool AnyDiscrete() const { return !discrete_ranges_rpm.empty(); }
};

// Finds the crossings by scanning g in [g(0), 1/sqrt(eps)] (no crossing can lie above:
// H < 0 for v* >= 1/sqrt(eps)) on 4096 intervals and bisecting each sign change to
// machine precision. A tangential double root narrower than the scan (a discrete range
// thinner than ~(1/sqrt(eps) - g(0))/4096 / r1 rpm) can be missed. InvalidArgument for
// A < 0, non-finite A, or bad parameters.
StatusOr<HopfCrossings> FindHopfCrossings(double amplitude_um, const SelkovParams& p);

// The amplitude A_max (um) above which the trace is < 0 for every Omega >= 0 (no
// discrete regime at any drum speed). Because dH/df < 0 the set of amplitudes with a
// discrete regime is [0, A_max); it is found by bisection on A (to 1e-12 relative) of
// the predicate "max over Omega >= 0 of the trace > 0". Returns 0 if even A = 0 has no
// discrete regime. InvalidArgument for bad parameters.
StatusOr<double> MaxDiscreteAmplitude(const SelkovParams& p);

// The critical speed on the upper branch continued beyond A_max, for fitting:
// G(f)/r1 - r2 where G(f) is the largest root g > 0 of H(f, g) = 0 (or, past the
// fold where the roots vanish, g* / r1 - r2 + H(f, g*) with g* the g maximising H:
// continuous at the fold and falling beyond it, by 1 rpm per unit of the negative
// H maximum, so a measured Omega_c beyond the model's fold costs more the further
// past it lies). May be negative (= no discrete regime at any Omega >= 0). Equals
// omega_c_upper_rpm where that exists. InvalidArgument for A < 0 or bad parameters.
StatusOr<double> UpperCriticalOmegaExtended(double amplitude_um, const SelkovParams& p);

// The pieces of UpperCriticalOmegaExtended = g / r1 - r2 + fall_rpm, for fitting (g and
// fall_rpm depend on A, k and eps only): g the upper Hopf root in g (past the fold,
// the g maximising H), fall_rpm 0 on the branch and H's (negative) maximum past it.
struct UpperHopfRoot {
  double g = 0;
  double fall_rpm = 0;
  bool past_fold = false;
};
StatusOr<UpperHopfRoot> FindUpperHopfRoot(double amplitude_um, const SelkovParams& p);

// The same without the extension: empty past the fold, where H(f, g) < 0 for every
// g > 0 (no Hopf point, no discrete regime at any Omega). Used for upper bounds in
// the model fit, which such a model always respects.
StatusOr<std::optional<double>> UpperCriticalOmegaIfAny(double amplitude_um, const SelkovParams& p);

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_SELKOV_MODEL_H_
