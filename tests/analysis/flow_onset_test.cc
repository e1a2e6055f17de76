// FindFlowOnset against hand-counted cases, including the three forcings of
// docs/reproduction.md section 6 (counts of 3 seeds per speed), whose onsets
// bench/regime_fraction.py printed as 6.25 [6, 7], 5.38 [5, 5.5] and 2.75 [2.5, 3].
#include "engine/analysis/flow_onset.h"

#include <gtest/gtest.h>

namespace drum::analysis {
namespace {

std::vector<SpeedRegimes> Counts(const std::vector<double>& omega,
                                 const std::vector<int>& continuous, int seeds = 3) {
  std::vector<SpeedRegimes> out;
  for (size_t i = 0; i < omega.size(); ++i) out.push_back({omega[i], seeds, continuous[i]});
  return out;
}

const std::vector<double> kSpeeds = {1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5, 5.5, 6, 7};

TEST(FlowOnsetTest, ReproducesTheDocumentedOnsetsOfSectionSix) {
  const FlowOnset a = FindFlowOnset(Counts(kSpeeds, {0, 0, 0, 0, 0, 0, 0, 0, 2, 1, 3}));
  ASSERT_EQ(a.outcome, FlowOnsetOutcome::kBetween);
  // fraction 1/3 at 6 rpm, 1 at 7: crosses 1/2 at 6 + (1/2 - 1/3) / (2/3) = 6.25.
  EXPECT_DOUBLE_EQ(a.omega_rpm, 6.25);
  EXPECT_EQ(a.low_rpm, 6);
  EXPECT_EQ(a.high_rpm, 7);
  EXPECT_EQ(FormatFlowOnset(a), "6.25 [6, 7]");
  const FlowOnset hplus = FindFlowOnset(Counts(kSpeeds, {0, 0, 0, 0, 0, 1, 1, 0, 2, 3, 3}));
  EXPECT_NEAR(hplus.omega_rpm, 5.375, 1e-12);  // 0 at 5, 2/3 at 5.5
  EXPECT_EQ(FormatFlowOnset(hplus), "5.38 [5, 5.5]");
  const FlowOnset h180 = FindFlowOnset(Counts(kSpeeds, {0, 2, 1, 2, 2, 2, 2, 2, 3, 3, 3}));
  EXPECT_NEAR(h180.omega_rpm, 2.75, 1e-12);  // 1/3 at 2.5, 2/3 at 3
  EXPECT_EQ(FormatFlowOnset(h180), "2.75 [2.5, 3]");
}

TEST(FlowOnsetTest, AlwaysNeverAndNoData) {
  const FlowOnset always = FindFlowOnset(Counts({2, 3}, {2, 3}));
  EXPECT_EQ(always.outcome, FlowOnsetOutcome::kAlways);
  EXPECT_EQ(FormatFlowOnset(always), "<= 2 (always)");
  const FlowOnset never = FindFlowOnset(Counts({2, 3, 4}, {3, 3, 1}));
  EXPECT_EQ(never.outcome, FlowOnsetOutcome::kNever);  // the highest speed re-sticks
  EXPECT_EQ(FormatFlowOnset(never), "> 4 (never)");
  EXPECT_EQ(FindFlowOnset({}).outcome, FlowOnsetOutcome::kNoData);
  EXPECT_EQ(FindFlowOnset({{3, 0, 0}}).outcome, FlowOnsetOutcome::kNoData);
}

TEST(FlowOnsetTest, UnsortedInputAndRepeatedSpeedsAreMerged) {
  // 4 rpm given twice (1 of 2, then 2 of 2 = 3 of 4), speeds out of order.
  const FlowOnset o = FindFlowOnset({{5, 2, 2}, {4, 2, 1}, {3, 2, 0}, {4, 2, 2}});
  ASSERT_EQ(o.outcome, FlowOnsetOutcome::kBetween);
  EXPECT_EQ(o.low_rpm, 3);
  EXPECT_EQ(o.high_rpm, 4);
  EXPECT_DOUBLE_EQ(o.omega_rpm, 3 + (0.5 - 0) / (0.75 - 0) * 1);
  // Exactly half at the upper speed: the onset is that speed; an early flowing
  // speed below a re-sticking one does not count.
  const FlowOnset flat = FindFlowOnset({{3, 2, 2}, {3.5, 2, 0}, {4, 2, 1}, {5, 2, 2}});
  EXPECT_EQ(flat.low_rpm, 3.5);
  EXPECT_EQ(flat.high_rpm, 4);
  EXPECT_DOUBLE_EQ(flat.omega_rpm, 4.0);  // 0 at 3.5, 1/2 at 4: crosses at 4
}

}  // namespace
}  // namespace drum::analysis
