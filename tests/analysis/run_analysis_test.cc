#include "engine/analysis/run_analysis.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace drum::analysis {
namespace {

using engine::Sample;

constexpr double kMgd = 1.308997e-6 * 9.81 * 1e-3;  // J, one grain falling one diameter
constexpr double kRigid = 2e-7;                     // J

// Stick-slip: Gaussian avalanche pulses of 5e-6 J (sigma 0.1 s) every `period` s, first
// at t = 0.65 s; between them K sits 0.2 m g d above K_rigid, with noise of 0.1 m g d.
// The surface angle rises 25 -> 35 deg during build-up, holds at 35 just before the
// avalanche and drops to 25 during it.
std::vector<Sample> StickSlip(double period, double duration, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.1 * kMgd);
  std::vector<Sample> s;
  const double dt = 0.01;
  for (int i = 1; i * dt <= duration + 1e-9; ++i) {
    Sample x;
    x.index = i - 1;
    x.time = i * dt;
    x.step = i * 1000;
    const double n = std::round((x.time - 0.65) / period);
    const double ds = x.time - (0.65 + n * period);  // in [-period/2, period/2]
    const double pulse = 5e-6 * std::exp(-0.5 * ds * ds / 0.01);
    x.kinetic_rigid = kRigid * (1 + 0.01 * std::sin(x.time));
    x.kinetic_translational = x.kinetic_rigid + 0.2 * kMgd + noise(rng) + pulse;
    if (ds < -0.3) {
      x.surface_angle = 25 + 10 * (ds + period / 2 - 0) / (period / 2 - 0.3 + period / 2 - 0.3);
      // the rise continues from the previous cycle's ds > 0.3 branch below
    }
    if (ds > 0.3) x.surface_angle = 25 + 10 * (ds - 0.3) / (period - 0.6);
    if (ds < -0.3) x.surface_angle = 25 + 10 * (ds + period - 0.3) / (period - 0.6);
    if (ds >= -0.3 && ds < -0.15) x.surface_angle = 35;
    if (ds >= -0.15 && ds <= 0.15) x.surface_angle = 35 - 10 * (ds + 0.15) / 0.3;
    if (ds > 0.15 && ds <= 0.3) x.surface_angle = 25;
    s.push_back(x);
  }
  return s;
}

TEST(RunAnalysisTest, StickSlipIsDiscrete) {
  const auto samples = StickSlip(1.3, 20.0, 1);
  const auto r = AnalyzeRun(samples, 0.5, 1.0, kMgd);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  ASSERT_TRUE(r->valid);
  EXPECT_EQ(r->regime, Regime::kDiscrete);
  EXPECT_STREQ(RegimeName(r->regime), "discrete");
  // Peaks at 0.65 + 1.3 n in [10, 20]: n = 8..14.
  EXPECT_EQ(r->avalanche_count, 7);
  EXPECT_NEAR(r->mean_avalanche_period, 1.3, 0.011);
  EXPECT_NEAR(r->delta_k_min, 0.2 * kMgd, 0.5 * kMgd);
  EXPECT_LT(r->delta_k_min, 0.2 * kMgd);
  EXPECT_EQ(r->gaps, 6);
  EXPECT_EQ(r->gaps_returned, 6);
  ASSERT_TRUE(r->angles_valid);
  EXPECT_NEAR(r->surface_angle_before, 35.0, 1e-9);
  EXPECT_NEAR(r->surface_angle_after, 25.0, 1e-9);
  EXPECT_NEAR(r->window_start_s, 10.0, 1e-12);
  EXPECT_EQ(r->window_samples, 1001);
}

TEST(RunAnalysisTest, OnlyTheWindowCounts) {
  auto samples = StickSlip(1.3, 20.0, 2);
  samples[100].kinetic_translational = samples[100].kinetic_rigid - 1e-6;  // t = 1.01 s
  const auto r = AnalyzeRun(samples, 0.5, 1.0, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_GT(r->delta_k_min, -kMgd);
  const auto all = AnalyzeRun(samples, 0.0, 1.0, kMgd);
  EXPECT_NEAR(all->delta_k_min, -1e-6, 1e-12);
  EXPECT_NEAR(all->delta_k_min_time, 1.01, 1e-12);
  EXPECT_EQ(all->avalanche_count, 15);  // n = 0..14
}

TEST(RunAnalysisTest, SteadyFlowIsContinuous) {
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 2e-8);
  std::vector<Sample> s;
  for (int i = 1; i <= 1200; ++i) {
    Sample x;
    x.time = i * 0.01;
    x.kinetic_rigid = kRigid;
    // Flowing: 2e-6 J above rigid rotation, with a +-1e-6 J oscillation (peaks!) that
    // never brings K back to K_rigid.
    x.kinetic_translational = kRigid + 2e-6 + 1e-6 * std::sin(2 * M_PI * x.time / 0.7) + noise(rng);
    x.surface_angle = 30;
    s.push_back(x);
  }
  const auto r = AnalyzeRun(s, 0.5, 1.0, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->regime, Regime::kContinuous);
  EXPECT_GE(r->avalanche_count, 8);  // the oscillation's maxima are still counted
  EXPECT_EQ(r->gaps_returned, 0);
  EXPECT_NEAR(r->delta_k_min, 1e-6, 1e-7);
  EXPECT_FALSE(r->angles_valid);
  EXPECT_TRUE(std::isnan(r->surface_angle_before));
}

