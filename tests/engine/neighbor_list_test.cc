// NeighborList: exact pair sets on hand-built systems and contact history
// carried across rebuilds.
#include "engine/neighbor_list.h"

#include <gtest/gtest.h>

namespace drum::engine {
namespace {

std::vector<std::pair<int, int>> Pairs(const NeighborList& nl) {
  std::vector<std::pair<int, int>> out;
  for (size_t i = 0; i + 1 < nl.row_start_.size(); ++i)
    for (int k = nl.row_start_[i]; k < nl.row_start_[i + 1]; ++k)
      out.emplace_back(i, nl.neighbors_[k]);
  return out;
}

TEST(NeighborListTest, FindsExactlyThePairsWithinCutoff) {
  NeighborList nl;
  nl.Configure({-1, -1, -1}, {1, 1, 1}, 0.3);
  // A chain along x at spacing 0.25 plus one far particle; pairs only between neighbours.
  std::vector<Vec3> pos = {{-0.5, 0, 0}, {-0.25, 0, 0}, {0, 0, 0}, {0.25, 0, 0}, {0.9, 0.9, 0.9}};
  nl.Rebuild(pos);
  std::vector<std::pair<int, int>> expected = {{0, 1}, {1, 2}, {2, 3}};
  EXPECT_EQ(Pairs(nl), expected);
}

TEST(NeighborListTest, ClampsParticlesOutsideTheBox) {
  NeighborList nl;
  nl.Configure({0, 0, 0}, {1, 1, 1}, 0.2);
  std::vector<Vec3> pos = {{1.05, 0.5, 0.5}, {0.95, 0.5, 0.5}};
  nl.Rebuild(pos);
  ASSERT_EQ(nl.pair_count(), 1);
}

TEST(NeighborListTest, HistorySurvivesRebuild) {
  NeighborList nl;
  nl.Configure({-1, -1, -1}, {1, 1, 1}, 0.3);
  std::vector<Vec3> pos = {{0, 0, 0}, {0.2, 0, 0}, {0.4, 0, 0}};
  nl.Rebuild(pos);
  ASSERT_EQ(nl.pair_count(), 2);         // (0,1), (1,2)
  nl.sliding_spring_[1] = {0, 1e-6, 0};  // pair (1,2) touching with a loaded spring
  nl.rolling_spring_[1] = {0, 0, 2e-6};
  nl.touching_[1] = 1;
  nl.sliding_spring_[0] = {9, 9, 9};  // pair (0,1) not touching: must not carry
  // Particle 0 leaves, a new pair (0,2)? no: it goes far. Particle order unchanged.
  pos[0] = {-0.9, 0, 0};
  nl.Rebuild(pos);
  ASSERT_EQ(nl.pair_count(), 1);
  EXPECT_EQ(nl.neighbors_[0], 2);
  EXPECT_EQ(nl.touching_[0], 1);
  EXPECT_DOUBLE_EQ(nl.sliding_spring_[0].y, 1e-6);
  EXPECT_DOUBLE_EQ(nl.rolling_spring_[0].z, 2e-6);
  pos[0] = {0.0, 0, 0};
  nl.Rebuild(pos);
  ASSERT_EQ(nl.pair_count(), 2);
  EXPECT_EQ(nl.touching_[0], 0);
  EXPECT_DOUBLE_EQ(nl.sliding_spring_[0].x, 0.0);
  EXPECT_DOUBLE_EQ(nl.sliding_spring_[1].y, 1e-6);
}

}  // namespace
}  // namespace drum::engine
