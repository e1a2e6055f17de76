// In-process tests of the persistent queue's consumer: WorkerPool with the real
// engine and a real RunStore in a temp file.
#include "server/exec/worker_pool.h"

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <thread>

#include "engine/scene.h"
#include "server/exec/run_hub.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server {
namespace {

using namespace std::chrono_literals;

std::string Resolved(const nlohmann::json& scene) {
  auto s = engine::SceneFromJson(scene);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return engine::SceneToJson(*s).dump();
}

class WorkerPoolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = storage::RunStore::Open(dir_.File("store.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    hub_ = std::make_unique<RunHub>(store_.get());
  }
  void TearDown() override {
    if (pool_) pool_->Drain();
    hub_->Shutdown();
  }
  void StartPool(int workers) {
    WorkerPool::Options o;
    o.workers = workers;
    o.bed_cache_dir = dir_.File("beds");
    o.idle_poll_seconds = 0.05;
    pool_ = std::make_unique<WorkerPool>(store_.get(), hub_.get(), o);
    pool_->Start();
  }
  std::string Queue(const nlohmann::json& scene) {
    auto r = store_->CreateRun(Resolved(scene), "", "", -1, nullptr);
    EXPECT_TRUE(r.ok());
    if (pool_) pool_->Notify();
    return r->id;
  }
  storage::RunRecord WaitState(const std::string& id, storage::RunState state,
                               std::chrono::milliseconds timeout = 20s) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    storage::RunRecord last;
    while (std::chrono::steady_clock::now() < end) {
      auto r = store_->GetRun(id);
      if (r.ok()) {
        last = *r;
        if (last.state == state) break;
      }
      std::this_thread::sleep_for(5ms);
    }
    return last;
  }

  server_test::TempDir dir_;
  std::unique_ptr<storage::RunStore> store_;
  std::unique_ptr<RunHub> hub_;
  std::unique_ptr<WorkerPool> pool_;
};

TEST_F(WorkerPoolTest, RunsTheQueueOldestFirstAndStoresEverySample) {
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) ids.push_back(Queue(server_test::TinyScene(0.1, 0.001)));
  StartPool(1);
  double previous_start = 0;
  for (const auto& id : ids) {
    storage::RunRecord r = WaitState(id, storage::RunState::kSucceeded);
    ASSERT_EQ(r.state, storage::RunState::kSucceeded) << r.failure_reason;
    EXPECT_GE(r.started_at, previous_start) << "FIFO";
    previous_start = r.started_at;
    EXPECT_EQ(store_->SampleCount(id), 100);
    EXPECT_NE(r.summary_json.find("particle_steps_per_second"), std::string::npos);
  }
}

