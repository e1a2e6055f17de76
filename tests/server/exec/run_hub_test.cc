// In-process tests of the live fan-out (RunHub + WatchSession) against a real
// RunStore in a temp file, with fake transports that play slow or fast clients.
#include "server/exec/run_hub.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <future>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server {
namespace {

using namespace std::chrono_literals;

// A transport that records what it is sent and completes each write after
// `delay` on its own "client" thread, then reports OnDone after the finish.
class FakeSession final : public WatchSession {
 public:
  FakeSession(RunHub* hub, Options options, std::chrono::microseconds delay)
      : WatchSession(hub, std::move(options)), delay_(delay) {
    client_ = std::thread([this] { ClientLoop(); });
  }
  ~FakeSession() override { Close(); }

  static std::shared_ptr<FakeSession> Open(RunHub* hub, const std::string& run_id, int64_t from,
                                           size_t buffer = 256,
                                           std::chrono::microseconds delay = 0us,
                                           bool stored_only = false) {
    Options o;
    o.run_id = run_id;
    o.from_index = from;
    o.buffer_capacity = buffer;
    o.stored_only = stored_only;
    auto s = std::make_shared<FakeSession>(hub, o, delay);
    s->Start();
    return s;
  }

  bool WaitFinished(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(m_);
    return cv_.wait_for(lock, timeout, [this] { return done_; });
  }
  // Waits until at least n samples arrived.
  bool WaitSamples(size_t n, std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(m_);
    return cv_.wait_for(lock, timeout, [&] { return samples_.size() >= n || done_; }) &&
           samples_.size() >= n;
  }
  void Close() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_ = true;
    }
    cv_.notify_all();
    if (!client_.joinable()) return;
    if (client_.get_id() == std::this_thread::get_id()) {
      client_.detach();  // the last owner was the client thread itself
    } else {
      client_.join();
    }
  }
  void Cancel() { OnCancelled(); }
  // While held, the client completes no write: a watcher that stops reading.
  void Hold() {
    std::lock_guard<std::mutex> lock(m_);
    held_ = true;
  }
  void Release() {
    {
      std::lock_guard<std::mutex> lock(m_);
      held_ = false;
    }
    cv_.notify_all();
  }

  std::vector<drum::v1::Sample> samples() const {
    std::lock_guard<std::mutex> lock(m_);
    return samples_;
  }
  std::optional<drum::v1::Run> final_run() const {
    std::lock_guard<std::mutex> lock(m_);
    return final_run_;
  }
  grpc::Status status() const {
    std::lock_guard<std::mutex> lock(m_);
    return status_;
  }
  int progress_count() const {
    std::lock_guard<std::mutex> lock(m_);
    return progress_;
  }

 protected:
  void DoWrite(const drum::v1::WatchRunResponse& message) override {
    {
      std::lock_guard<std::mutex> lock(m_);
      EXPECT_FALSE(pending_write_) << "two writes in flight";
      EXPECT_FALSE(finished_) << "write after finish";
      if (message.has_sample()) samples_.push_back(message.sample());
      if (message.has_progress()) ++progress_;
      if (message.has_run()) final_run_ = message.run();
      pending_write_ = true;
    }
    cv_.notify_all();
  }
  void DoFinish(const grpc::Status& status) override {
    {
      std::lock_guard<std::mutex> lock(m_);
      EXPECT_FALSE(finished_) << "finished twice";
      EXPECT_FALSE(pending_write_) << "finish with a write in flight";
      finished_ = true;
      status_ = status;
    }
    cv_.notify_all();
  }

 private:
  void ClientLoop() {
    std::unique_lock<std::mutex> lock(m_);
    while (true) {
      cv_.wait(lock,
               [this] { return stop_ || (pending_write_ && !held_) || (finished_ && !done_); });
      if (stop_) return;
      if (pending_write_) {
        lock.unlock();
        if (delay_.count() > 0) std::this_thread::sleep_for(delay_);
        lock.lock();
        pending_write_ = false;
        lock.unlock();
        OnWriteDone(true);
        lock.lock();
      } else {
        lock.unlock();
        OnDone();
        lock.lock();
        done_ = true;
        cv_.notify_all();
      }
    }
  }

  const std::chrono::microseconds delay_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::vector<drum::v1::Sample> samples_;
  std::optional<drum::v1::Run> final_run_;
  grpc::Status status_;
  int progress_ = 0;
  bool pending_write_ = false;
  bool held_ = false;
  bool finished_ = false;
  bool done_ = false;
  bool stop_ = false;
  std::thread client_;
};

