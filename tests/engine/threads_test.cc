// One run on several threads (engine/step_threads.h): the same scene with 1, 2,
// 3 and 8 threads gives the same samples and the same final state, bit for
// bit, on a bed with thousands of contacts (a settled 600-grain bed in a
// rotating, vibrating drum with sliding and rolling friction), also while busy
// competing processes hold the cores (helpers descheduled mid-step, their
// shares taken over by the caller); and the team splits a range into the
// documented contiguous shares, each run exactly once.
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "engine/run_scene.h"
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

RunOutcome RunWithThreads(const Scene& scene, int threads, int backoff_period = 0,
                          int64_t chunked_contacts = 0) {
  RunOptions options;
  options.threads = threads;
  options.team_backoff_period = backoff_period;
  options.team_chunked_contacts = chunked_contacts;
  // One settled bed for all three runs (settling runs on one thread anyway).
  options.bed_cache_dir = (std::filesystem::temp_directory_path() /
                           ("drumsim-threads-test-" +
                            std::to_string(::testing::UnitTest::GetInstance()->random_seed())))
                              .string();
  return RunScene(scene, options, {});
}

// `processes` children that each spin on a core until the object dies (killed
// and reaped then; alarm() bounds them should the test binary be killed first).
class BusyProcesses {
 public:
  explicit BusyProcesses(int processes) {
    for (int k = 0; k < processes; ++k) {
      const pid_t pid = fork();
      if (pid == 0) {
        alarm(600);
        volatile double x = 1.0;
        while (true) x = x * 1.0000001 + 1e-9;
      }
      if (pid > 0) pids_.push_back(pid);
    }
  }
  ~BusyProcesses() {
    for (pid_t pid : pids_) kill(pid, SIGKILL);
    for (pid_t pid : pids_) waitpid(pid, nullptr, 0);
  }
  size_t size() const { return pids_.size(); }

 private:
  std::vector<pid_t> pids_;
};

