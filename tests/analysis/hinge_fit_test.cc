#include "engine/analysis/hinge_fit.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace drum::analysis {
namespace {

double Hinge(double x, double c, double a, double xc) { return std::max(c, c + a * (x - xc)); }

TEST(HingeFitTest, FQuantileMatchesTables) {
  EXPECT_NEAR(FQuantile(0.95, 1, 5), 6.607891, 1e-5);
  EXPECT_NEAR(FQuantile(0.95, 1, 10), 4.964603, 1e-5);
  EXPECT_NEAR(FQuantile(0.95, 2, 7), 4.737414, 1e-5);
  EXPECT_NEAR(FQuantile(0.95, 1, 1), 161.4476, 1e-3);
}

TEST(HingeFitTest, ExactBreakBetweenDataPoints) {
  std::vector<double> x, y;
  for (int i = 1; i <= 10; ++i) {
    x.push_back(i);
    y.push_back(Hinge(i, 2e-8, 3e-8, 4.37));  // J over rpm, break between 4 and 5
  }
  const auto fit = FitHinge(x, y);
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->outcome, HingeOutcome::kTransition);
  EXPECT_NEAR(fit->omega_c, 4.37, 1e-7);
  EXPECT_NEAR(fit->c, 2e-8, 1e-15);
  EXPECT_NEAR(fit->a, 3e-8, 1e-15);
  EXPECT_LT(fit->sse, 1e-30);
}

TEST(HingeFitTest, NoisyDataRecoversTheBreakWithinItsInterval) {
  std::mt19937 rng(12345);
  std::normal_distribution<double> noise(0.0, 0.05);
  int covered = 0;
  const int trials = 40;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<double> x, y;
    for (double w = 1.0; w <= 10.0; w += 0.5) {
      x.push_back(w);
      y.push_back(Hinge(w, 0.2, 1.0, 5.3) + noise(rng));
    }
    const auto fit = FitHinge(x, y);
    ASSERT_TRUE(fit.ok());
    ASSERT_EQ(fit->outcome, HingeOutcome::kTransition);
    EXPECT_NEAR(fit->omega_c, 5.3, 0.3);
    EXPECT_NEAR(fit->a, 1.0, 0.1);
    EXPECT_TRUE(fit->interval_low_bounded && fit->interval_high_bounded);
    EXPECT_LE(fit->interval_low, fit->omega_c);
    EXPECT_GE(fit->interval_high, fit->omega_c);
    EXPECT_GT(fit->omega_c_stderr, 0);
    EXPECT_LT(fit->omega_c_stderr, 0.3);
    // The profile SSE at the interval ends equals the threshold.
    const double thr = fit->sse * (1 + FQuantile(0.95, 1, fit->n - 3) / (fit->n - 3));
    EXPECT_NEAR(HingeSseAt(x, y, fit->interval_low, nullptr, nullptr), thr, 1e-6 * thr);
    EXPECT_NEAR(HingeSseAt(x, y, fit->interval_high, nullptr, nullptr), thr, 1e-6 * thr);
    if (fit->interval_low <= 5.3 && 5.3 <= fit->interval_high) ++covered;
  }
  // A 95% interval: coverage in 40 trials well above 80%.
  EXPECT_GE(covered, 32);
}

// Energies in J (~1e-8) against Omega in rpm: the fit and its errors must not depend on
// the units (same data scaled by 1e-8 gives the same Omega_c, interval and error).
TEST(HingeFitTest, UnitScaleDoesNotMatter) {
  std::mt19937 rng(21);
  std::normal_distribution<double> noise(0.0, 0.1);
  std::vector<double> x, y, y_joule;
  for (double w = 1; w <= 10; w += 1) {
    x.push_back(w);
    y.push_back(Hinge(w, 0.2, 1.5, 4.3) + noise(rng));
    y_joule.push_back(1e-8 * y.back());
  }
  const auto a = FitHinge(x, y);
  const auto b = FitHinge(x, y_joule);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(b->outcome, HingeOutcome::kTransition);
  EXPECT_NEAR(b->omega_c, a->omega_c, 1e-7);  // golden section: ~sqrt(machine eps)
  EXPECT_NEAR(b->interval_low, a->interval_low, 1e-6);
  EXPECT_NEAR(b->interval_high, a->interval_high, 1e-6);
  ASSERT_TRUE(std::isfinite(b->omega_c_stderr));
  EXPECT_NEAR(b->omega_c_stderr, a->omega_c_stderr, 1e-6 * a->omega_c_stderr);
}

