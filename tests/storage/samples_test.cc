#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "engine/sample.h"
#include "storage/database.h"
#include "storage/run_store.h"
#include "storage/transaction.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using drum::engine::Sample;
using testing::TempDir;

Sample MakeSample(int64_t index, double scale = 1.0) {
  Sample s;
  s.index = index;
  s.time = 0.005 * static_cast<double>(index + 1);
  s.step = 500 * (index + 1);
  s.kinetic_translational = scale * 1e-6 * static_cast<double>(index);
  s.kinetic_rotational = scale * 2e-7;
  s.kinetic_rigid = scale * 1.34e-6;
  s.potential = -4.2e-3;
  s.com_x = 1e-4;
  s.com_y = -2e-3;
  s.com_z = 3e-3;
  s.surface_angle = 35.0 + 0.01 * static_cast<double>(index);
  s.elastic_energy = scale * 3e-9;
  s.contacts_per_particle = 4.5;
  s.wall_contacts_per_particle = 0.25;
  return s;
}

std::vector<Sample> Batch(int64_t first, int64_t count, double scale = 1.0) {
  std::vector<Sample> batch;
  for (int64_t i = first; i < first + count; ++i) batch.push_back(MakeSample(i, scale));
  return batch;
}

void ExpectSameSample(const Sample& a, const Sample& b) {
  EXPECT_EQ(a.index, b.index);
  EXPECT_EQ(a.time, b.time);
  EXPECT_EQ(a.step, b.step);
  EXPECT_EQ(a.kinetic_translational, b.kinetic_translational);
  EXPECT_EQ(a.kinetic_rotational, b.kinetic_rotational);
  EXPECT_EQ(a.kinetic_rigid, b.kinetic_rigid);
  EXPECT_EQ(a.potential, b.potential);
  EXPECT_EQ(a.com_x, b.com_x);
  EXPECT_EQ(a.com_y, b.com_y);
  EXPECT_EQ(a.com_z, b.com_z);
  EXPECT_EQ(a.surface_angle, b.surface_angle);
  EXPECT_TRUE(drum::engine::SameSample(a, b));  // every field of the table
}

class SamplesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(dir_.ok());
    StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir_.File("samples.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    StatusOr<RunRecord> run = store_->CreateRun("{}", "", "", -1, nullptr);
    ASSERT_TRUE(run.ok());
    run_id_ = run->id;
  }

  TempDir dir_;
  std::unique_ptr<RunStore> store_;
  std::string run_id_;
};

TEST_F(SamplesTest, AppendAndReadRanges) {
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(0, 10)).ok());
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(10, 10)).ok());
  EXPECT_EQ(store_->SampleCount(run_id_), 20);

  StatusOr<std::vector<Sample>> all = store_->ReadSamples(run_id_, 0, 0);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 20u);
  for (int i = 0; i < 20; ++i) ExpectSameSample((*all)[i], MakeSample(i));

  StatusOr<std::vector<Sample>> middle = store_->ReadSamples(run_id_, 5, 7);
  ASSERT_TRUE(middle.ok());
  ASSERT_EQ(middle->size(), 7u);
  EXPECT_EQ(middle->front().index, 5);
  EXPECT_EQ(middle->back().index, 11);

  StatusOr<std::vector<Sample>> tail = store_->ReadSamples(run_id_, 15, 100);
  ASSERT_TRUE(tail.ok());
  EXPECT_EQ(tail->size(), 5u);
  StatusOr<std::vector<Sample>> past = store_->ReadSamples(run_id_, 20, 100);
  ASSERT_TRUE(past.ok());
  EXPECT_TRUE(past->empty());
}

TEST_F(SamplesTest, DuplicatesAreIgnoredKeepingTheFirst) {
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(0, 10)).ok());
  // A requeued run re-produces indices 0..14: 0..9 ignored, 10..14 added.
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(0, 15, /*scale=*/2.0)).ok());
  EXPECT_EQ(store_->SampleCount(run_id_), 15);
  StatusOr<std::vector<Sample>> all = store_->ReadSamples(run_id_, 0, 0);
  ASSERT_TRUE(all.ok());
  ExpectSameSample((*all)[3], MakeSample(3));
  ExpectSameSample((*all)[12], MakeSample(12, 2.0));
  // Duplicates within one batch too.
  std::vector<Sample> twice = {MakeSample(20), MakeSample(20, 3.0)};
  ASSERT_TRUE(store_->AppendSamples(run_id_, twice).ok());
  EXPECT_EQ(store_->SampleCount(run_id_), 16);
}