TEST(RunAnalysisTest, FlatSeriesHasNoAvalanches) {
  std::vector<Sample> s;
  for (int i = 1; i <= 100; ++i) {
    Sample x;
    x.time = i * 0.1;
    x.kinetic_rigid = kRigid;
    x.kinetic_translational = kRigid + 5e-7 + 1e-9 * (i % 3);
    s.push_back(x);
  }
  const auto r = AnalyzeRun(s, 0.5, 1.0, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->avalanche_count, 0);
  EXPECT_EQ(r->regime, Regime::kContinuous);
  EXPECT_TRUE(std::isnan(r->mean_avalanche_period));
  EXPECT_NEAR(r->delta_k_min, 5e-7, 1e-12);
}

TEST(RunAnalysisTest, EmptyWindowIsInvalidNotAnError) {
  std::vector<Sample> s(3);
  s[0].time = 1;
  s[1].time = 2;
  s[2].time = 10;
  const auto r = AnalyzeRun(s, 0.3, 0.9, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->valid);
  EXPECT_TRUE(std::isnan(r->delta_k_min));
  const auto none = AnalyzeRun({}, 0.5, 1.0, kMgd);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->valid);
}

TEST(RunAnalysisTest, RejectsBadArguments) {
  const auto s = StickSlip(1.3, 4.0, 3);
  EXPECT_EQ(AnalyzeRun(s, 0.6, 0.5, kMgd).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(AnalyzeRun(s, -0.1, 0.5, kMgd).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(AnalyzeRun(s, 0.5, 1.1, kMgd).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(AnalyzeRun(s, 0.5, 1.0, 0.0).status().code(), StatusCode::kInvalidArgument);
  auto unsorted = s;
  std::swap(unsorted[3], unsorted[4]);
  EXPECT_EQ(AnalyzeRun(unsorted, 0.5, 1.0, kMgd).status().code(), StatusCode::kInvalidArgument);
}

// A build-up longer than the window: the bed co-rotates (K within 0.1 m g d of K_rigid)
// the whole time, no avalanche at all. That is stick, not flow: discrete.
TEST(RunAnalysisTest, CoRotatingWindowIsDiscrete) {
  std::vector<Sample> s;
  for (int i = 1; i <= 100; ++i) {
    Sample x;
    x.time = i * 0.1;
    x.kinetic_rigid = kRigid;
    x.kinetic_translational = kRigid + 0.1 * kMgd * (i % 2);
    s.push_back(x);
  }
  const auto r = AnalyzeRun(s, 0.5, 1.0, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->avalanche_count, 0);
  EXPECT_EQ(r->regime, Regime::kDiscrete);
  EXPECT_NEAR(r->delta_k_min, 0.0, 1e-12);
}

// One avalanche in the window after a long build-up (a slow drum): discrete, and its
// period is not measured. The same pulse on a flowing base (60 m g d, above the return
// level of 0.1 x the peak) is continuous.
TEST(RunAnalysisTest, OneAvalancheIsJudgedByTheBase) {
  for (double base : {0.2 * kMgd, 60 * kMgd}) {
    std::vector<Sample> s;
    for (int i = 1; i <= 400; ++i) {
      Sample x;
      x.time = i * 0.01;
      x.kinetic_rigid = kRigid;
      const double ds = x.time - 3.2;
      x.kinetic_translational = kRigid + base + 5e-6 * std::exp(-0.5 * ds * ds / 0.01);
      s.push_back(x);
    }
    const auto r = AnalyzeRun(s, 0.5, 1.0, kMgd);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->avalanche_count, 1) << base;
    EXPECT_TRUE(std::isnan(r->mean_avalanche_period));
    EXPECT_EQ(r->regime, base < kMgd ? Regime::kDiscrete : Regime::kContinuous) << base;
  }
}

}  // namespace
}  // namespace drum::analysis