TEST(HingeFitTest, GlobalMinimumBeatsEveryGridBreak) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.1);
  std::vector<double> x, y;
  for (double w : {1.0, 1.5, 2.5, 3.0, 4.2, 5.0, 6.1, 7.3, 8.0}) {
    x.push_back(w);
    y.push_back(Hinge(w, 1.0, 0.8, 3.6) + noise(rng));
  }
  const auto fit = FitHinge(x, y);
  ASSERT_TRUE(fit.ok());
  for (double xc = 1.0; xc <= 8.0; xc += 1e-3) {
    EXPECT_GE(HingeSseAt(x, y, xc, nullptr, nullptr), fit->sse_hinge * (1 - 1e-12));
  }
}

TEST(HingeFitTest, LinearEverywhereIsContinuous) {
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::vector<double> x, y;
  for (double w = 2; w <= 10; w += 1) {
    x.push_back(w);
    y.push_back(0.5 + 0.3 * w + noise(rng));
  }
  const auto fit = FitHinge(x, y);
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->outcome, HingeOutcome::kContinuousEverywhere);
  EXPECT_EQ(fit->omega_c, 2.0);
  EXPECT_NEAR(fit->a, 0.3, 0.02);
}

TEST(HingeFitTest, FlatOrDecreasingIsDiscrete) {
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.02);
  std::vector<double> x, y, yd;
  for (double w = 1; w <= 8; w += 1) {
    x.push_back(w);
    y.push_back(1.0 + noise(rng));
    yd.push_back(3.0 - 0.2 * w);
  }
  for (const auto& yy : {y, yd}) {
    const auto fit = FitHinge(x, yy);
    ASSERT_TRUE(fit.ok());
    EXPECT_EQ(fit->outcome, HingeOutcome::kDiscreteEverywhere);
    EXPECT_EQ(fit->a, 0.0);
    EXPECT_EQ(fit->omega_c, 8.0);
  }
}

TEST(HingeFitTest, InsufficientData) {
  auto fit = FitHinge({1, 2}, {0, 1});
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->outcome, HingeOutcome::kInsufficientData);
  fit = FitHinge({1, 1, 2, 2}, {0, 0, 1, 1});  // only 2 distinct x
  EXPECT_EQ(fit->outcome, HingeOutcome::kInsufficientData);
  EXPECT_FALSE(FitHinge({1, 2, 3}, {1, 2}).ok());
  EXPECT_FALSE(FitHinge({1, 2, NAN}, {1, 2, 3}).ok());
}

TEST(HingeFitTest, ThreePointsGiveAPointEstimateWithoutInterval) {
  const auto fit = FitHinge({1, 2, 3}, {1, 1, 2});
  ASSERT_TRUE(fit.ok());
  EXPECT_EQ(fit->outcome, HingeOutcome::kTransition);
  EXPECT_NEAR(fit->omega_c, 2.0, 1e-6);
  EXPECT_TRUE(std::isnan(fit->interval_low));
  EXPECT_TRUE(std::isnan(fit->omega_c_stderr));
}

// HingeOptions: a disallowed limit drops out of the model selection.
TEST(HingeFitTest, DisallowedLimitsDropOutOfTheSelection) {
  // A clean line (continuous everywhere) with a little noise.
  std::vector<double> x = {1, 2, 3, 4, 5, 6, 7, 8}, y;
  for (double v : x) y.push_back(1.0 + 2.0 * v + 0.05 * std::sin(3.0 * v));
  const auto free_fit = FitHinge(x, y);
  ASSERT_TRUE(free_fit.ok());
  EXPECT_EQ(free_fit->outcome, HingeOutcome::kContinuousEverywhere);
  HingeOptions no_line;
  no_line.allow_continuous_everywhere = false;
  const auto forced = FitHinge(x, y, no_line);
  ASSERT_TRUE(forced.ok());
  EXPECT_NE(forced->outcome, HingeOutcome::kContinuousEverywhere);
  // A flat series (discrete everywhere) with the constant disallowed: a line or hinge.
  std::vector<double> flat;
  for (double v : x) flat.push_back(1.0 + 0.005 * v + 0.05 * std::sin(3.0 * v));
  EXPECT_EQ(FitHinge(x, flat)->outcome, HingeOutcome::kDiscreteEverywhere);
  HingeOptions no_const;
  no_const.allow_discrete_everywhere = false;
  EXPECT_NE(FitHinge(x, flat, no_const)->outcome, HingeOutcome::kDiscreteEverywhere);
  // Both disallowed: a transition lies in range, the best interior hinge is kept.
  HingeOptions none;
  none.allow_continuous_everywhere = none.allow_discrete_everywhere = false;
  EXPECT_EQ(FitHinge(x, y, none)->outcome, HingeOutcome::kTransition);
}

}  // namespace
}  // namespace drum::analysis
