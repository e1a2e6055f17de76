// The team governor (engine/team_governor.h) on synthetic step times: it keeps
// the faster way, prefers the caller alone unless the team is kTeamMargin
// faster, explores less often while the same way wins widely, and follows a
// change of the machine within one exploration interval.
#include "engine/team_governor.h"

#include <gtest/gtest.h>

#include <functional>

namespace drum::engine {
namespace {

// Runs `epochs` epochs with the step time of each way given by time(alone);
// returns the epochs run alone.
int RunEpochs(TeamGovernor* g, int epochs, const std::function<double(bool)>& time) {
  int alone = 0;
  for (int e = 0; e < epochs; ++e) {
    const bool way = g->alone();
    alone += way ? 1 : 0;
    for (int s = 0; s < TeamGovernor::kEpochSteps; ++s) {
      EXPECT_EQ(g->alone(), way) << "the way changes only between epochs";
      g->StepTook(time(way));
    }
  }
  return alone;
}

TEST(TeamGovernorTest, StartsOnTheTeamAndMeasuresTheOtherWayAfterTwoEpochs) {
  TeamGovernor g;
  EXPECT_FALSE(g.alone());
  RunEpochs(&g, 2, [](bool) { return 1e-4; });
  EXPECT_TRUE(g.alone()) << "epoch 3 measures the caller alone";
  EXPECT_EQ(g.team_epochs(), 2);
}

TEST(TeamGovernorTest, AFasterTeamKeepsTheTeamAndExploresLessOften) {
  TeamGovernor g;
  // The team twice as fast: after the first comparison only explorations run
  // alone, one per interval, and the interval doubles to kMaxExploreEvery.
  const int alone = RunEpochs(&g, 1000, [](bool a) { return a ? 2e-4 : 1e-4; });
  EXPECT_FALSE(g.prefers_alone());
  // Intervals 8, 16, 32, then 64: about 3 + 1000 / 65 explorations.
  EXPECT_GE(alone, 15);
  EXPECT_LE(alone, 22);
  EXPECT_NEAR(g.team_step_seconds(), 1e-4, 1e-12);
  EXPECT_NEAR(g.alone_step_seconds(), 2e-4, 1e-12);
}

TEST(TeamGovernorTest, ASlowTeamRunsAloneExceptForExplorations) {
  TeamGovernor g;
  // Beside a busy process: the team at 0.7x of one thread.
  const int alone = RunEpochs(&g, 1000, [](bool a) { return a ? 1e-4 : 1.0e-4 / 0.7; });
  EXPECT_TRUE(g.prefers_alone());
  EXPECT_GE(alone, 1000 - 2 - 25);  // two opening team epochs and the explorations
}

TEST(TeamGovernorTest, ATeamLessThanItsMarginFasterLeavesTheSecondCoreFree) {
  TeamGovernor g;
  // 3% faster on two cores is not worth the second core.
  RunEpochs(&g, 20, [](bool a) { return a ? 1e-4 : 0.97e-4; });
  EXPECT_TRUE(g.prefers_alone());
  TeamGovernor h;
  RunEpochs(&h, 20, [](bool a) { return a ? 1e-4 : 0.9e-4; });  // 10% faster: the team
  EXPECT_FALSE(h.prefers_alone());
}

TEST(TeamGovernorTest, FollowsTheMachineWhenItChanges) {
  TeamGovernor g;
  bool busy = false;
  auto time = [&busy](bool a) { return a ? 1e-4 : (busy ? 1.4e-4 : 0.6e-4); };
  RunEpochs(&g, 300, time);
  EXPECT_FALSE(g.prefers_alone()) << "idle: the team";
  busy = true;  // another process takes the second core
  // The next exploration finds it: within the longest interval plus one.
  RunEpochs(&g, TeamGovernor::kMaxExploreEvery + 2, time);
  EXPECT_TRUE(g.prefers_alone());
  busy = false;  // and leaves
  RunEpochs(&g, TeamGovernor::kMaxExploreEvery + 2, time);
  EXPECT_FALSE(g.prefers_alone());
}

}  // namespace
}  // namespace drum::engine