engine::Sample MakeSample(int64_t i) {
  engine::Sample s;
  s.index = i;
  s.time = 0.001 * static_cast<double>(i + 1);
  s.step = 100 * (i + 1);
  s.kinetic_translational = 1.5 * static_cast<double>(i);
  s.kinetic_rigid = 0.5;
  return s;
}

void ExpectConsecutive(const std::vector<drum::v1::Sample>& samples, int64_t from, int64_t count) {
  ASSERT_EQ(static_cast<int64_t>(samples.size()), count);
  for (int64_t k = 0; k < count; ++k) {
    ASSERT_EQ(samples[k].index(), from + k) << "at position " << k;
    ASSERT_DOUBLE_EQ(samples[k].kinetic_translational(), 1.5 * static_cast<double>(from + k));
  }
}

class RunHubTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = storage::RunStore::Open(dir_.File("store.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    RunHub::Options options;
    options.ring_capacity = 16;  // small, so watchers really go through the store
    hub_ = std::make_unique<RunHub>(store_.get(), options);
  }
  void TearDown() override {
    hub_->Shutdown();
    hub_.reset();
  }

  // A run claimed by a worker (RUNNING in the store).
  std::string NewRunningRun() {
    auto created = store_->CreateRun("{}", "", "", -1, nullptr);
    EXPECT_TRUE(created.ok());
    auto claimed = store_->ClaimNextQueued("test-worker");
    EXPECT_TRUE(claimed.ok() && claimed->has_value());
    return (*claimed)->id;
  }

  // What a worker does per sample: publish, persist in batches of `batch`.
  void Produce(const std::string& id, int64_t from, int64_t to, size_t batch = 8) {
    std::vector<engine::Sample> pending;
    for (int64_t i = from; i < to; ++i) {
      engine::Sample s = MakeSample(i);
      hub_->Publish(id, s);
      pending.push_back(s);
      if (pending.size() >= batch || i + 1 == to) {
        ASSERT_TRUE(store_->AppendSamples(id, pending).ok());
        hub_->SetPersisted(id, i + 1);
        pending.clear();
      }
    }
  }

  void FinishRun(const std::string& id, storage::RunState state, const std::string& reason = "") {
    ASSERT_TRUE(store_->FinishRun(id, state, reason, "").ok());
    hub_->Deactivate(id);
  }

  server_test::TempDir dir_;
  std::unique_ptr<storage::RunStore> store_;
  std::unique_ptr<RunHub> hub_;
};

TEST_F(RunHubTest, FinishedRunStreamsStoredSamplesThenFinalRecord) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  Produce(id, 0, 100);
  FinishRun(id, storage::RunState::kSucceeded);

  auto all = FakeSession::Open(hub_.get(), id, 0);
  ASSERT_TRUE(all->WaitFinished(5s));
  ExpectConsecutive(all->samples(), 0, 100);
  ASSERT_TRUE(all->final_run().has_value());
  EXPECT_EQ(all->final_run()->state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(all->final_run()->sample_count(), 100);
  EXPECT_TRUE(all->status().ok());

  auto middle = FakeSession::Open(hub_.get(), id, 60);
  ASSERT_TRUE(middle->WaitFinished(5s));
  ExpectConsecutive(middle->samples(), 60, 40);

  auto beyond = FakeSession::Open(hub_.get(), id, 500);
  ASSERT_TRUE(beyond->WaitFinished(5s));
  EXPECT_TRUE(beyond->samples().empty());
  EXPECT_TRUE(beyond->final_run().has_value());
}

