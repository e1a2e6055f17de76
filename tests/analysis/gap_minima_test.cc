// Delta K_min per gap between avalanches and the strict return test, on
// synthetic K(t) whose gap minima are known in closed form: avalanche pulses
// on top of a level that is constant within each gap.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "engine/analysis/run_analysis.h"

namespace drum::analysis {
namespace {

using engine::Sample;

constexpr double kMgd = 1.308997e-6 * 9.81 * 1e-3;  // J
constexpr double kRigid = 3e-7;                     // J
constexpr double kPulse = 5e-6;                     // J, about 390 m g d

// Peaks at t = 1, 2, ..., n_peaks s (Gaussian pulses, sigma 0.05 s: at a gap's
// middle a pulse adds 5e-6 exp(-50) ~ 1e-27 J); the level between peak k and
// k+1 is levels[k] m g d, and `edge` m g d before the first peak and after
// the last. Samples every 0.01 s over [0.01, n_peaks + 1].
std::vector<Sample> Gapped(const std::vector<double>& levels, double edge) {
  const int n_peaks = static_cast<int>(levels.size()) + 1;
  std::vector<Sample> out;
  for (int i = 1; i <= 100 * (n_peaks + 1); ++i) {
    Sample s;
    s.index = i - 1;
    s.time = 0.01 * i;
    s.step = i;
    const double nearest = std::round(s.time);
    double pulse = 0;
    if (nearest >= 1 && nearest <= n_peaks) {
      const double d = s.time - nearest;
      pulse = kPulse * std::exp(-0.5 * d * d / 0.0025);
    }
    const int gap = static_cast<int>(std::floor(s.time)) - 1;  // between peak gap+1 and gap+2
    const double level = gap >= 0 && gap < static_cast<int>(levels.size()) ? levels[gap] : edge;
    s.kinetic_rigid = kRigid;
    s.kinetic_translational = kRigid + level * kMgd + pulse;
    s.surface_angle = 30;
    out.push_back(s);
  }
  return out;
}

RegimeCriteria With(DeltaKMinDefinition d) {
  RegimeCriteria c;
  c.delta_k_min_definition = d;
  return c;
}

// Gap minima 0, 1, 5, 2, 8 m g d: lowest 0, mean 3.2, median 2; the edges (10
// m g d before the first and after the last peak) are not gaps.
TEST(GapMinimaTest, EachDefinitionOfKnownMinima) {
  const auto samples = Gapped({0, 1, 5, 2, 8}, 10);
  for (auto [def, expected] :
       {std::pair{DeltaKMinDefinition::kLowest, 0.0}, std::pair{DeltaKMinDefinition::kGapMean, 3.2},
        std::pair{DeltaKMinDefinition::kGapMedian, 2.0}}) {
    const auto r = AnalyzeRun(samples, 0.0, 1.0, kMgd, With(def));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_EQ(r->avalanche_count, 6);
    EXPECT_EQ(r->gaps, 5);
    ASSERT_EQ(r->gap_minima.size(), 5u);
    const double want[] = {0, 1, 5, 2, 8};
    for (int k = 0; k < 5; ++k) EXPECT_NEAR(r->gap_minima[k], want[k] * kMgd, 1e-15) << "gap " << k;
    EXPECT_NEAR(r->delta_k_min_lowest, 0.0, 1e-15);
    EXPECT_NEAR(r->delta_k_min_gap_mean, 3.2 * kMgd, 1e-15);
    EXPECT_NEAR(r->delta_k_min_gap_median, 2.0 * kMgd, 1e-15);
    EXPECT_NEAR(r->delta_k_min, expected * kMgd, 1e-15) << DeltaKMinDefinitionName(def);
  }
}

// An even number of gaps: the median is the mean of the middle two.
TEST(GapMinimaTest, MedianOfAnEvenCount) {
  const auto r =
      AnalyzeRun(Gapped({4, 1, 7, 2}, 10), 0.0, 1.0, kMgd, With(DeltaKMinDefinition::kGapMedian));
  ASSERT_TRUE(r.ok());
  EXPECT_NEAR(r->delta_k_min, 3.0 * kMgd, 1e-15);  // (2 + 4) / 2
  EXPECT_NEAR(r->delta_k_min_gap_mean, 3.5 * kMgd, 1e-15);
}

// The case the operational test misses: one gap comes back to the base, the
// others stay 3-3.5 m g d above it. The operational test (return level
// max(2 m g d, 0.1 x 390 m g d) = 39 m g d) calls every gap returned; the
// strict one (within 1 m g d of the floor) only 2 of 4, so the run is
// continuous by it (2/4 < 2/3); with a floor of 2.6 m g d all four return.
TEST(GapMinimaTest, StrictReturnAgainstTheVibrationFloor) {
  const auto samples = Gapped({0.5, 3.0, 3.5, 0.8}, 10);
  const auto no_floor = AnalyzeRun(samples, 0.0, 1.0, kMgd, RegimeCriteria(), 0.0);
  ASSERT_TRUE(no_floor.ok());
  EXPECT_TRUE(no_floor->vibration_floor_measured);
  EXPECT_EQ(no_floor->gaps_returned, 4);
  EXPECT_EQ(no_floor->regime, Regime::kDiscrete);
  EXPECT_EQ(no_floor->gaps_returned_strict, 2);
  EXPECT_EQ(no_floor->regime_strict, Regime::kContinuous);

  const auto floor = AnalyzeRun(samples, 0.0, 1.0, kMgd, RegimeCriteria(), 2.6 * kMgd);
  ASSERT_TRUE(floor.ok());
  EXPECT_DOUBLE_EQ(floor->vibration_floor, 2.6 * kMgd);
  EXPECT_EQ(floor->gaps_returned_strict, 4);
  EXPECT_EQ(floor->regime_strict, Regime::kDiscrete);

  // The threshold is the criterion's: 0.25 m g d above a floor of 0.3 is 0.55,
  // which only the 0.5 gap reaches.
  RegimeCriteria tight;
  tight.strict_return = 0.25;
  const auto t = AnalyzeRun(samples, 0.0, 1.0, kMgd, tight, 0.3 * kMgd);
  ASSERT_TRUE(t.ok());
  EXPECT_EQ(t->gaps_returned_strict, 1);
}

// Without a floor (NaN) the strict test uses 0 and says the floor was not measured.
TEST(GapMinimaTest, UnknownFloorIsZeroAndFlagged) {
  const auto r = AnalyzeRun(Gapped({0.5, 0.7, 0.2}, 10), 0.0, 1.0, kMgd);
  ASSERT_TRUE(r.ok());
  EXPECT_FALSE(r->vibration_floor_measured);
  EXPECT_EQ(r->vibration_floor, 0.0);
  EXPECT_EQ(r->gaps_returned_strict, 3);
  EXPECT_EQ(r->regime_strict, Regime::kDiscrete);
  EXPECT_FALSE(AnalyzeRun(Gapped({1}, 10), 0.0, 1.0, kMgd, RegimeCriteria(),
                          std::numeric_limits<double>::infinity())
                   .ok());
}

// Without gaps (steady flow at 20 m g d with 2 m g d ripples: no excursion)
// every definition is the window's single minimum, and the strict test judges
// that minimum against floor + threshold.
TEST(GapMinimaTest, WithoutGapsEveryDefinitionIsTheMinimum) {
  std::vector<Sample> flow;
  for (int i = 1; i <= 500; ++i) {
    Sample s;
    s.time = 0.01 * i;
    s.kinetic_rigid = kRigid;
    s.kinetic_translational = kRigid + (20 + 2 * std::sin(s.time * 7)) * kMgd;
    flow.push_back(s);
  }
  for (DeltaKMinDefinition d : {DeltaKMinDefinition::kLowest, DeltaKMinDefinition::kGapMean,
                                DeltaKMinDefinition::kGapMedian}) {
    const auto r = AnalyzeRun(flow, 0.0, 1.0, kMgd, With(d), 0.0);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->gaps, 0);
    EXPECT_DOUBLE_EQ(r->delta_k_min, r->delta_k_min_lowest);
    EXPECT_NEAR(r->delta_k_min, 18 * kMgd, 0.01 * kMgd);
    EXPECT_EQ(r->regime_strict, Regime::kContinuous);
  }
  const auto high_floor = AnalyzeRun(flow, 0.0, 1.0, kMgd, RegimeCriteria(), 17.5 * kMgd);
  EXPECT_EQ(high_floor->regime_strict, Regime::kDiscrete);  // 18 <= 17.5 + 1
}

TEST(GapMinimaTest, DefinitionNamesRoundTrip) {
  for (DeltaKMinDefinition d : {DeltaKMinDefinition::kLowest, DeltaKMinDefinition::kGapMean,
                                DeltaKMinDefinition::kGapMedian}) {
    DeltaKMinDefinition back = DeltaKMinDefinition::kLowest;
    ASSERT_TRUE(ParseDeltaKMinDefinition(DeltaKMinDefinitionName(d), &back));
    EXPECT_EQ(back, d);
  }
  DeltaKMinDefinition x;
  EXPECT_FALSE(ParseDeltaKMinDefinition("minimum", &x));
}

}  // namespace
}  // namespace drum::analysis
