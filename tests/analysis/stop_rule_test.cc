// The decided-stop rule (engine/analysis/stop_rule.h) on closed-form K(t)
// series, replayed as the run driver applies it: every 10 samples the samples so
// far are analysed with the window [0.5 t, t] and DecideRegime is asked.
#include "engine/analysis/stop_rule.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

namespace drum::analysis {
namespace {

using engine::Sample;

constexpr double kMgd = 1.308997e-6 * 9.81 * 1e-3;          // J
constexpr double kRigid = 2e-7;                             // J
constexpr double kDt = 0.01;                                // s between samples
constexpr double kOmega = 1.0 * 2 * std::numbers::pi / 60;  // 1 rpm

// K(t) = K_rigid + base + noise, plus Gaussian pulses of 5e-6 J (sigma 0.1 s)
// every `period` s from t = 0.65 s when period > 0; `rigid_factor` scales K
// against K_rigid (below 1: a bed that slips).
std::vector<Sample> Series(double duration, double period, double base, double rigid_factor = 1,
                           unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.1 * kMgd);
  std::vector<Sample> out;
  for (int i = 1; i * kDt <= duration + 1e-9; ++i) {
    Sample s;
    s.index = i - 1;
    s.time = i * kDt;
    s.step = i * 1000;
    double pulse = 0;
    if (period > 0) {
      const double ds = s.time - (0.65 + std::round((s.time - 0.65) / period) * period);
      pulse = 5e-6 * std::exp(-0.5 * ds * ds / 0.01);
    }
    s.kinetic_rigid = kRigid;
    s.kinetic_translational = rigid_factor * kRigid + base + noise(rng) + pulse;
    out.push_back(s);
  }
  return out;
}

struct Stop {
  int64_t index = -1;  // the sample after which the run stops; -1: at its length
  StopVerdict verdict = StopVerdict::kUndecided;
};

Stop Replay(const std::vector<Sample>& all, const StopRuleParams& params) {
  std::vector<Sample> so_far;
  for (size_t i = 0; i + 1 < all.size(); ++i) {  // the last sample ends the run anyway
    so_far.push_back(all[i]);
    if (so_far.size() % 10 != 0) continue;
    StatusOr<RunAnalysis> a = AnalyzeRun(so_far, 0.5, 1.0, kMgd);
    EXPECT_TRUE(a.ok());
    const double window_turns = kOmega * 0.5 * so_far.back().time / (2 * std::numbers::pi);
    const StopVerdict v = DecideRegime(*a, window_turns, params);
    if (v != StopVerdict::kUndecided) return {static_cast<int64_t>(i), v};
  }
  return {};
}

// Peaks at 0.65 + 1.3 n s: the window [t/2, t] holds 7 peaks (6 gaps) first at
// the closed-form time t* below, and the stop is the first check after it.
TEST(StopRuleTest, PeriodicStickSlipIsDecidedDiscreteAfterTheStatedGaps) {
  const double period = 1.3;
  const auto samples = Series(120, period, 0.2 * kMgd);
  StopRuleParams params;  // 6 gaps
  const Stop stop = Replay(samples, params);
  ASSERT_GE(stop.index, 0);
  EXPECT_EQ(stop.verdict, StopVerdict::kDiscrete);
  const double t = samples[stop.index].time;
  // Peaks in [t/2, t] are counted once both their rise and fall are inside; a
  // peak counts once the pulse has fallen below the exit level, ~0.2 s after it.
  auto peaks_in_window = [&](double at) {
    int n = 0;
    for (int k = 0; 0.65 + k * period <= at; ++k) {
      const double p = 0.65 + k * period;
      if (p >= at / 2 + 0.2 && p <= at - 0.2) ++n;
    }
    return n;
  };
  EXPECT_GE(peaks_in_window(t + 0.3), 7) << "stopped at t = " << t;
  EXPECT_LT(peaks_in_window(t - 0.5), 7) << "stopped late at t = " << t;
  EXPECT_LT(t, 25.0);
  StatusOr<RunAnalysis> a = AnalyzeRun(
      std::vector<Sample>(samples.begin(), samples.begin() + stop.index + 1), 0.5, 1.0, kMgd);
  ASSERT_TRUE(a.ok());
  EXPECT_GE(a->gaps, 6);
  EXPECT_NEAR(a->delta_k_min_gap_mean, 0.2 * kMgd, 0.5 * kMgd);

  params.decided_gaps = 12;  // twice the gaps: about twice the time
  const Stop later = Replay(samples, params);
  ASSERT_GE(later.index, 0);
  EXPECT_GT(samples[later.index].time, 1.8 * t);
}

// Flow 20 m g d above K_rigid that never returns: continuous once the window
// spans decided_flow_turns = 0.25 turn, i.e. at t = 2 x 0.25 x 60 s = 30 s at 1 rpm.
TEST(StopRuleTest, SteadyFlowIsDecidedContinuousAfterTheFlowTurns) {
  const auto samples = Series(120, 0, 20 * kMgd);
  const Stop stop = Replay(samples, StopRuleParams());
  ASSERT_GE(stop.index, 0);
  EXPECT_EQ(stop.verdict, StopVerdict::kContinuous);
  EXPECT_GE(samples[stop.index].time, 30.0 - 1e-9);
  EXPECT_LE(samples[stop.index].time, 30.0 + 10 * kDt + 1e-9);
}

// Avalanches whose gaps come back to 1.5 m g d: discrete by the lax return test
// (2 m g d), continuous by the strict one (1 m g d above a floor of 0): the
// regime never settles, so the run goes to its length.
TEST(StopRuleTest, ASeriesThatNeverSettlesRunsToItsLength) {
  const auto samples = Series(120, 1.3, 1.5 * kMgd);
  const Stop stop = Replay(samples, StopRuleParams());
  EXPECT_EQ(stop.index, -1);
  StatusOr<RunAnalysis> a = AnalyzeRun(samples, 0.5, 1.0, kMgd);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->regime, Regime::kDiscrete);
  EXPECT_EQ(a->regime_strict, Regime::kContinuous);
}

