// One run on several threads (engine/step_threads.h): the same scene with 1, 2
// and 3 threads gives the same samples and the same final state, bit for bit,
// on a bed with thousands of contacts (a settled 600-grain bed in a rotating,
// vibrating drum with sliding and rolling friction), and the team splits a
// range into the documented contiguous shares.
#include <gtest/gtest.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "engine/run_driver.h"
#include "engine/step_threads.h"

namespace drum::engine {
namespace {

TEST(StepThreadsTest, SharesCoverTheRangeOnceInOrder) {
  for (int threads : {1, 2, 3, 5}) {
    StepThreads team(threads);
    for (int64_t n : {0, 1, 7, 1000}) {
      std::vector<std::atomic<int>> hits(static_cast<size_t>(n));
      std::vector<int64_t> first(threads, -1);
      team.For(n, [&](int64_t begin, int64_t end, int share) {
        EXPECT_EQ(begin, team.ShareBegin(n, share));
        EXPECT_EQ(end, team.ShareBegin(n, share + 1));
        first[share] = begin;
        for (int64_t i = begin; i < end; ++i) hits[i].fetch_add(1);
      });
      for (int64_t i = 0; i < n; ++i) EXPECT_EQ(hits[i].load(), 1) << threads << " " << i;
    }
    // Below serial_below the caller takes the whole range.
    int64_t whole = -1;
    team.For(
        10,
        [&](int64_t begin, int64_t end, int share) {
          if (share == 0) whole = end - begin;
        },
        100);
    EXPECT_EQ(whole, 10);
  }
}

Scene ThreadedScene() {
  Scene s = PaperScene();
  s.particle_count = 600;
  s.drum_diameter *= 0.5;
  s.drum_length *= 0.6;
  s.omega = 10 * 2 * 3.141592653589793 / 60;  // 10 rpm
  s.duration = 0.02;                          // 2000 steps at dt = 1e-5 s
  s.sample_interval = 0.002;
  return s;
}

RunOutcome RunWithThreads(const Scene& scene, int threads) {
  RunOptions options;
  options.threads = threads;
  // One settled bed for all three runs (settling runs on one thread anyway).
  options.bed_cache_dir = (std::filesystem::temp_directory_path() /
                           ("drumsim-threads-test-" +
                            std::to_string(::testing::UnitTest::GetInstance()->random_seed())))
                              .string();
  return RunScene(scene, options, {});
}

void ExpectTheSameBitsForOneTwoThreeAndEightThreads(Precision precision) {
  Scene scene = ThreadedScene();
  scene.precision = precision;
  const RunOutcome one = RunWithThreads(scene, 1);
  ASSERT_TRUE(one.status.ok()) << one.status.ToString();
  ASSERT_EQ(one.samples.size(), 10u);
  // 8: shares of about 75 grains, so many contacts cross a share boundary (the
  // scatter's terms from earlier shares).
  for (int threads : {2, 3, 8}) {
    const RunOutcome many = RunWithThreads(scene, threads);
    ASSERT_TRUE(many.status.ok()) << many.status.ToString();
    ASSERT_EQ(many.samples.size(), one.samples.size());
    for (size_t k = 0; k < one.samples.size(); ++k) {
      const Sample &a = one.samples[k], &b = many.samples[k];
      EXPECT_EQ(std::memcmp(&a.kinetic_translational, &b.kinetic_translational, sizeof(double)), 0)
          << threads << " threads, sample " << k;
      EXPECT_EQ(a.kinetic_rotational, b.kinetic_rotational);
      EXPECT_EQ(a.potential, b.potential);
      EXPECT_EQ(a.elastic_energy, b.elastic_energy);
      EXPECT_EQ(a.contacts_per_particle, b.contacts_per_particle);
    }
    ASSERT_EQ(many.final_state.size(), one.final_state.size());
    EXPECT_EQ(std::memcmp(many.final_state.data(), one.final_state.data(),
                          one.final_state.size() * sizeof(ParticleState)),
              0)
        << threads << " threads: the final state differs";
  }
  // The run had contacts to share out: a dense bed.
  EXPECT_GT(one.samples.back().contacts_per_particle, 3.0);
}

TEST(ThreadsTest, OneTwoThreeAndEightThreadsGiveTheSameBits) {
  ExpectTheSameBitsForOneTwoThreeAndEightThreads(Precision::kDouble);
}

// The float law runs in the same fixed blocks, so mixed precision keeps the promise.
TEST(ThreadsTest, MixedPrecisionGivesTheSameBitsForAnyThreadCount) {
  ExpectTheSameBitsForOneTwoThreeAndEightThreads(Precision::kMixed);
}

}  // namespace
}  // namespace drum::engine
