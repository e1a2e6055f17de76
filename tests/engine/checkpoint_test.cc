// Checkpoints: a run stopped with a checkpoint and resumed gives exactly the
// samples and final state of the uninterrupted run (every field, bit for
// bit), from a stop on request and from a periodic checkpoint (the crash
// path); a checkpoint of another scene or a damaged file is refused and the
// run starts from the beginning with a warning.
#include "engine/checkpoint.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>

#include "convert/summary_conversion.h"
#include "engine/run_scene.h"

namespace drum::engine {
namespace {

// 150 paper grains in a 20 x 5 mm drum at 10 rpm, vibrating, with sliding
// and rolling friction on: every piece of state a checkpoint must carry.
Scene MovingBed() {
  Scene s;
  s.particle_count = 150;
  s.drum_diameter = 20e-3;
  s.drum_length = 5e-3;
  s.omega = 2 * std::numbers::pi * 10.0 / 60.0;
  s.vibration_amplitude = 0.8e-6;
  s.rolling_friction_particle = s.rolling_friction_wall = 0.05;
  s.duration = 0.2;
  s.sample_interval = 0.005;  // 500 steps: the stops below fall inside an interval
  s.settle_kinetic_per_particle = 1e-5;
  return s;
}

std::string TempDir(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() /
           ("drumsim-ckpt-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void ExpectIdentical(const RunOutcome& a, const RunOutcome& b) {
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (size_t i = 0; i < a.samples.size(); ++i) {
    const Sample &x = a.samples[i], &y = b.samples[i];
    EXPECT_EQ(x.index, y.index);
    EXPECT_EQ(x.step, y.step);
    for (auto [p, q] : {std::pair{x.time, y.time},
                        {x.kinetic_translational, y.kinetic_translational},
                        {x.kinetic_rotational, y.kinetic_rotational},
                        {x.kinetic_rigid, y.kinetic_rigid},
                        {x.potential, y.potential},
                        {x.com_x, y.com_x},
                        {x.com_y, y.com_y},
                        {x.com_z, y.com_z},
                        {x.surface_angle, y.surface_angle}}) {
      EXPECT_TRUE(SameBits(p, q)) << "sample " << i << ": " << p << " vs " << q;
    }
  }
  ASSERT_EQ(a.final_state.size(), b.final_state.size());
  for (size_t i = 0; i < a.final_state.size(); ++i) {
    EXPECT_EQ(std::memcmp(&a.final_state[i], &b.final_state[i], sizeof(ParticleState)), 0)
        << "particle " << i;
  }
  EXPECT_TRUE(SameBits(a.summary.delta_k_min, b.summary.delta_k_min));
  EXPECT_EQ(a.summary.steps, b.summary.steps);
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    opts_.bed_cache_dir = dir_ + "/beds";
    opts_.checkpoint_path = dir_ + "/run.ckpt";
    RunOptions plain;
    plain.bed_cache_dir = opts_.bed_cache_dir;
    reference_ = RunScene(MovingBed(), plain, {});
    ASSERT_TRUE(reference_.status.ok()) << reference_.status.ToString();
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string dir_;
  RunOptions opts_;
  RunOutcome reference_;
};

TEST_F(CheckpointTest, StopWithCheckpointThenResumeIsBitIdentical) {
  std::atomic<bool> cancel{false}, checkpoint{false};
  RunCallbacks stop;
  stop.cancel = &cancel;
  stop.checkpoint_and_stop = &checkpoint;
  int flushes = 0;
  stop.before_checkpoint = [&] { return ++flushes > 0; };
  int64_t last_index = -1;
  stop.on_sample = [&](const Sample& s) {
    last_index = s.index;
    if (s.index == 13) {  // a drain arrives mid-run (and mid-interval: it is honoured next step)
      checkpoint.store(true, std::memory_order_relaxed);
      cancel.store(true, std::memory_order_release);
    }
  };
  RunOutcome first = RunScene(MovingBed(), opts_, stop);
  ASSERT_EQ(first.status.code(), StatusCode::kCancelled) << first.status.ToString();
  EXPECT_TRUE(first.summary.checkpointed_at_stop);
  EXPECT_EQ(flushes, 1);
  EXPECT_EQ(last_index, 13);
  ASSERT_TRUE(std::filesystem::exists(opts_.checkpoint_path));

  int64_t first_resumed_index = -1;
  RunCallbacks watch;
  watch.on_sample = [&](const Sample& s) {
    if (first_resumed_index < 0) first_resumed_index = s.index;
  };
  RunOutcome resumed = RunScene(MovingBed(), opts_, watch);
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.ToString();
  // Sample 13 ends at step 14 * 500; the stop is honoured on the next step.
  EXPECT_EQ(resumed.summary.resumed_from_step, 14 * 500 + 1);
  EXPECT_EQ(first_resumed_index, 14)
      << "the resumed attempt emits only the samples the first did not";
  EXPECT_EQ(
      drum::SummaryToJson(drum::SummaryToProto(MovingBed(), resumed.summary))["resumed_from_step"],
      resumed.summary.resumed_from_step);
  ExpectIdentical(reference_, resumed);
}

TEST_F(CheckpointTest, PeriodicCheckpointResumesAfterACrash) {
  // A run that writes checkpoints every 256 steps and then "crashes" (we keep
  // only its file): resuming from its last checkpoint reproduces the rest.
  RunOptions periodic = opts_;
  periodic.checkpoint_interval = 1e-9;
  std::atomic<bool> cancel{false};
  RunCallbacks crash;
  crash.cancel = &cancel;
  crash.on_sample = [&](const Sample& s) {
    if (s.index == 25) cancel.store(true, std::memory_order_release);  // no checkpoint at this stop
  };
  RunOutcome first = RunScene(MovingBed(), periodic, crash);
  ASSERT_EQ(first.status.code(), StatusCode::kCancelled);
  EXPECT_FALSE(first.summary.checkpointed_at_stop);
  EXPECT_GT(first.summary.checkpoints_written, 40);
  RunOutcome resumed = RunScene(MovingBed(), opts_, {});
  ASSERT_TRUE(resumed.status.ok()) << resumed.status.ToString();
  EXPECT_GT(resumed.summary.resumed_from_step, 24 * 500);
  ExpectIdentical(reference_, resumed);
}

TEST_F(CheckpointTest, ForeignOrDamagedCheckpointStartsFromTheBeginning) {
  RunOptions periodic = opts_;
  periodic.checkpoint_interval = 1e-9;
  Scene other = MovingBed();
  other.omega *= 2;
  ASSERT_TRUE(RunScene(other, periodic, {}).status.ok());
  ASSERT_TRUE(std::filesystem::exists(opts_.checkpoint_path));

  // Another scene's checkpoint: refused, the run starts over and matches the reference.
  RunOutcome foreign = RunScene(MovingBed(), opts_, {});
  ASSERT_TRUE(foreign.status.ok()) << foreign.status.ToString();
  EXPECT_EQ(foreign.summary.resumed_from_step, 0);
  ASSERT_FALSE(foreign.summary.warnings.empty());
  EXPECT_NE(foreign.summary.warnings.back().find("belongs to another scene"), std::string::npos)
      << foreign.summary.warnings.back();
  ExpectIdentical(reference_, foreign);

  // The same scene's checkpoint with one byte flipped: the checksum refuses it.
  ASSERT_TRUE(RunScene(other, periodic, {}).status.ok());
  {
    std::fstream f(opts_.checkpoint_path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(200);
    f.put('\x5a');
  }
  StatusOr<RunCheckpoint> damaged = ReadCheckpoint(opts_.checkpoint_path, other);
  EXPECT_EQ(damaged.status().code(), StatusCode::kDataLoss) << damaged.status().ToString();
  // Truncated: refused as well.
  std::filesystem::resize_file(opts_.checkpoint_path, 100);
  StatusOr<RunCheckpoint> truncated = ReadCheckpoint(opts_.checkpoint_path, other);
  EXPECT_EQ(truncated.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(truncated.status().message().find("truncated"), std::string::npos)
      << truncated.status().message();
  RunOutcome restarted = RunScene(other, opts_, {});
  ASSERT_TRUE(restarted.status.ok());
  EXPECT_EQ(restarted.summary.resumed_from_step, 0);
}

TEST(CheckpointFormatTest, ByteReaderRefusesShortInput) {
  ByteWriter w;
  w.Put<int64_t>(7);
  w.PutVector(std::vector<double>{1, 2, 3});
  std::string bytes = w.bytes();
  bytes.resize(bytes.size() - 1);
  ByteReader r(bytes);
  int64_t v = 0;
  std::vector<double> xs;
  EXPECT_TRUE(r.Get(&v));
  EXPECT_EQ(v, 7);
  EXPECT_FALSE(r.GetVector(&xs, 10));
  EXPECT_FALSE(r.ok());
}

}  // namespace
}  // namespace drum::engine