TEST_F(RunHubTest, JoinsMidRunWithoutGapsOrDuplicates) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  Produce(id, 0, 50);  // ring holds only the last 16 (all persisted)
  auto s = FakeSession::Open(hub_.get(), id, 0);
  ASSERT_TRUE(s->WaitSamples(50, 5s));
  Produce(id, 50, 300);
  FinishRun(id, storage::RunState::kSucceeded);
  ASSERT_TRUE(s->WaitFinished(5s));
  ExpectConsecutive(s->samples(), 0, 300);
  EXPECT_TRUE(s->status().ok());
}

// A watcher that stops reading (held: it completes no write) while the worker
// produces all 1000 samples: production finishes anyway (a producer waiting for
// that watcher would never finish; the 60 s deadline only catches that hang),
// and once the watcher reads again it catches up from the store.
TEST_F(RunHubTest, SlowWatcherFallsBackToStoreAndNeverBlocksTheWorker) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  auto slow = FakeSession::Open(hub_.get(), id, 0, /*buffer=*/4);
  slow->Hold();
  auto fast = FakeSession::Open(hub_.get(), id, 0, /*buffer=*/256);
  std::future<void> produced =
      std::async(std::launch::async, [&] { Produce(id, 0, 1000, /*batch=*/16); });
  const bool finished = produced.wait_for(60s) == std::future_status::ready;
  EXPECT_TRUE(finished) << "the worker waited for a watcher that does not read";
  EXPECT_LT(slow->samples().size(), 1000u) << "the held watcher read everything";
  slow->Release();
  produced.wait();
  FinishRun(id, storage::RunState::kSucceeded);
  ASSERT_TRUE(slow->WaitFinished(20s));
  ASSERT_TRUE(fast->WaitFinished(20s));
  ExpectConsecutive(slow->samples(), 0, 1000);
  ExpectConsecutive(fast->samples(), 0, 1000);
}

TEST_F(RunHubTest, TenWatchersReceiveIdenticalSequences) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  std::vector<std::shared_ptr<FakeSession>> watchers;
  for (int w = 0; w < 10; ++w) {
    watchers.push_back(FakeSession::Open(hub_.get(), id, 0, /*buffer=*/2 + 7 * w,
                                         std::chrono::microseconds(20 * (w % 4))));
    Produce(id, 30 * w, 30 * (w + 1));  // watchers join while samples flow
  }
  Produce(id, 300, 600);
  FinishRun(id, storage::RunState::kSucceeded);
  for (auto& w : watchers) {
    ASSERT_TRUE(w->WaitFinished(20s));
    ExpectConsecutive(w->samples(), 0, 600);
  }
}

TEST_F(RunHubTest, WatcherOfQueuedRunWaitsForTheWorker) {
  auto created = store_->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(created.ok());
  const std::string id = created->id;
  auto s = FakeSession::Open(hub_.get(), id, 0);
  std::this_thread::sleep_for(50ms);
  EXPECT_FALSE(s->WaitFinished(1ms));
  auto claimed = store_->ClaimNextQueued("w");
  ASSERT_TRUE(claimed.ok() && claimed->has_value());
  hub_->Activate(id);
  Produce(id, 0, 40);
  engine::Progress p;
  p.phase = "running";
  p.sim_time = 0.04;
  p.end_time = 0.1;
  hub_->PublishProgress(id, p);
  Produce(id, 40, 100);
  FinishRun(id, storage::RunState::kSucceeded);
  ASSERT_TRUE(s->WaitFinished(5s));
  ExpectConsecutive(s->samples(), 0, 100);
}

