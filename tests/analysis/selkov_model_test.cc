#include "engine/analysis/selkov_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

namespace drum::analysis {
namespace {

// Late-time peak-to-peak range of u (the second half of the trajectory).
double LateRange(const Trajectory& t) {
  const size_t n = t.u.size();
  const auto [lo, hi] = std::minmax_element(t.u.begin() + n / 2, t.u.end());
  return *hi - *lo;
}

TEST(SelkovModelTest, FixedPointFormulas) {
  const SelkovParams p;
  for (double a : {0.0, 0.4, 0.8, 1.2}) {
    for (double w : {0.0, 2.0, 5.0, 10.0}) {
      const FixedPoint fp = ComputeFixedPoint(a, w, p);
      const double f = std::pow(a, p.k), g = p.r1 * (w + p.r2);
      EXPECT_NEAR(fp.v, f + g, 1e-12);
      EXPECT_NEAR(fp.u, g / (1 + fp.v * fp.v), 1e-14);
      const SelkovState rhs = SelkovRhs({fp.u, fp.v}, f, g, p.eps);
      EXPECT_NEAR(rhs.u, 0, 1e-12);
      EXPECT_NEAR(rhs.v, 0, 1e-12);
      // Trace and determinant against a finite-difference Jacobian.
      const double h = 1e-6;
      const SelkovState up = SelkovRhs({fp.u + h, fp.v}, f, g, p.eps);
      const SelkovState um = SelkovRhs({fp.u - h, fp.v}, f, g, p.eps);
      const SelkovState vp = SelkovRhs({fp.u, fp.v + h}, f, g, p.eps);
      const SelkovState vm = SelkovRhs({fp.u, fp.v - h}, f, g, p.eps);
      const double j11 = (up.u - um.u) / (2 * h), j21 = (up.v - um.v) / (2 * h);
      const double j12 = (vp.u - vm.u) / (2 * h), j22 = (vp.v - vm.v) / (2 * h);
      const double scale = 1 + std::abs(j21) + std::abs(j22);
      EXPECT_NEAR(fp.trace, j11 + j22, 1e-6 * scale);
      EXPECT_NEAR(fp.determinant, j11 * j22 - j12 * j21, 1e-6 * scale * scale);
      EXPECT_NEAR(fp.determinant, p.eps * (1 + fp.v * fp.v), 1e-12 * fp.determinant);
      EXPECT_EQ(fp.unstable, fp.trace > 0);
    }
  }
}

TEST(SelkovModelTest, StudyPointsDiscreteAndContinuous) {
  const SelkovParams p;
  EXPECT_TRUE(ComputeFixedPoint(0.8, 2.0, p).unstable);
  EXPECT_FALSE(ComputeFixedPoint(0.8, 10.0, p).unstable);
  IntegrationOptions opt;
  opt.t_end = 3000;
  opt.dt = 0.01;
  opt.estimate_error = false;
  const auto slow = IntegrateSelkov(0.8, 2.0, p, opt);
  const auto fast = IntegrateSelkov(0.8, 10.0, p, opt);
  ASSERT_TRUE(slow.ok() && fast.ok());
  EXPECT_GT(LateRange(*slow), 0.3);   // sawtooth limit cycle, u in ~[0, 0.55]
  EXPECT_LT(LateRange(*fast), 1e-6);  // decayed to the fixed point
  EXPECT_NEAR(fast->u.back(), ComputeFixedPoint(0.8, 10.0, p).u, 1e-6);
}

// A smooth case: the decay at A = 0.8, Omega = 10 from u0 = 1.2 u*, v0 = v*, over
// t in [0, 20]. The sup-norm global error on a common grid (every 0.1) against a
// dt = 0.1/256 reference must drop by 2^4 = 16 per halving of dt (accepted
// 15..17.5 for dt = 0.05, 0.025, 0.0125; the ratios: docs/validation.md section 5).
Trajectory SmoothCase(double dt, bool estimate_error) {
  const SelkovParams p;
  const FixedPoint fp = ComputeFixedPoint(0.8, 10.0, p);
  IntegrationOptions opt;
  opt.t_end = 20;
  opt.dt = dt;
  opt.u0 = 1.2 * fp.u;
  opt.v0 = fp.v;
  opt.estimate_error = estimate_error;
  opt.output_every = static_cast<int>(std::lround(0.1 / dt));
  return *IntegrateSelkov(0.8, 10.0, p, opt);
}

double SupError(const Trajectory& t, const Trajectory& ref) {
  double e = 0;
  for (size_t i = 0; i < t.u.size(); ++i) {
    e = std::max({e, std::abs(t.u[i] - ref.u[i]), std::abs(t.v[i] - ref.v[i])});
  }
  return e;
}

TEST(SelkovModelTest, Rk4IsFourthOrder) {
  const Trajectory ref = SmoothCase(0.1 / 256, false);
  double prev = SupError(SmoothCase(0.1, false), ref);
  for (double dt : {0.05, 0.025, 0.0125}) {
    const double err = SupError(SmoothCase(dt, false), ref);
    const double ratio = prev / err;
    EXPECT_GT(ratio, 15.0) << "dt " << dt;
    EXPECT_LT(ratio, 17.5) << "dt " << dt;
    prev = err;
  }
}

// The Richardson estimate |y_dt - y_dt/2| / 15 against the true error of the returned
// (dt/2) solution: within 20% on the smooth case (docs/validation.md section 5).
TEST(SelkovModelTest, StepDoublingEstimateTracksTheTrueError) {
  const Trajectory ref = SmoothCase(0.1 / 256, false);
  for (double dt : {0.1, 0.05}) {
    const Trajectory est = SmoothCase(dt, true);
    const double true_err = SupError(est, ref);
    EXPECT_GT(est.error_estimate, 0.8 * true_err) << "dt " << dt;
    EXPECT_LT(est.error_estimate, 1.25 * true_err) << "dt " << dt;
  }
}

TEST(SelkovModelTest, RejectsBadInput) {
  SelkovParams p;
  IntegrationOptions opt;
  opt.dt = -1;
  EXPECT_EQ(IntegrateSelkov(0.8, 2, p, opt).status().code(), StatusCode::kInvalidArgument);
  opt.dt = 0.01;
  EXPECT_EQ(IntegrateSelkov(-0.1, 2, p, opt).status().code(), StatusCode::kInvalidArgument);
  p.r1 = 0;
  EXPECT_EQ(FindHopfCrossings(0.5, p).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MaxDiscreteAmplitude(p).status().code(), StatusCode::kInvalidArgument);
}

TEST(SelkovModelTest, HopfCrossingZeroesTheTrace) {
  const SelkovParams p;
  for (double a : {0.0, 0.3, 0.6, 0.8, 1.0}) {
    const auto h = FindHopfCrossings(a, p);
    ASSERT_TRUE(h.ok());
    ASSERT_TRUE(h->omega_c_upper_rpm.has_value()) << a;
    const double wc = *h->omega_c_upper_rpm;
    EXPECT_NEAR(ComputeFixedPoint(a, wc, p).trace, 0, 1e-9);
    EXPECT_GT(ComputeFixedPoint(a, wc - 0.01, p).trace, 0);
    EXPECT_LT(ComputeFixedPoint(a, wc + 0.01, p).trace, 0);
    EXPECT_NEAR(*UpperCriticalOmegaExtended(a, p), wc, 1e-9);
  }
  // Omega_c falls as A grows (the study's Fig. 3b).
  EXPECT_GT(*FindHopfCrossings(0.3, p)->omega_c_upper_rpm,
            *FindHopfCrossings(0.8, p)->omega_c_upper_rpm);
}

// The Hopf curve against direct integration: a limit cycle just below Omega_c, decay to
// the fixed point just above, started near the fixed point.
TEST(SelkovModelTest, HopfCurveMatchesIntegration) {
  const SelkovParams p;
  for (double a : {0.3, 0.6, 0.8}) {
    const double wc = *FindHopfCrossings(a, p)->omega_c_upper_rpm;
    for (double dw : {-0.3, 0.3}) {
      const double w = wc + dw;
      const FixedPoint fp = ComputeFixedPoint(a, w, p);
      IntegrationOptions opt;
      opt.t_end = 6000;
      opt.dt = 0.02;
      opt.u0 = fp.u * 1.05;
      opt.v0 = fp.v;
      opt.estimate_error = false;
      const auto t = IntegrateSelkov(a, w, p, opt);
      ASSERT_TRUE(t.ok());
      if (dw < 0) {
        EXPECT_GT(LateRange(*t), 0.1 * fp.u) << "A " << a << " Omega " << w;
      } else {
        EXPECT_LT(LateRange(*t), 1e-4 * fp.u) << "A " << a << " Omega " << w;
      }
    }
  }
}

TEST(SelkovModelTest, MaxDiscreteAmplitude) {
  const SelkovParams p;
  const auto amax = MaxDiscreteAmplitude(p);
  ASSERT_TRUE(amax.ok());
  EXPECT_GT(*amax, 1.0);  // the study: transitions up to A ~ 1 um, none from 1.166 um
  EXPECT_LT(*amax, 1.166);
  const auto below = FindHopfCrossings(*amax - 1e-4, p);
  const auto above = FindHopfCrossings(*amax + 1e-4, p);
  EXPECT_TRUE(below->AnyDiscrete());
  EXPECT_FALSE(above->AnyDiscrete());
  EXPECT_LT(*below->omega_c_upper_rpm, 0.5);  // the band closes near Omega = 0
  // Above A_max the trace is negative at every Omega >= 0.
  for (double w = 0; w <= 20; w += 0.05) EXPECT_LT(ComputeFixedPoint(*amax + 1e-3, w, p).trace, 0);
}

TEST(SelkovModelTest, BothBranchesJustBelowTheFold) {
  // Just below A_max the discrete band closes by a fold at Omega > 0: both Hopf
  // branches lie at Omega >= 0 (A_max - 1e-4 um: about 0.004 and 0.147 rpm).
  const SelkovParams p;
  const double a = *MaxDiscreteAmplitude(p) - 1e-4;
  const auto h = FindHopfCrossings(a, p);
  ASSERT_TRUE(h.ok());
  ASSERT_TRUE(h->omega_c_lower_rpm.has_value());
  ASSERT_TRUE(h->omega_c_upper_rpm.has_value());
  EXPECT_EQ(h->crossings_rpm.size(), 2u);
  const double lo = *h->omega_c_lower_rpm, hi = *h->omega_c_upper_rpm;
  EXPECT_LT(lo, hi);
  EXPECT_NEAR(ComputeFixedPoint(a, lo, p).trace, 0, 1e-9);
  EXPECT_NEAR(ComputeFixedPoint(a, hi, p).trace, 0, 1e-9);
  EXPECT_GT(ComputeFixedPoint(a, 0.5 * (lo + hi), p).trace, 0);
  EXPECT_LT(ComputeFixedPoint(a, 0.5 * lo, p).trace, 0);
  EXPECT_LT(ComputeFixedPoint(a, hi + 0.01, p).trace, 0);
}

}  // namespace
}  // namespace drum::analysis