// A cancel stops the engine within a bounded amount of work: at most 1000
// samples (1% of the run's 100000) are stored after it, counted in samples so a
// loaded machine slows the engine and the stop alike; the 60 s deadline only
// catches a stop that never arrives.
TEST_F(WorkerPoolTest, CancelStopsTheEngineWithinAThousandSamples) {
  StartPool(1);
  const std::string id = Queue(server_test::TinyScene(1000, 0.01));
  ASSERT_EQ(WaitState(id, storage::RunState::kRunning).state, storage::RunState::kRunning);
  const auto persisted_by = std::chrono::steady_clock::now() + 20s;
  while (store_->SampleCount(id) == 0 && std::chrono::steady_clock::now() < persisted_by) {
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_TRUE(store_->RequestCancel(id).ok());
  const int64_t at_cancel = store_->SampleCount(id);
  EXPECT_GT(at_cancel, 0) << "the engine was running";
  EXPECT_TRUE(pool_->Cancel(id));
  storage::RunRecord r = WaitState(id, storage::RunState::kCancelled, 60s);
  EXPECT_EQ(r.state, storage::RunState::kCancelled);
  EXPECT_LE(store_->SampleCount(id) - at_cancel, 1000);
  EXPECT_FALSE(pool_->Cancel(id)) << "no longer running";
}

TEST_F(WorkerPoolTest, DrainStopsEnginesAndRequeuesTheirRuns) {
  StartPool(2);
  const std::string a = Queue(server_test::TinyScene(1000, 0.01));
  const std::string b = Queue(server_test::TinyScene(1000, 0.01));
  ASSERT_EQ(WaitState(a, storage::RunState::kRunning).state, storage::RunState::kRunning);
  ASSERT_EQ(WaitState(b, storage::RunState::kRunning).state, storage::RunState::kRunning);
  // A batch or two is persisted (waited for, not slept: worker processes
  // start slowly on a loaded machine).
  const auto persisted_by = std::chrono::steady_clock::now() + 20s;
  while ((store_->SampleCount(a) == 0 || store_->SampleCount(b) == 0) &&
         std::chrono::steady_clock::now() < persisted_by) {
    std::this_thread::sleep_for(10ms);
  }
  const auto start = std::chrono::steady_clock::now();
  pool_->Drain();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1.0);
  EXPECT_EQ(pool_->ActiveCount(), 0);
  // Back in the queue, ahead of newer work, without an interruption counted.
  EXPECT_EQ(store_->GetRun(a)->state, storage::RunState::kQueued);
  EXPECT_EQ(store_->GetRun(b)->state, storage::RunState::kQueued);
  EXPECT_EQ(store_->GetRun(a)->interruptions, 0);
  EXPECT_GT(store_->SampleCount(a), 0);
  auto requeued = store_->RequeueInterrupted();
  ASSERT_TRUE(requeued.ok());
  EXPECT_TRUE(requeued->requeued.empty());
}

// A restarted run must reproduce the samples its earlier attempt stored; when
// it does not (here: samples planted as if another build had written them),
// the stored series is replaced from the first difference on, and the run's
// summary says so, so the store never mixes two trajectories.
TEST_F(WorkerPoolTest, RestartThatDoesNotReproduceStoredSamplesReplacesThem) {
  const std::string id = Queue(server_test::TinyScene(0.1, 0.01));  // 10 samples
  auto claimed = store_->ClaimNextQueued("old-daemon");
  ASSERT_TRUE(claimed.ok() && claimed->has_value());
  std::vector<engine::Sample> planted(4);
  for (int k = 0; k < 4; ++k) {
    planted[k].index = k;
    planted[k].step = (k + 1) * 1000;
    planted[k].time = (k + 1) * 0.01;
    planted[k].kinetic_translational = 123.0;  // not what this engine computes
  }
  ASSERT_TRUE(store_->AppendSamples(id, planted).ok());
  ASSERT_TRUE(store_->RequeueInterrupted().ok());
  StartPool(1);
  storage::RunRecord done = WaitState(id, storage::RunState::kSucceeded);
  ASSERT_EQ(done.state, storage::RunState::kSucceeded);
  EXPECT_EQ(done.attempts, 2);
  auto samples = store_->ReadSamples(id, 0, 0);
  ASSERT_TRUE(samples.ok());
  ASSERT_EQ(samples->size(), 10u);
  for (const auto& s : *samples) EXPECT_NE(s.kinetic_translational, 123.0) << s.index;
  EXPECT_NE(done.summary_json.find("differs from the one stored by its earlier attempt"),
            std::string::npos)
      << done.summary_json;
}

TEST_F(WorkerPoolTest, FailingRunDoesNotStallTheQueue) {
  nlohmann::json bad = server_test::TinyScene(0.5, 0.001);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  const std::string failing = Queue(bad);
  const std::string good = Queue(server_test::TinyScene(0.1, 0.001));
  StartPool(1);
  storage::RunRecord f = WaitState(failing, storage::RunState::kFailed);
  EXPECT_EQ(f.state, storage::RunState::kFailed);
  EXPECT_NE(f.failure_reason.find("DIVERGED"), std::string::npos) << f.failure_reason;
  EXPECT_EQ(WaitState(good, storage::RunState::kSucceeded).state, storage::RunState::kSucceeded);
}

}  // namespace
}  // namespace drum::server