TEST_F(RunHubTest, CancelledQueuedRunEndsWaitingWatchers) {
  auto created = store_->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(created.ok());
  auto s = FakeSession::Open(hub_.get(), created->id, 0);
  std::this_thread::sleep_for(30ms);
  ASSERT_TRUE(store_->RequestCancel(created->id).ok());
  hub_->Poke(created->id);
  ASSERT_TRUE(s->WaitFinished(5s));
  ASSERT_TRUE(s->final_run().has_value());
  EXPECT_EQ(s->final_run()->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_TRUE(s->status().ok());
}

TEST_F(RunHubTest, RestartedRunIsStreamedOnceWithoutDuplicates) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  auto s = FakeSession::Open(hub_.get(), id, 0);
  Produce(id, 0, 120);
  ASSERT_TRUE(s->WaitSamples(120, 5s));
  // The worker stops without finishing (drain): the run stays RUNNING, and a new
  // activation restarts it from index 0 (re-appends are ignored by the store).
  hub_->Deactivate(id);
  std::this_thread::sleep_for(30ms);
  hub_->Activate(id);
  Produce(id, 0, 250);
  FinishRun(id, storage::RunState::kSucceeded);
  ASSERT_TRUE(s->WaitFinished(5s));
  ExpectConsecutive(s->samples(), 0, 250);
}

TEST_F(RunHubTest, FailedRunEndsAbortedAfterTheFinalRecord) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  Produce(id, 0, 10);
  FinishRun(id, storage::RunState::kFailed, "DIVERGED: particle 3 left the drum");
  auto s = FakeSession::Open(hub_.get(), id, 0);
  ASSERT_TRUE(s->WaitFinished(5s));
  ExpectConsecutive(s->samples(), 0, 10);
  ASSERT_TRUE(s->final_run().has_value());
  EXPECT_EQ(s->final_run()->state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_EQ(s->status().error_code(), grpc::StatusCode::ABORTED);
  EXPECT_NE(s->status().error_message().find("left the drum"), std::string::npos);
}

TEST_F(RunHubTest, UnknownRunIsNotFound) {
  auto s = FakeSession::Open(hub_.get(), "run-000000000000", 0);
  ASSERT_TRUE(s->WaitFinished(5s));
  EXPECT_EQ(s->status().error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(RunHubTest, StoredOnlyStopsAtTheStoredSamples) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  Produce(id, 0, 30);
  auto s = FakeSession::Open(hub_.get(), id, 0, 256, 0us, /*stored_only=*/true);
  ASSERT_TRUE(s->WaitFinished(5s));
  ExpectConsecutive(s->samples(), 0, 30);
  ASSERT_TRUE(s->final_run().has_value());
  EXPECT_EQ(s->final_run()->state(), drum::v1::RUN_STATE_RUNNING);
  FinishRun(id, storage::RunState::kSucceeded);
}

TEST_F(RunHubTest, ClientCancelEndsOnlyThatWatch) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  auto a = FakeSession::Open(hub_.get(), id, 0);
  auto b = FakeSession::Open(hub_.get(), id, 0);
  Produce(id, 0, 20);
  ASSERT_TRUE(a->WaitSamples(20, 5s));
  a->Cancel();
  ASSERT_TRUE(a->WaitFinished(5s));
  EXPECT_EQ(a->status().error_code(), grpc::StatusCode::CANCELLED);
  Produce(id, 20, 60);
  FinishRun(id, storage::RunState::kSucceeded);
  ASSERT_TRUE(b->WaitFinished(5s));
  ExpectConsecutive(b->samples(), 0, 60);
  EXPECT_EQ(hub_->SessionCount(), 0u);
}

TEST_F(RunHubTest, ShutdownEndsStreamsUnavailable) {
  const std::string id = NewRunningRun();
  hub_->Activate(id);
  auto live = FakeSession::Open(hub_.get(), id, 0);
  Produce(id, 0, 5);
  ASSERT_TRUE(live->WaitSamples(5, 5s));
  hub_->Shutdown();
  ASSERT_TRUE(live->WaitFinished(5s));
  EXPECT_EQ(live->status().error_code(), grpc::StatusCode::UNAVAILABLE);
  auto late = FakeSession::Open(hub_.get(), id, 0);
  ASSERT_TRUE(late->WaitFinished(5s));
  EXPECT_EQ(late->status().error_code(), grpc::StatusCode::UNAVAILABLE);
}

}  // namespace
}  // namespace drum::server
