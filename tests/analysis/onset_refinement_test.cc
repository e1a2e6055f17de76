// The onset bisection (engine/analysis/onset_refinement.h) on synthetic regime
// maps: a planted onset w* (continuous iff Omega >= w*) is found within the
// tolerance with ceil(log2(coarse bracket / tolerance)) extra points; speeds that
// flip back to discrete are reported; the answer does not depend on the order the
// results arrive in; seeds combine by the order statistic m = ceil(S/2) - 1.
#include "engine/analysis/onset_refinement.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <random>
#include <vector>

namespace drum::analysis {
namespace {

using Map = std::function<PointRegime(double)>;

Map Planted(double onset) {
  return
      [onset](double w) { return w >= onset ? PointRegime::kContinuous : PointRegime::kDiscrete; };
}

std::vector<ChainPoint> Classify(const std::vector<double>& speeds, const Map& map) {
  std::vector<ChainPoint> points;
  for (double w : speeds) points.push_back({w, true, map(w)});
  return points;
}

// Runs the bisection to the end as a sweep would: every next speed is "run"
// (classified by `map`) and added. Returns the final chain; *extra = points added.
ChainOnset Bisect(std::vector<ChainPoint> points, const Map& map, double tolerance, int* extra) {
  *extra = 0;
  for (int guard = 0; guard < 100; ++guard) {
    ChainOnset c = RefineChain(points, tolerance);
    if (!c.next_rpm) return c;
    points.push_back({*c.next_rpm, true, map(*c.next_rpm)});
    ++*extra;
  }
  ADD_FAILURE() << "the bisection did not end";
  return {};
}

const std::vector<double> kCoarse = {1, 2, 3, 4, 5, 6, 8, 10};

TEST(OnsetRefinementTest, FindsAPlantedOnsetWithinTheToleranceInLog2Steps) {
  for (double planted : {1.3, 3.3, 3.999, 4.0, 5.5, 7.1, 9.9}) {
    for (double tol : {0.5, 0.125, 0.05}) {
      int extra = 0;
      ChainOnset c = Bisect(Classify(kCoarse, Planted(planted)), Planted(planted), tol, &extra);
      ASSERT_EQ(c.onset.outcome, OnsetOutcome::kBetween) << planted;
      EXPECT_TRUE(c.converged);
      EXPECT_FALSE(c.stalled);
      EXPECT_LE(c.onset.high_rpm - c.onset.low_rpm, tol * (1 + 1e-9));
      // The bracket holds the planted onset: discrete at low, continuous at high.
      EXPECT_LT(c.onset.low_rpm, planted);
      EXPECT_GE(c.onset.high_rpm, planted);
      EXPECT_NEAR(c.onset.omega_rpm, planted, tol / 2 + 1e-12);
      // The coarse bracket that holds it, and the stated number of runs.
      const auto hi = std::lower_bound(kCoarse.begin(), kCoarse.end(), planted);
      const double width = *hi - *(hi - 1);
      const int expected = std::max(0, static_cast<int>(std::ceil(std::log2(width / tol) - 1e-9)));
      EXPECT_EQ(extra, expected) << "planted " << planted << " tol " << tol;
      EXPECT_TRUE(c.intermittent_rpm.empty());
    }
  }
}

TEST(OnsetRefinementTest, DefaultToleranceFromOneRpmBracketsIsThreeRuns) {
  int extra = 0;
  ChainOnset c = Bisect(Classify(kCoarse, Planted(3.3)), Planted(3.3), 0.125, &extra);
  EXPECT_EQ(extra, 3);  // 3.5, 3.25, 3.375
  EXPECT_DOUBLE_EQ(c.onset.low_rpm, 3.25);
  EXPECT_DOUBLE_EQ(c.onset.high_rpm, 3.375);
}

TEST(OnsetRefinementTest, IntermittentSpeedsBelowTheTopChangeAreReported) {
  // Continuous at 2 and 2.5 rpm, discrete again at 3, flowing for good from 3.3.
  const Map map = [](double w) {
    if (w >= 3.3) return PointRegime::kContinuous;
    if (w >= 2 && w < 2.8) return PointRegime::kContinuous;
    return PointRegime::kDiscrete;
  };
  int extra = 0;
  ChainOnset c = Bisect(Classify(kCoarse, map), map, 0.125, &extra);
  ASSERT_EQ(c.onset.outcome, OnsetOutcome::kBetween);
  EXPECT_LT(c.onset.low_rpm, 3.3);
  EXPECT_GE(c.onset.high_rpm, 3.3);
  EXPECT_EQ(c.intermittent_rpm, std::vector<double>({2}));
  // A flip inside the coarse bracket found by the bisection is reported too.
  std::vector<ChainPoint> pts = Classify({1, 2, 3, 4}, Planted(3.9));
  pts.push_back({3.5, true, PointRegime::kContinuous});
  pts.push_back({3.75, true, PointRegime::kDiscrete});
  ChainOnset flip = RefineChain(pts, 0.125);
  EXPECT_DOUBLE_EQ(flip.onset.low_rpm, 3.75);
  EXPECT_DOUBLE_EQ(flip.onset.high_rpm, 4);
  EXPECT_EQ(flip.intermittent_rpm, std::vector<double>({3.5}));
  EXPECT_FALSE(flip.converged);  // 0.25 rpm wide: bisect on
  EXPECT_EQ(flip.next_rpm, std::optional<double>(3.875));
}

TEST(OnsetRefinementTest, NoNextSpeedWhileAPointIsUnfinished) {
  std::vector<ChainPoint> pts = Classify(kCoarse, Planted(3.3));
  pts.push_back({3.5, false, PointRegime::kUnclassified});
  ChainOnset c = RefineChain(pts, 0.125);
  EXPECT_TRUE(c.pending);
  EXPECT_FALSE(c.next_rpm.has_value());
  EXPECT_DOUBLE_EQ(c.onset.low_rpm, 3);  // the finished points' bracket meanwhile
  EXPECT_DOUBLE_EQ(c.onset.high_rpm, 4);
}

TEST(OnsetRefinementTest, AMidpointWithoutARegimeStallsTheChain) {
  std::vector<ChainPoint> pts = Classify(kCoarse, Planted(3.3));
  pts.push_back({3.5, true, PointRegime::kUnclassified});  // e.g. FAILED
  ChainOnset c = RefineChain(pts, 0.125);
  EXPECT_TRUE(c.stalled);
  EXPECT_FALSE(c.next_rpm.has_value());
  EXPECT_FALSE(c.converged);
  EXPECT_EQ(c.unclassified_rpm, std::vector<double>({3.5}));
}

TEST(OnsetRefinementTest, AMidpointBackFromAResolvedSceneCountsAsTaken) {
  std::vector<ChainPoint> pts = Classify(kCoarse, Planted(3.3));
  pts.push_back({3.5 * (1 + 2e-16), true, PointRegime::kUnclassified});
  EXPECT_TRUE(RefineChain(pts, 0.125).stalled);
}

TEST(OnsetRefinementTest, AlwaysNeverAndNoData) {
  ChainOnset always = RefineChain(Classify(kCoarse, Planted(0.5)), 0.125);
  EXPECT_EQ(always.onset.outcome, OnsetOutcome::kAlways);
  EXPECT_DOUBLE_EQ(always.onset.high_rpm, 1);
  EXPECT_FALSE(always.next_rpm.has_value());
  ChainOnset never = RefineChain(Classify(kCoarse, Planted(11)), 0.125);
  EXPECT_EQ(never.onset.outcome, OnsetOutcome::kNever);
  EXPECT_DOUBLE_EQ(never.onset.low_rpm, 10);
  EXPECT_FALSE(never.next_rpm.has_value());
  // Continuous at 20 rpm only, discrete at 30: never, with 20 reported.
  ChainOnset flip = RefineChain({{10, true, PointRegime::kDiscrete},
                                 {20, true, PointRegime::kContinuous},
                                 {30, true, PointRegime::kDiscrete}},
                                5);
  EXPECT_EQ(flip.onset.outcome, OnsetOutcome::kNever);
  EXPECT_EQ(flip.intermittent_rpm, std::vector<double>({20}));
  ChainOnset none = RefineChain({{3, true, PointRegime::kUnclassified}}, 0.125);
  EXPECT_EQ(none.onset.outcome, OnsetOutcome::kNoData);
  EXPECT_EQ(FormatOnsetBracket(none.onset), "no data");
  EXPECT_EQ(FormatOnsetBracket(always.onset), "<= 1 (always)");
  EXPECT_EQ(FormatOnsetBracket(never.onset), "> 10 (never)");
}

TEST(OnsetRefinementTest, TheAnswerDoesNotDependOnTheOrderOfTheResults) {
  std::vector<ChainPoint> pts = Classify({1, 2, 3, 3.5, 3.25, 4, 5, 6, 8, 10}, Planted(3.3));
  const ChainOnset ref = RefineChain(pts, 0.125);
  std::mt19937 rng(7);
  for (int i = 0; i < 20; ++i) {
    std::shuffle(pts.begin(), pts.end(), rng);
    ChainOnset c = RefineChain(pts, 0.125);
    EXPECT_EQ(c.next_rpm, ref.next_rpm);
    EXPECT_EQ(c.onset.low_rpm, ref.onset.low_rpm);
    EXPECT_EQ(c.onset.high_rpm, ref.onset.high_rpm);
  }
  EXPECT_EQ(ref.next_rpm, std::optional<double>(3.375));
}

TEST(OnsetRefinementTest, SeedsCombineByTheOrderStatistic) {
  auto between = [](double lo, double hi) {
    return OnsetBracket{OnsetOutcome::kBetween, 0.5 * (lo + hi), lo, hi};
  };
  const double inf = std::numeric_limits<double>::infinity();
  // Three seeds: the median seed's ends.
  CombinedOnset three = CombineChains({between(3, 3.125), between(2.5, 2.625), between(4, 4.125)});
  EXPECT_EQ(three.seeds, 3);
  EXPECT_EQ(three.onset.outcome, OnsetOutcome::kBetween);
  EXPECT_DOUBLE_EQ(three.onset.low_rpm, 3);
  EXPECT_DOUBLE_EQ(three.onset.high_rpm, 3.125);
  EXPECT_DOUBLE_EQ(three.spread_low_rpm, 2.5);
  EXPECT_DOUBLE_EQ(three.spread_high_rpm, 4.125);
  // Two seeds: at least one of two flows from the lower hi; both are still stuck
  // at the lower lo.
  CombinedOnset two = CombineChains({between(3, 3.125), between(2.5, 2.625)});
  EXPECT_DOUBLE_EQ(two.onset.low_rpm, 2.5);
  EXPECT_DOUBLE_EQ(two.onset.high_rpm, 2.625);
  // Two of three never flow: the combined onset is above the range.
  CombinedOnset never =
      CombineChains({OnsetBracket{OnsetOutcome::kNever, 10, 10, inf},
                     OnsetBracket{OnsetOutcome::kNever, 10, 10, inf}, between(3, 3.125)});
  EXPECT_EQ(never.onset.outcome, OnsetOutcome::kNever);
  EXPECT_DOUBLE_EQ(never.onset.low_rpm, 10);
  CombinedOnset always = CombineChains({OnsetBracket{OnsetOutcome::kAlways, 1, -inf, 1},
                                        OnsetBracket{OnsetOutcome::kAlways, 1, -inf, 1},
                                        OnsetBracket{OnsetOutcome::kNoData, 0, 0, 0}});
  EXPECT_EQ(always.seeds, 2);
  EXPECT_EQ(always.onset.outcome, OnsetOutcome::kAlways);
  EXPECT_EQ(CombineChains({}).onset.outcome, OnsetOutcome::kNoData);
}

}  // namespace
}  // namespace drum::analysis