TEST_F(SamplesTest, UnknownRunAndEmptyBatch) {
  EXPECT_EQ(store_->AppendSamples("run-ffffffffffff", Batch(0, 3)).code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->ReadSamples("run-ffffffffffff", 0, 0).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(store_->SampleCount("run-ffffffffffff"), 0);
  EXPECT_TRUE(store_->AppendSamples(run_id_, {}).ok());
  StatusOr<std::vector<Sample>> none = store_->ReadSamples(run_id_, 0, 0);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
}

TEST_F(SamplesTest, NanSurvivesTheRoundTrip) {
  Sample s = MakeSample(0);
  s.kinetic_translational = std::numeric_limits<double>::quiet_NaN();
  s.surface_angle = std::numeric_limits<double>::infinity();
  ASSERT_TRUE(store_->AppendSamples(run_id_, {s}).ok());
  StatusOr<std::vector<Sample>> got = store_->ReadSamples(run_id_, 0, 0);
  ASSERT_TRUE(got.ok());
  ASSERT_EQ(got->size(), 1u);
  EXPECT_TRUE(std::isnan((*got)[0].kinetic_translational));
  EXPECT_EQ((*got)[0].surface_angle, std::numeric_limits<double>::infinity());
  EXPECT_EQ((*got)[0].potential, s.potential);
}

TEST_F(SamplesTest, SamplesOfRunsAreSeparate) {
  StatusOr<RunRecord> other = store_->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(other.ok());
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(0, 4)).ok());
  ASSERT_TRUE(store_->AppendSamples(other->id, Batch(0, 2)).ok());
  EXPECT_EQ(store_->SampleCount(run_id_), 4);
  EXPECT_EQ(store_->SampleCount(other->id), 2);
}

// Readers see whole batches only, keep up while the writer writes, and never fail.
TEST_F(SamplesTest, ConcurrentReaderSeesOnlyWholeBatches) {
  constexpr int kBatch = 50;
  constexpr int kBatches = 200;
  std::atomic<bool> done{false};
  std::atomic<int> reads{0};
  std::atomic<int> bad{0};
  std::vector<std::thread> readers;
  for (int r = 0; r < 3; ++r) {
    readers.emplace_back([&] {
      int64_t last = 0;
      while (!done.load()) {
        int64_t n = store_->SampleCount(run_id_);
        StatusOr<std::vector<Sample>> tail = store_->ReadSamples(run_id_, 0, 0);
        if (n < last || n % kBatch != 0 || !tail.ok() ||
            static_cast<int64_t>(tail->size()) % kBatch != 0 ||
            static_cast<int64_t>(tail->size()) < n) {
          ++bad;
        }
        StatusOr<RunRecord> run = store_->GetRun(run_id_);
        if (!run.ok()) ++bad;
        last = n;
        ++reads;
      }
    });
  }
  for (int b = 0; b < kBatches; ++b) {
    ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(int64_t{b} * kBatch, kBatch)).ok());
  }
  done = true;
  for (std::thread& t : readers) t.join();
  EXPECT_EQ(bad.load(), 0);
  EXPECT_GT(reads.load(), 3);
  EXPECT_EQ(store_->SampleCount(run_id_), kBatch * kBatches);
}

// A write transaction held open by another connection (here: another process's
// writer, simulated) does not delay readers; WAL gives them the last commit.
TEST_F(SamplesTest, ReadsDoNotWaitForAnOpenWrite) {
  ASSERT_TRUE(store_->AppendSamples(run_id_, Batch(0, 5)).ok());
  StatusOr<Database> other = Database::Open(dir_.File("samples.db"));
  ASSERT_TRUE(other.ok());
  Transaction txn(*other);
  ASSERT_TRUE(txn.Begin().ok());
  ASSERT_TRUE(other->Execute("UPDATE runs SET worker = 'uncommitted'").ok());
  auto start = std::chrono::steady_clock::now();
  StatusOr<RunRecord> run = store_->GetRun(run_id_);
  int64_t count = store_->SampleCount(run_id_);
  double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->worker, "");  // uncommitted change invisible
  EXPECT_EQ(count, 5);
  // A read that waited for the writer's lock would fail with SQLITE_BUSY after the
  // 5 s busy timeout (the write stays open until the rollback below); the read
  // returned the last commit instead, well inside that timeout.
  EXPECT_LT(seconds, 4.0);
  ASSERT_TRUE(txn.Rollback().ok());
}

}  // namespace
}  // namespace drum::storage