void ExpectSameBits(const RunOutcome& one, const RunOutcome& many, const std::string& what) {
  ASSERT_TRUE(many.status.ok()) << what << ": " << many.status.ToString();
  ASSERT_EQ(many.samples.size(), one.samples.size()) << what;
  for (size_t k = 0; k < one.samples.size(); ++k) {
    const Sample &a = one.samples[k], &b = many.samples[k];
    EXPECT_EQ(std::memcmp(&a.kinetic_translational, &b.kinetic_translational, sizeof(double)), 0)
        << what << ", sample " << k;
    EXPECT_EQ(a.kinetic_rotational, b.kinetic_rotational) << what;
    EXPECT_EQ(a.potential, b.potential) << what;
    EXPECT_EQ(a.elastic_energy, b.elastic_energy) << what;
    EXPECT_EQ(a.contacts_per_particle, b.contacts_per_particle) << what;
  }
  ASSERT_EQ(many.final_state.size(), one.final_state.size()) << what;
  EXPECT_EQ(std::memcmp(many.final_state.data(), one.final_state.data(),
                        one.final_state.size() * sizeof(ParticleState)),
            0)
      << what << ": the final state differs";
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
    ExpectSameBits(one, RunWithThreads(scene, threads), std::to_string(threads) + " threads");
    // The chunked pair pass (from 32768 contacts by default) on this bed too.
    ExpectSameBits(one, RunWithThreads(scene, threads, 0, /*chunked_contacts=*/1),
                   std::to_string(threads) + " threads, the chunked pair pass");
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

// Above kParallelParticlesMin (2048) the per-particle stages (the drift, the
// rebuild's checks and wall lists) run in the pair stage's particle shares
// too: a bed large enough for that, on 1, 2 and 3 threads, also backing off.
TEST(ThreadsTest, ABedAboveTheParallelThresholdGivesTheSameBits) {
  Scene scene = ThreadedScene();
  scene.particle_count = 2200;
  scene.drum_diameter = PaperScene().drum_diameter * 0.8;
  scene.duration = 0.004;  // 400 steps
  scene.sample_interval = 0.001;
  const RunOutcome one = RunWithThreads(scene, 1);
  ASSERT_TRUE(one.status.ok()) << one.status.ToString();
  for (int threads : {2, 3}) {
    ExpectSameBits(one, RunWithThreads(scene, threads), std::to_string(threads) + " threads");
  }
  ExpectSameBits(one, RunWithThreads(scene, 2, /*backoff_period=*/11), "2 threads backing off");
  ExpectSameBits(one, RunWithThreads(scene, 2, 0, /*chunked_contacts=*/1),
                 "2 threads, the chunked pair pass");
}

// A team that backs off (as after a stall) runs its loops alone, some stages
// by their one-thread paths, while the other shares' buffers hold the last
// team loop's data: every few loops here, so that the switch falls on every
// stage of the step (periods prime to the loops per step).
TEST(ThreadsTest, ATeamThatBacksOffAgainAndAgainGivesTheBitsOfOne) {
  Scene scene = ThreadedScene();
  const RunOutcome one = RunWithThreads(scene, 1);
  ASSERT_TRUE(one.status.ok()) << one.status.ToString();
  for (int period : {7, 23}) {
    for (int threads : {2, 3}) {
      ExpectSameBits(one, RunWithThreads(scene, threads, period),
                     std::to_string(threads) + " threads backing off every " +
                         std::to_string(period) + " loops");
    }
  }
}

// A team under contention: this process and a busy competing process on one
// CPU, so the scheduler deschedules the caller and the helpers in the middle
// of a step again and again (a helper late for its share, the caller taking it
// over or waiting asleep for a share in progress). The bits are those of one
// thread without contention; nothing here is timed.
TEST(ThreadsTest, TwoAndThreeThreadsWithACompetingBusyProcessGiveTheBitsOfOne) {
  Scene scene = ThreadedScene();
  scene.duration = 0.01;  // 1000 steps: the contended runs are slow
  const RunOutcome one = RunWithThreads(scene, 1);
  ASSERT_TRUE(one.status.ok()) << one.status.ToString();
  cpu_set_t saved;
  ASSERT_EQ(sched_getaffinity(0, sizeof saved, &saved), 0);
  int first = 0;
  while (first < CPU_SETSIZE && !CPU_ISSET(first, &saved)) ++first;
  ASSERT_LT(first, CPU_SETSIZE);
  cpu_set_t one_cpu;
  CPU_ZERO(&one_cpu);
  CPU_SET(first, &one_cpu);
  ASSERT_EQ(sched_setaffinity(0, sizeof one_cpu, &one_cpu), 0);  // the children inherit it
  {
    BusyProcesses busy(1);
    ASSERT_EQ(busy.size(), 1u);
    for (int threads : {2, 3}) {
      ExpectSameBits(one, RunWithThreads(scene, threads),
                     std::to_string(threads) + " threads beside a busy process on one CPU");
    }
  }
  ASSERT_EQ(sched_setaffinity(0, sizeof saved, &saved), 0);
}

// Every share of every loop runs exactly once while helpers are descheduled
// (a busy process on the same CPU), however the shares are claimed.
TEST(StepThreadsTest, EveryShareRunsOnceUnderContention) {
  cpu_set_t saved;
  ASSERT_EQ(sched_getaffinity(0, sizeof saved, &saved), 0);
  int first = 0;
  while (first < CPU_SETSIZE && !CPU_ISSET(first, &saved)) ++first;
  cpu_set_t one_cpu;
  CPU_ZERO(&one_cpu);
  CPU_SET(first, &one_cpu);
  ASSERT_EQ(sched_setaffinity(0, sizeof one_cpu, &one_cpu), 0);
  {
    BusyProcesses busy(1);
    for (int threads : {2, 4}) {
      StepThreads team(threads);
      std::vector<std::atomic<int>> runs(static_cast<size_t>(threads));
      constexpr int kLoops = 3000;
      for (int loop = 0; loop < kLoops; ++loop) {
        team.For(threads * 100, [&](int64_t begin, int64_t end, int share) {
          EXPECT_EQ(begin, team.ShareBegin(threads * 100, share));
          EXPECT_EQ(end, team.ShareBegin(threads * 100, share + 1));
          runs[share].fetch_add(1, std::memory_order_relaxed);
        });
      }
      for (int s = 0; s < threads; ++s) EXPECT_EQ(runs[s].load(), kLoops) << threads << " " << s;
      std::printf("%d threads: the caller took over %lld of %d shares\n", threads,
                  static_cast<long long>(team.shares_taken_over()), kLoops * threads);
    }
  }
  ASSERT_EQ(sched_setaffinity(0, sizeof saved, &saved), 0);
}

}  // namespace
}  // namespace drum::engine
