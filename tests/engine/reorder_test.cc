// numerics.reorder_interval: the particles renumbered in cell order at rebuilds. The renumbering
// must change nothing but the order of the sums: the Verlet list's history follows its pairs (with
// the sliding spring negated when a pair's ends swap), State() keeps the caller's order, a run with
// reordering follows the run without it to round-off, and a checkpoint taken after a reordering
// resumes bit for bit.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <numbers>

#include "engine/neighbor_list.h"
#include "engine/run_scene.h"
#include "engine/simulation.h"

namespace drum::engine {
namespace {

TEST(NeighborListPermuteTest, HistoryFollowsItsPairsAndSwappedPairsNegateTheSlidingSpring) {
  // Four grains in a row 0.9 mm apart (d = 1 mm): pairs (0,1), (1,2), (2,3).
  std::vector<Vec3> pos = {{0, 0, 0}, {0.9e-3, 0, 0}, {1.8e-3, 0, 0}, {2.7e-3, 0, 0}};
  NeighborList list;
  list.Configure({-0.01, -0.01, -0.01}, {0.01, 0.01, 0.01}, 1.1e-3);
  list.Rebuild(pos);
  ASSERT_EQ(list.pair_count(), 3);
  std::map<std::pair<int, int>, double> tag;  // pair -> sliding spring x (its identity)
  for (int64_t k = 0; k < list.pair_count(); ++k) {
    const int i = list.owner_[k], j = list.neighbors_[k];
    list.sliding_spring_[k] = {1e-6 * (10 * i + j), 0, 0};
    list.rolling_spring_[k] = {0, 1e-6 * (10 * i + j), 0};
    list.touching_[k] = 1;
    tag[{i, j}] = 1e-6 * (10 * i + j);
  }
  const std::vector<int32_t> new_index = {3, 1, 0, 2};  // reverses (0,1), keeps (2,3) order
  list.Permute(new_index);
  std::vector<Vec3> moved(4);
  for (int p = 0; p < 4; ++p) moved[new_index[p]] = pos[p];
  list.Rebuild(moved);  // the history must survive the rebuild in the new numbering
  ASSERT_EQ(list.pair_count(), 3);
  for (const auto& [pair, value] : tag) {
    int a = new_index[pair.first], b = new_index[pair.second];
    const double sign = a < b ? 1.0 : -1.0;
    if (a > b) std::swap(a, b);
    bool found = false;
    for (int64_t k = 0; k < list.pair_count(); ++k) {
      if (list.owner_[k] != a || list.neighbors_[k] != b) continue;
      found = true;
      EXPECT_EQ(list.sliding_spring_[k].x, sign * value) << a << "," << b;
      EXPECT_EQ(list.rolling_spring_[k].y, value) << a << "," << b;
      EXPECT_EQ(list.touching_[k], 1);
    }
    EXPECT_TRUE(found) << a << "," << b;
  }
}

// A 600-grain bed with friction and rolling friction at 10 rpm, A = 1 um.
Scene FlowingBed() {
  Scene s = PaperScene();
  s.particle_count = 600;
  s.drum_diameter *= 0.5;
  s.drum_length *= 0.6;
  s.omega = 10 * 2 * std::numbers::pi / 60;
  s.vibration_amplitude = 1e-6;
  s.duration = 0.05;  // 5000 steps, about 20 rebuilds
  s.sample_interval = 0.005;
  return s;
}

RunOutcome RunWithReorder(Scene s, double interval) {
  s.reorder_interval = interval;
  RunOptions options;
  options.bed_cache_dir = (std::filesystem::temp_directory_path() /
                           ("drumsim-reorder-test-" +
                            std::to_string(::testing::UnitTest::GetInstance()->random_seed())))
                              .string();
  return RunScene(s, options, {});
}

// Renumbering at every rebuild follows the unrenumbered run to round-off (a
// wrong spring sign or a lost history would kick the bed by far more): every
// sample's K within 1e-6 of it, every grain (in the caller's order) within
// 1e-9 d, and the bits do differ (the sums ran in another order).
TEST(ReorderTest, RenumberedRunFollowsTheRunWithoutItToRoundOff) {
  const Scene s = FlowingBed();
  const RunOutcome plain = RunWithReorder(s, 0);
  const RunOutcome sorted = RunWithReorder(s, 1);
  ASSERT_TRUE(plain.status.ok() && sorted.status.ok());
  ASSERT_EQ(plain.samples.size(), sorted.samples.size());
  for (size_t k = 0; k < plain.samples.size(); ++k) {
    const double a = plain.samples[k].kinetic_translational;
    const double b = sorted.samples[k].kinetic_translational;
    EXPECT_NEAR(b, a, 1e-6 * a) << "sample " << k;
    EXPECT_EQ(plain.samples[k].contacts_per_particle, sorted.samples[k].contacts_per_particle);
  }
  ASSERT_EQ(plain.final_state.size(), sorted.final_state.size());
  double worst = 0;
  for (size_t i = 0; i < plain.final_state.size(); ++i)
    worst = std::max(worst, Norm(plain.final_state[i].position - sorted.final_state[i].position));
  EXPECT_LT(worst, 1e-9 * s.particle_diameter);
  EXPECT_NE(std::memcmp(plain.final_state.data(), sorted.final_state.data(),
                        plain.final_state.size() * sizeof(ParticleState)),
            0)
      << "no reordering happened";
}

// A checkpoint taken after reorderings resumes bit for bit (the slot order and
// the step of the last reordering are part of the state).
TEST(ReorderTest, CheckpointAfterAReorderingResumesBitForBit) {
  const RunOutcome bed = RunWithReorder(FlowingBed(), 0);
  ASSERT_TRUE(bed.status.ok());
  Scene s = FlowingBed();
  s.reorder_interval = 200;
  Simulation a(s);
  a.SetState(bed.final_state);
  for (int k = 0; k < 3000; ++k) ASSERT_TRUE(a.Step().ok());
  ASSERT_GT(a.reorders(), 0);
  Simulation b(s);
  ASSERT_TRUE(b.LoadState(a.SaveState(), s.ParticleCount()).ok());
  for (int k = 0; k < 3000; ++k) {
    ASSERT_TRUE(a.Step().ok());
    ASSERT_TRUE(b.Step().ok());
  }
  const auto sa = a.State(), sb = b.State();
  EXPECT_EQ(std::memcmp(sa.data(), sb.data(), sa.size() * sizeof(ParticleState)), 0);
  EXPECT_GT(b.reorders(), 0);  // the resumed run went on reordering
}

}  // namespace
}  // namespace drum::engine