// A bed at rest while the wall slides: K about K_rigid / 20. Slipping, with no
// Delta K_min, decided after the flow turns.
TEST(StopRuleTest, ASlippingBedIsSlippingWithNoDeltaKMin) {
  const auto samples = Series(120, 0, 0, 0.05);
  StatusOr<RunAnalysis> a = AnalyzeRun(samples, 0.5, 1.0, kMgd);
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(a->valid);
  EXPECT_EQ(a->regime, Regime::kSlipping);
  EXPECT_EQ(a->regime_strict, Regime::kSlipping);
  EXPECT_STREQ(RegimeName(a->regime), "slipping");
  EXPECT_TRUE(std::isnan(a->delta_k_min));
  EXPECT_TRUE(std::isnan(a->delta_k_min_lowest));
  EXPECT_TRUE(std::isnan(a->delta_k_min_gap_mean));
  EXPECT_NEAR(a->median_rigid_ratio, 0.05, 0.01);
  const Stop stop = Replay(samples, StopRuleParams());
  ASSERT_GE(stop.index, 0);
  EXPECT_EQ(stop.verdict, StopVerdict::kSlipping);
  EXPECT_GE(samples[stop.index].time, 30.0 - 1e-9);
}

// A co-rotating bed (K = K_rigid) is not slipping.
TEST(StopRuleTest, ACoRotatingBedIsNotSlipping) {
  StatusOr<RunAnalysis> a = AnalyzeRun(Series(20, 0, 0.2 * kMgd), 0.5, 1.0, kMgd);
  ASSERT_TRUE(a.ok());
  EXPECT_NE(a->regime, Regime::kSlipping);
  EXPECT_NEAR(a->median_rigid_ratio, 1.0 + 0.2 * kMgd / kRigid, 0.005);
}

// A co-rotating bed with a single avalanche (no gap) keeps its window minimum
// as Delta K_min (about zero): a value of the discrete regime, not a missing one.
TEST(StopRuleTest, ADiscreteWindowWithoutAGapKeepsItsMinimum) {
  StatusOr<RunAnalysis> a = AnalyzeRun(Series(2.0, 100.0, 0.2 * kMgd), 0.0, 1.0, kMgd);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->regime, Regime::kDiscrete);
  EXPECT_EQ(a->gaps, 0);
  EXPECT_EQ(a->delta_k_min_gap_mean, a->delta_k_min_lowest);
  EXPECT_NEAR(a->delta_k_min_lowest, 0.2 * kMgd, 0.5 * kMgd);
}

}  // namespace
}  // namespace drum::analysis
