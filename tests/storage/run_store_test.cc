// RunStore's contract, case by case (over 600 lines: one fixture, a store in a
// temporary directory, for runs, the queue, samples, sweeps and fits).
#include "storage/run_store.h"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "storage/store_lock.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using testing::TempDir;

// A store on a fresh file with a fake clock that advances 1 s per reading.
class RunStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(dir_.ok());
    RunStore::Options options;
    options.clock = [this] { return clock_ += 1.0; };
    StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir_.File("runs.db"), options);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
  }

  RunRecord Create(const std::string& scene, const std::string& request_id = "") {
    bool created = false;
    StatusOr<RunRecord> run = store_->CreateRun(scene, request_id, "", -1, &created);
    EXPECT_TRUE(run.ok()) << run.status().ToString();
    return run.ok() ? *run : RunRecord();
  }

  RunRecord Claim(const std::string& worker) {
    StatusOr<std::optional<RunRecord>> run = store_->ClaimNextQueued(worker);
    EXPECT_TRUE(run.ok() && run->has_value());
    return run.ok() && run->has_value() ? **run : RunRecord();
  }

  TempDir dir_;
  std::atomic<double> clock_{1000.0};
  std::unique_ptr<RunStore> store_;
};

TEST(RunStateTest, NamesRoundTrip) {
  for (RunState s : {RunState::kQueued, RunState::kRunning, RunState::kSucceeded, RunState::kFailed,
                     RunState::kCancelled}) {
    StatusOr<RunState> parsed = ParseRunState(RunStateName(s));
    ASSERT_TRUE(parsed.ok());
    EXPECT_EQ(*parsed, s);
  }
  EXPECT_STREQ(RunStateName(RunState::kSucceeded), "SUCCEEDED");
  EXPECT_EQ(ParseRunState("queued").status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(IsTerminal(RunState::kQueued));
  EXPECT_FALSE(IsTerminal(RunState::kRunning));
  EXPECT_TRUE(IsTerminal(RunState::kSucceeded));
  EXPECT_TRUE(IsTerminal(RunState::kFailed));
  EXPECT_TRUE(IsTerminal(RunState::kCancelled));
}

TEST_F(RunStoreTest, CreateAndGet) {
  bool created = false;
  StatusOr<RunRecord> run = store_->CreateRun(R"({"rpm":10})", "", "", -1, &created);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  EXPECT_TRUE(created);
  EXPECT_EQ(run->id.size(), 16u);
  EXPECT_EQ(run->id.rfind("run-", 0), 0u);
  EXPECT_EQ(run->id.find_first_not_of("0123456789abcdef", 4), std::string::npos);
  EXPECT_EQ(run->state, RunState::kQueued);
  EXPECT_EQ(run->created_at, 1001.0);
  EXPECT_EQ(run->started_at, 0.0);
  EXPECT_EQ(run->attempts, 0);
  EXPECT_EQ(run->sweep_point, -1);

  StatusOr<RunRecord> got = store_->GetRun(run->id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->scene_json, R"({"rpm":10})");
  EXPECT_EQ(got->queue_seq, run->queue_seq);
  EXPECT_EQ(store_->GetRun("run-000000000000").status().code(), StatusCode::kNotFound);
}

TEST_F(RunStoreTest, OwnersAreRecordedForRunsSweepsAndTheirPoints) {
  StatusOr<RunRecord> mine = store_->CreateRun("{}", "", "", -1, nullptr, "alice");
  ASSERT_TRUE(mine.ok());
  EXPECT_EQ(mine->owner, "alice");
  EXPECT_EQ(store_->GetRun(mine->id)->owner, "alice");
  EXPECT_EQ(Create("{}").owner, "");  // no owner: ""
  StatusOr<SweepRecord> sweep = store_->CreateSweep("{}", "", {"{}", "{}"}, nullptr, "bob");
  ASSERT_TRUE(sweep.ok());
  EXPECT_EQ(sweep->owner, "bob");
  EXPECT_EQ(store_->GetSweep(sweep->id)->owner, "bob");
  StatusOr<std::vector<RunRecord>> points = store_->ListSweepRuns(sweep->id);
  ASSERT_TRUE(points.ok());
  ASSERT_EQ(points->size(), 2u);
  for (const RunRecord& p : *points) EXPECT_EQ(p.owner, "bob");
  StatusOr<std::vector<RunRecord>> listed = store_->ListRuns(std::nullopt, 0, "", nullptr);
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->back().owner, "alice");  // oldest last
}

// Names (v7): stored, matched exactly or by a prefix with a trailing '*' (old
// runs without a name never match), and a sweep's points are named
// "<sweep name, else its id>/<label>".
TEST_F(RunStoreTest, NamesAreStoredFilteredAndGivenToSweepPoints) {
  StatusOr<RunRecord> a = store_->CreateRun("{}", "", "", -1, nullptr, "", "calib/a");
  StatusOr<RunRecord> b = store_->CreateRun("{}", "", "", -1, nullptr, "", "calib/b");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->name, "calib/a");
  Create("{}");  // no name
  auto names = [&](const std::string& filter) {
    std::vector<std::string> out;
    StatusOr<std::vector<RunRecord>> runs =
        store_->ListRuns(std::nullopt, 0, "", nullptr, "", filter);
    EXPECT_TRUE(runs.ok()) << runs.status().ToString();
    for (const RunRecord& r : *runs) out.push_back(r.name);
    return out;
  };
  EXPECT_EQ(names("calib/a"), (std::vector<std::string>{"calib/a"}));
  EXPECT_EQ(names("calib/*"), (std::vector<std::string>{"calib/b", "calib/a"}));
  EXPECT_EQ(names("calib"), (std::vector<std::string>{}));
  EXPECT_EQ(names("*"), (std::vector<std::string>{"calib/b", "calib/a"}));
  EXPECT_EQ(names("").size(), 3u);

  StatusOr<SweepRecord> named =
      store_->CreateSweep("{}", "", {"{}", "{}"}, nullptr, "", "scan", {"a/2", "a/4"});
  StatusOr<SweepRecord> unnamed = store_->CreateSweep("{}", "", {"{}"}, nullptr, "", "", {"h/2"});
  ASSERT_TRUE(named.ok() && unnamed.ok());
  StatusOr<std::vector<RunRecord>> points = store_->ListSweepRuns(named->id);
  ASSERT_TRUE(points.ok());
  ASSERT_EQ(points->size(), 2u);
  EXPECT_EQ((*points)[0].name, "scan/a/2");
  EXPECT_EQ((*points)[1].name, "scan/a/4");
  EXPECT_EQ(store_->ListSweepRuns(unnamed->id)->front().name, unnamed->id + "/h/2");
  EXPECT_EQ(names("scan/*"), (std::vector<std::string>{"scan/a/4", "scan/a/2"}));
}

TEST(RunStoreFilesTest, NewStoreIsTheOwnersOnly) {
  TempDir dir;
  const std::string path = dir.path() + "/a/b/store.db";
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  ASSERT_TRUE((*store)->CreateRun("{}", "", "", -1, nullptr).ok());
  auto mode = [](const std::string& p) {
    struct stat st {};
    EXPECT_EQ(::stat(p.c_str(), &st), 0) << p;
    return st.st_mode & 0777;
  };
  EXPECT_EQ(mode(path), 0600u);
  EXPECT_EQ(mode(path + "-wal"), 0600u);
  EXPECT_EQ(mode(path + "-shm"), 0600u);
  EXPECT_EQ(mode(dir.path() + "/a"), 0700u);
  EXPECT_EQ(mode(dir.path() + "/a/b"), 0700u);
}

TEST(StoreLockTest, OneHolderNamedByPidAndReleasedOnDestruction) {
  TempDir dir;
  const std::string store = dir.path() + "/new/drumsim.db";
  StatusOr<std::unique_ptr<StoreLock>> first = StoreLock::Acquire(store);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  StatusOr<std::unique_ptr<StoreLock>> second = StoreLock::Acquire(store);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(second.status().message().find("in use by another drumsimd (pid " +
                                           std::to_string(::getpid()) + ","),
            std::string::npos)
      << second.status().message();
  first->reset();
  EXPECT_TRUE(StoreLock::Acquire(store).ok());
}

TEST_F(RunStoreTest, IdsAreDistinct) {
  std::set<std::string> ids;
  for (int i = 0; i < 200; ++i) ids.insert(Create("{}").id);
  EXPECT_EQ(ids.size(), 200u);
}

TEST_F(RunStoreTest, RequestIdIsIdempotent) {
  bool created = false;
  StatusOr<RunRecord> first = store_->CreateRun("{\"a\":1}", "req-1", "", -1, &created);
  ASSERT_TRUE(first.ok());
  EXPECT_TRUE(created);
  StatusOr<RunRecord> second = store_->CreateRun("{\"a\":2}", "req-1", "", -1, &created);
  ASSERT_TRUE(second.ok());
  EXPECT_FALSE(created);
  EXPECT_EQ(second->id, first->id);
  EXPECT_EQ(second->scene_json, "{\"a\":1}");
  StatusOr<RunRecord> other = store_->CreateRun("{}", "req-2", "", -1, &created);
  ASSERT_TRUE(other.ok());
  EXPECT_TRUE(created);
  EXPECT_NE(other->id, first->id);
  // Runs without request_id never collide.
  Create("{}");
  Create("{}");
  EXPECT_EQ(store_->CountRuns(std::nullopt), 4);
}

TEST_F(RunStoreTest, ConcurrentCreatesWithSameRequestIdMakeOneRun) {
  std::vector<std::thread> threads;
  std::mutex mu;
  std::set<std::string> ids;
  std::atomic<int> created_count{0};
  for (int t = 0; t < 8; ++t) {
    threads.emplace_back([&] {
      bool created = false;
      StatusOr<RunRecord> run = store_->CreateRun("{}", "same", "", -1, &created);
      ASSERT_TRUE(run.ok());
      if (created) ++created_count;
      std::lock_guard<std::mutex> lock(mu);
      ids.insert(run->id);
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(ids.size(), 1u);
  EXPECT_EQ(created_count.load(), 1);
}

TEST_F(RunStoreTest, ListNewestFirstWithPagination) {
  std::vector<std::string> ids;
  for (int i = 0; i < 7; ++i) ids.push_back(Create("{}").id);
  std::reverse(ids.begin(), ids.end());

  std::vector<std::string> seen;
  std::string token;
  std::vector<size_t> page_sizes;
  do {
    std::string next;
    StatusOr<std::vector<RunRecord>> page = store_->ListRuns(std::nullopt, 3, token, &next);
    ASSERT_TRUE(page.ok()) << page.status().ToString();
    page_sizes.push_back(page->size());
    for (const RunRecord& r : *page) seen.push_back(r.id);
    token = next;
  } while (!token.empty());
  EXPECT_EQ(seen, ids);
  EXPECT_EQ(page_sizes, (std::vector<size_t>{3, 3, 1}));

  // Exactly one full page: no token.
  std::string next = "unchanged";
  StatusOr<std::vector<RunRecord>> all = store_->ListRuns(std::nullopt, 7, "", &next);
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 7u);
  EXPECT_EQ(next, "");
  // Default page size covers them all.
  EXPECT_EQ(store_->ListRuns(std::nullopt, 0, "", nullptr)->size(), 7u);
}

TEST_F(RunStoreTest, ListFiltersByStateAndPagesStayConsistent) {
  std::vector<std::string> ids;
  for (int i = 0; i < 6; ++i) ids.push_back(Create("{}").id);
  Claim("w");  // ids[0]
  Claim("w");  // ids[1]
  ASSERT_TRUE(store_->FinishRun(ids[1], RunState::kSucceeded, "", "{}").ok());

  StatusOr<std::vector<RunRecord>> queued = store_->ListRuns(RunState::kQueued, 10, "", nullptr);
  ASSERT_TRUE(queued.ok());
  ASSERT_EQ(queued->size(), 4u);
  EXPECT_EQ((*queued)[0].id, ids[5]);
  EXPECT_EQ((*queued)[3].id, ids[2]);

  std::string next;
  StatusOr<std::vector<RunRecord>> first = store_->ListRuns(RunState::kQueued, 2, "", &next);
  ASSERT_TRUE(first.ok());
  ASSERT_FALSE(next.empty());
  // New runs arriving between pages do not shift the next page (keyset paging).
  Create("{}");
  StatusOr<std::vector<RunRecord>> second = store_->ListRuns(RunState::kQueued, 2, next, &next);
  ASSERT_TRUE(second.ok());
  ASSERT_EQ(second->size(), 2u);
  EXPECT_EQ((*second)[0].id, ids[3]);
  EXPECT_EQ((*second)[1].id, ids[2]);
  EXPECT_EQ(next, "");

  StatusOr<std::vector<RunRecord>> running = store_->ListRuns(RunState::kRunning, 10, "", nullptr);
  ASSERT_TRUE(running.ok());
  ASSERT_EQ(running->size(), 1u);
  EXPECT_EQ((*running)[0].id, ids[0]);
  EXPECT_EQ(store_->CountRuns(RunState::kQueued), 5);
  EXPECT_EQ(store_->CountRuns(RunState::kSucceeded), 1);
  EXPECT_EQ(store_->CountRuns(RunState::kFailed), 0);
  EXPECT_EQ(store_->CountRuns(std::nullopt), 7);
}

TEST_F(RunStoreTest, ListRejectsMalformedToken) {
  for (const char* token : {"abc", "-1", "0", "12x", " 3"}) {
    EXPECT_EQ(store_->ListRuns(std::nullopt, 5, token, nullptr).status().code(),
              StatusCode::kInvalidArgument)
        << token;
  }
}

TEST_F(RunStoreTest, ClaimIsFifo) {
  std::vector<std::string> ids;
  for (int i = 0; i < 4; ++i) ids.push_back(Create("{}").id);
  RunRecord a = Claim("worker-a");
  EXPECT_EQ(a.id, ids[0]);
  EXPECT_EQ(a.state, RunState::kRunning);
  EXPECT_EQ(a.worker, "worker-a");
  EXPECT_EQ(a.attempts, 1);
  EXPECT_GT(a.started_at, a.created_at);
  EXPECT_EQ(Claim("worker-b").id, ids[1]);
  EXPECT_EQ(Claim("worker-a").id, ids[2]);
  EXPECT_EQ(Claim("worker-b").id, ids[3]);
  StatusOr<std::optional<RunRecord>> none = store_->ClaimNextQueued("worker-a");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  StatusOr<RunRecord> stored = store_->GetRun(ids[0]);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(stored->state, RunState::kRunning);
  EXPECT_EQ(stored->worker, "worker-a");
}

TEST_F(RunStoreTest, ConcurrentClaimsTakeEachRunExactlyOnce) {
  constexpr int kRuns = 200;
  constexpr int kThreads = 6;
  std::set<std::string> all;
  for (int i = 0; i < kRuns; ++i) all.insert(Create("{}").id);

  std::mutex mu;
  std::map<std::string, int> claims;
  std::atomic<int> errors{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      while (true) {
        StatusOr<std::optional<RunRecord>> run =
            store_->ClaimNextQueued(std::string("w").append(std::to_string(t)));
        if (!run.ok()) {
          ++errors;
          return;
        }
        if (!run->has_value()) return;
        std::lock_guard<std::mutex> lock(mu);
        ++claims[(*run)->id];
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(errors.load(), 0);
  ASSERT_EQ(claims.size(), all.size());
  for (const auto& [id, count] : claims) {
    EXPECT_EQ(count, 1) << id;
    EXPECT_TRUE(all.count(id)) << id;
  }
  EXPECT_EQ(store_->CountRuns(RunState::kRunning), kRuns);
  EXPECT_EQ(store_->CountRuns(RunState::kQueued), 0);
}

TEST_F(RunStoreTest, ProgressUpdatesAndCancelPolling) {
  RunRecord run = Create("{}");
  EXPECT_EQ(store_->UpdateProgress(run.id, 1, 10, 100, 9, "rotating").code(),
            StatusCode::kFailedPrecondition);  // not RUNNING yet
  EXPECT_EQ(store_->UpdateProgress("run-ffffffffffff", 1, 10, 100, 9, "x").code(),
            StatusCode::kNotFound);
  Claim("w");
  bool cancel = true;
  ASSERT_TRUE(store_->UpdateProgress(run.id, 1.5, 10, 2e4, 8.5, "settling", &cancel).ok());
  EXPECT_FALSE(cancel);
  StatusOr<RunRecord> got = store_->GetRun(run.id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->progress_sim_time, 1.5);
  EXPECT_EQ(got->progress_end_time, 10.0);
  EXPECT_EQ(got->progress_steps_per_second, 2e4);
  EXPECT_EQ(got->progress_eta_seconds, 8.5);
  EXPECT_EQ(got->progress_phase, "settling");
  ASSERT_TRUE(store_->RequestCancel(run.id).ok());
  ASSERT_TRUE(store_->UpdateProgress(run.id, 2, 10, 2e4, 8, "rotating", &cancel).ok());
  EXPECT_TRUE(cancel);
}

TEST_F(RunStoreTest, FinishRunRules) {
  RunRecord a = Create("{}");
  RunRecord b = Create("{}");
  Claim("w");  // a
  EXPECT_EQ(store_->FinishRun(a.id, RunState::kRunning, "", "").code(),
            StatusCode::kInvalidArgument);
  ASSERT_TRUE(store_->FinishRun(a.id, RunState::kSucceeded, "", R"({"delta_k_min":0.1})").ok());
  StatusOr<RunRecord> done = store_->GetRun(a.id);
  ASSERT_TRUE(done.ok());
  EXPECT_EQ(done->state, RunState::kSucceeded);
  EXPECT_EQ(done->summary_json, R"({"delta_k_min":0.1})");
  EXPECT_GT(done->finished_at, done->started_at);
  Status again = store_->FinishRun(a.id, RunState::kFailed, "x", "");
  EXPECT_EQ(again.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(again.message().find("SUCCEEDED"), std::string::npos);
  // From QUEUED (e.g. scene rejected at claim time).
  ASSERT_TRUE(store_->FinishRun(b.id, RunState::kFailed, "diverged at step 12", "").ok());
  StatusOr<RunRecord> failed = store_->GetRun(b.id);
  ASSERT_TRUE(failed.ok());
  EXPECT_EQ(failed->state, RunState::kFailed);
  EXPECT_EQ(failed->failure_reason, "diverged at step 12");
  EXPECT_EQ(failed->summary_json, "");
  EXPECT_EQ(store_->FinishRun("run-ffffffffffff", RunState::kFailed, "", "").code(),
            StatusCode::kNotFound);
}

TEST_F(RunStoreTest, CancelInEveryState) {
  // QUEUED: cancelled at once and never claimed.
  RunRecord queued = Create("{}");
  StatusOr<RunRecord> after = store_->RequestCancel(queued.id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->state, RunState::kCancelled);
  EXPECT_TRUE(after->cancel_requested);
  EXPECT_GT(after->finished_at, 0.0);
  StatusOr<std::optional<RunRecord>> none = store_->ClaimNextQueued("w");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());

  // RUNNING: flag set, state unchanged, repeatable; the worker finishes it.
  RunRecord running = Create("{}");
  Claim("w");
  after = store_->RequestCancel(running.id);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->state, RunState::kRunning);
  EXPECT_TRUE(after->cancel_requested);
  EXPECT_TRUE(store_->RequestCancel(running.id).ok());
  ASSERT_TRUE(store_->FinishRun(running.id, RunState::kCancelled, "cancelled by user", "").ok());
  EXPECT_EQ(store_->GetRun(running.id)->state, RunState::kCancelled);

  // Terminal states: refused, record unchanged.
  for (RunState terminal : {RunState::kSucceeded, RunState::kFailed, RunState::kCancelled}) {
    RunRecord r = Create("{}");
    Claim("w");
    ASSERT_TRUE(store_->FinishRun(r.id, terminal, "", "").ok());
    StatusOr<RunRecord> refused = store_->RequestCancel(r.id);
    EXPECT_EQ(refused.status().code(), StatusCode::kFailedPrecondition) << RunStateName(terminal);
    StatusOr<RunRecord> unchanged = store_->GetRun(r.id);
    EXPECT_EQ(unchanged->state, terminal);
    EXPECT_FALSE(unchanged->cancel_requested);
  }
  EXPECT_EQ(store_->RequestCancel("run-ffffffffffff").status().code(), StatusCode::kNotFound);
}

TEST_F(RunStoreTest, RequeueInterruptedKeepsQueuePosition) {
  RunRecord a = Create("{}");
  RunRecord b = Create("{}");
  RunRecord c = Create("{}");
  RunRecord d = Create("{}");
  Claim("w1");  // a
  Claim("w2");  // b
  Claim("w3");  // c
  ASSERT_TRUE(store_->UpdateProgress(a.id, 3, 10, 1, 7, "rotating").ok());
  ASSERT_TRUE(store_->RequestCancel(c.id).ok());  // cancel was pending when the daemon died
  RunRecord e = Create("{}");

  // The daemon "restarts": a new store on the same file.
  store_.reset();
  StatusOr<std::unique_ptr<RunStore>> reopened = RunStore::Open(dir_.File("runs.db"));
  ASSERT_TRUE(reopened.ok());
  store_ = std::move(*reopened);

  StatusOr<RequeueReport> requeued = store_->RequeueInterrupted();
  ASSERT_TRUE(requeued.ok());
  EXPECT_EQ(requeued->requeued, (std::vector<std::string>{a.id, b.id}));
  EXPECT_EQ(requeued->cancelled, (std::vector<std::string>{c.id}));
  EXPECT_TRUE(requeued->failed.empty());
  StatusOr<RunRecord> ra = store_->GetRun(a.id);
  ASSERT_TRUE(ra.ok());
  EXPECT_EQ(ra->state, RunState::kQueued);
  EXPECT_EQ(ra->worker, "");
  EXPECT_EQ(ra->started_at, 0.0);
  EXPECT_EQ(ra->progress_sim_time, 0.0);
  EXPECT_EQ(ra->progress_phase, "");
  EXPECT_EQ(ra->queue_seq, a.queue_seq);
  EXPECT_EQ(ra->attempts, 1);
  EXPECT_EQ(ra->interruptions, 1);
  EXPECT_EQ(store_->GetRun(c.id)->state, RunState::kCancelled);

  // Requeued runs come before newer ones; attempts counts the second claim.
  RunRecord first = Claim("w");
  EXPECT_EQ(first.id, a.id);
  EXPECT_EQ(first.attempts, 2);
  EXPECT_EQ(Claim("w").id, b.id);
  EXPECT_EQ(Claim("w").id, d.id);
  EXPECT_EQ(Claim("w").id, e.id);
  // Nothing RUNNING was left behind as RUNNING by a second call.
  store_.reset();
  reopened = RunStore::Open(dir_.File("runs.db"));
  ASSERT_TRUE(reopened.ok());
  StatusOr<RequeueReport> second = (*reopened)->RequeueInterrupted();
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->requeued.size(), 4u);
  StatusOr<RequeueReport> third = (*reopened)->RequeueInterrupted();
  ASSERT_TRUE(third.ok());
  EXPECT_TRUE(third->requeued.empty());
}

// A run that keeps crashing the daemon: requeued until its interruptions reach
// the limit, then FAILED with the reason, so the runs behind it get their turn.
// A drain (RequeueDrained) puts a run back without counting an interruption.
TEST_F(RunStoreTest, RequeueInterruptedFailsARunAtTheInterruptionLimit) {
  RunRecord crasher = Create("{}");
  RunRecord behind = Create("{}");
  for (int crash = 1; crash <= 2; ++crash) {
    EXPECT_EQ(Claim("w").id, crasher.id);
    StatusOr<RequeueReport> r = store_->RequeueInterrupted(3);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->requeued, std::vector<std::string>{crasher.id}) << "crash " << crash;
    EXPECT_EQ(store_->GetRun(crasher.id)->interruptions, crash);
  }
  // Drains do not count.
  EXPECT_EQ(Claim("w").id, crasher.id);
  ASSERT_TRUE(store_->RequeueDrained(crasher.id).ok());
  EXPECT_EQ(store_->GetRun(crasher.id)->state, RunState::kQueued);
  EXPECT_EQ(store_->GetRun(crasher.id)->interruptions, 2);
  EXPECT_EQ(store_->RequeueDrained(crasher.id).code(), StatusCode::kFailedPrecondition);
  // The third crash reaches the limit.
  EXPECT_EQ(Claim("w").id, crasher.id);
  StatusOr<RequeueReport> r = store_->RequeueInterrupted(3);
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->requeued.empty());
  EXPECT_EQ(r->failed, std::vector<std::string>{crasher.id});
  StatusOr<RunRecord> failed = store_->GetRun(crasher.id);
  EXPECT_EQ(failed->state, RunState::kFailed);
  EXPECT_EQ(failed->interruptions, 3);
  EXPECT_NE(failed->failure_reason.find("daemon restart: the daemon stopped 3 times"),
            std::string::npos)
      << failed->failure_reason;
  EXPECT_GT(failed->finished_at, 0.0);
  EXPECT_EQ(Claim("w").id, behind.id);
}

// drumsimd --executor slurm: a submitted run is QUEUED with its job id (PENDING
// in Slurm) and not claimed again; its job starting makes it RUNNING; a job that
// ends without a result requeues it (counting an interruption) up to the limit.
TEST_F(RunStoreTest, SlurmJobLifecycle) {
  RunRecord a = Create("{}");
  RunRecord b = Create("{}");
  EXPECT_EQ(Claim("slurm").id, a.id);
  EXPECT_EQ(store_->StartSlurmRun(a.id, "x").code(),
            StatusCode::kFailedPrecondition);  // no job yet
  ASSERT_TRUE(store_->SetSlurmJob(a.id, "101").ok());
  EXPECT_EQ(store_->SetSlurmJob(a.id, "102").code(), StatusCode::kFailedPrecondition);
  StatusOr<RunRecord> pending = store_->GetRun(a.id);
  EXPECT_EQ(pending->state, RunState::kQueued);
  EXPECT_EQ(pending->slurm_job_id, "101");
  EXPECT_EQ(pending->attempts, 1);
  EXPECT_EQ(Claim("w").id, b.id);  // a, pending in Slurm, is skipped
  StatusOr<std::optional<RunRecord>> none = store_->ClaimNextQueued("w");
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  StatusOr<std::vector<RunRecord>> listed = store_->ListSlurmRuns();
  ASSERT_TRUE(listed.ok());
  ASSERT_EQ(listed->size(), 1u);
  EXPECT_EQ((*listed)[0].id, a.id);

  ASSERT_TRUE(store_->StartSlurmRun(a.id, "node1/slurm-101").ok());
  EXPECT_EQ(store_->GetRun(a.id)->state, RunState::kRunning);
  EXPECT_EQ(store_->GetRun(a.id)->worker, "node1/slurm-101");
  // The job vanished: requeued, one interruption, claimable again.
  StatusOr<RunState> next = store_->EndSlurmJob(a.id, true, "job 101 NODE_FAIL", 2);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(*next, RunState::kQueued);
  EXPECT_EQ(store_->GetRun(a.id)->interruptions, 1);
  EXPECT_EQ(store_->GetRun(a.id)->slurm_job_id, "");
  EXPECT_EQ(Claim("slurm").id, a.id);
  ASSERT_TRUE(store_->SetSlurmJob(a.id, "103").ok());
  // The second interruption reaches the limit 2: FAILED with the reason.
  next = store_->EndSlurmJob(a.id, true, "job 103 TIMEOUT", 2);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(*next, RunState::kFailed);
  StatusOr<RunRecord> failed = store_->GetRun(a.id);
  EXPECT_EQ(failed->state, RunState::kFailed);
  EXPECT_EQ(failed->slurm_job_id, "103");
  EXPECT_NE(failed->failure_reason.find("job 103 TIMEOUT"), std::string::npos)
      << failed->failure_reason;
  EXPECT_EQ(store_->EndSlurmJob(a.id, true, "again", 2).status().code(),
            StatusCode::kFailedPrecondition);

  // A cancelled run ends CANCELLED; a cancel makes StartSlurmRun refuse.
  RunRecord c = Create("{}");
  EXPECT_EQ(Claim("slurm").id, c.id);
  ASSERT_TRUE(store_->SetSlurmJob(c.id, "104").ok());
  ASSERT_TRUE(store_->StartSlurmRun(c.id, "n").ok());
  ASSERT_TRUE(store_->RequestCancel(c.id).ok());
  next = store_->EndSlurmJob(c.id, false, "", 0);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(*next, RunState::kCancelled);
  // A drain's requeue forgets the job.
  RunRecord d = Create("{}");
  EXPECT_EQ(Claim("slurm").id, d.id);
  ASSERT_TRUE(store_->SetSlurmJob(d.id, "105").ok());
  ASSERT_TRUE(store_->StartSlurmRun(d.id, "n").ok());
  ASSERT_TRUE(store_->RequeueDrained(d.id).ok());
  EXPECT_EQ(store_->GetRun(d.id)->slurm_job_id, "");
  EXPECT_EQ(Claim("w").id, d.id);
}

TEST_F(RunStoreTest, SweepsWithRunsAndIdempotency) {
  bool created = false;
  StatusOr<SweepRecord> sweep = store_->CreateSweep(R"({"amplitudes":[1,2,3]})", "sweep-req",
                                                    {"{0}", "{1}", "{2}"}, &created);
  ASSERT_TRUE(sweep.ok()) << sweep.status().ToString();
  EXPECT_TRUE(created);
  EXPECT_EQ(sweep->id.rfind("sweep-", 0), 0u);
  EXPECT_EQ(sweep->id.size(), 18u);
  EXPECT_EQ(sweep->state, RunState::kQueued);

  StatusOr<std::vector<RunRecord>> runs = store_->ListSweepRuns(sweep->id);
  ASSERT_TRUE(runs.ok());
  ASSERT_EQ(runs->size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ((*runs)[i].sweep_id, sweep->id);
    EXPECT_EQ((*runs)[i].sweep_point, i);
    EXPECT_EQ((*runs)[i].scene_json, std::string("{").append(std::to_string(i)).append("}"));
  }
  StatusOr<std::vector<RunRecord>> listed =
      store_->ListRuns(std::nullopt, 10, "", nullptr, sweep->id);
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->size(), 3u);
  EXPECT_EQ((*listed)[0].sweep_point, 2);  // newest first

  StatusOr<SweepRecord> again = store_->CreateSweep("{}", "sweep-req", {"{9}"}, &created);
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(created);
  EXPECT_EQ(again->id, sweep->id);
  EXPECT_EQ(store_->CountRuns(std::nullopt), 3);

  // A run may join an existing sweep; an unknown sweep is NOT_FOUND.
  StatusOr<RunRecord> extra = store_->CreateRun("{3}", "", sweep->id, 3, nullptr);
  ASSERT_TRUE(extra.ok());
  EXPECT_EQ(extra->sweep_point, 3);
  EXPECT_EQ(store_->CreateRun("{}", "", "sweep-000000000000", 0, nullptr).status().code(),
            StatusCode::kNotFound);

  ASSERT_TRUE(store_->UpdateSweepState(sweep->id, RunState::kRunning, "").ok());
  EXPECT_EQ(store_->GetSweep(sweep->id)->finished_at, 0.0);
  ASSERT_TRUE(store_->UpdateSweepState(sweep->id, RunState::kFailed, "2 of 4 runs failed").ok());
  StatusOr<SweepRecord> failed = store_->GetSweep(sweep->id);
  ASSERT_TRUE(failed.ok());
  EXPECT_EQ(failed->state, RunState::kFailed);
  EXPECT_EQ(failed->failure_reason, "2 of 4 runs failed");
  EXPECT_GT(failed->finished_at, failed->created_at);
  EXPECT_EQ(store_->UpdateSweepState(sweep->id, RunState::kSucceeded, "").code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->UpdateSweepState("sweep-000000000000", RunState::kRunning, "").code(),
            StatusCode::kNotFound);
  EXPECT_EQ(store_->GetSweep("sweep-000000000000").status().code(), StatusCode::kNotFound);
}

TEST_F(RunStoreTest, FindByRequestIdAndListUnfinishedSweeps) {
  RunRecord run = Create("{}", "run-req");
  Create("{}", "");
  StatusOr<std::optional<RunRecord>> found = store_->FindRunByRequestId("run-req");
  ASSERT_TRUE(found.ok()) << found.status().ToString();
  ASSERT_TRUE(found->has_value());
  EXPECT_EQ((*found)->id, run.id);
  EXPECT_FALSE(store_->FindRunByRequestId("other")->has_value());
  EXPECT_EQ(store_->FindRunByRequestId("").status().code(), StatusCode::kInvalidArgument);

  StatusOr<SweepRecord> a = store_->CreateSweep("{\"a\":1}", "sweep-a", {"{}"}, nullptr);
  StatusOr<SweepRecord> b = store_->CreateSweep("{}", "", {"{}"}, nullptr);
  StatusOr<SweepRecord> c = store_->CreateSweep("{}", "", {}, nullptr);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  StatusOr<std::optional<SweepRecord>> sweep = store_->FindSweepByRequestId("sweep-a");
  ASSERT_TRUE(sweep.ok() && sweep->has_value());
  EXPECT_EQ((*sweep)->id, a->id);
  EXPECT_EQ((*sweep)->spec_json, "{\"a\":1}");
  EXPECT_FALSE(store_->FindSweepByRequestId("nope")->has_value());
  EXPECT_EQ(store_->FindSweepByRequestId("").status().code(), StatusCode::kInvalidArgument);

  ASSERT_TRUE(store_->UpdateSweepState(b->id, RunState::kRunning, "").ok());
  ASSERT_TRUE(store_->UpdateSweepState(c->id, RunState::kSucceeded, "").ok());
  StatusOr<std::vector<SweepRecord>> open = store_->ListUnfinishedSweeps();
  ASSERT_TRUE(open.ok()) << open.status().ToString();
  ASSERT_EQ(open->size(), 2u);
  EXPECT_EQ((*open)[0].id, a->id);  // oldest first
  EXPECT_EQ((*open)[1].id, b->id);
  EXPECT_EQ((*open)[1].state, RunState::kRunning);
}

TEST_F(RunStoreTest, ListSweepsPaginates) {
  std::vector<std::string> ids;
  for (int i = 0; i < 5; ++i) ids.push_back(store_->CreateSweep("{}", "", {}, nullptr)->id);
  std::reverse(ids.begin(), ids.end());
  std::vector<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    StatusOr<std::vector<SweepRecord>> page = store_->ListSweeps(2, token, &token);
    ASSERT_TRUE(page.ok()) << page.status().ToString();
    for (const SweepRecord& s : *page) seen.push_back(s.id);
    ++pages;
  } while (!token.empty());
  EXPECT_EQ(seen, ids);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(store_->ListSweeps(2, "zz", nullptr).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(RunStoreTest, FitsUpsert) {
  std::string sweep = store_->CreateSweep("{}", "", {}, nullptr)->id;
  StatusOr<FitRecord> first = store_->UpsertFit(sweep, "omega_c", "A=0.8e-6,f=120", "{\"v\":1}");
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  StatusOr<FitRecord> replaced = store_->UpsertFit(sweep, "omega_c", "A=0.8e-6,f=120", "{\"v\":2}");
  ASSERT_TRUE(replaced.ok());
  EXPECT_EQ(replaced->id, first->id);
  EXPECT_EQ(replaced->result_json, "{\"v\":2}");
  EXPECT_EQ(replaced->created_at, first->created_at);
  EXPECT_GT(replaced->updated_at, first->updated_at);

  // The model fit has no forcing key; upserting it twice still keeps one row.
  StatusOr<FitRecord> model = store_->UpsertFit(sweep, "model", "", "{\"m\":1}");
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  StatusOr<FitRecord> model2 = store_->UpsertFit(sweep, "model", "", "{\"m\":2}");
  ASSERT_TRUE(model2.ok());
  EXPECT_EQ(model2->id, model->id);
  EXPECT_EQ(model2->forcing_key, "");
  ASSERT_TRUE(store_->UpsertFit(sweep, "omega_c", "A=0.4e-6,f=120", "{\"v\":3}").ok());

  StatusOr<std::vector<FitRecord>> fits = store_->ListFits(sweep);
  ASSERT_TRUE(fits.ok());
  ASSERT_EQ(fits->size(), 3u);
  EXPECT_EQ((*fits)[0].kind, "model");
  EXPECT_EQ((*fits)[1].forcing_key, "A=0.4e-6,f=120");
  EXPECT_EQ((*fits)[2].forcing_key, "A=0.8e-6,f=120");
  EXPECT_EQ((*fits)[2].result_json, "{\"v\":2}");

  StatusOr<FitRecord> got = store_->GetFit(sweep, "model", "");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->result_json, "{\"m\":2}");
  EXPECT_EQ(store_->GetFit(sweep, "omega_c", "A=9,f=9").status().code(), StatusCode::kNotFound);

  EXPECT_EQ(store_->UpsertFit(sweep, "omega_c", "", "{}").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->UpsertFit(sweep, "model", "A=1", "{}").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->UpsertFit(sweep, "other", "", "{}").status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(store_->UpsertFit("sweep-000000000000", "model", "", "{}").status().code(),
            StatusCode::kNotFound);
  EXPECT_TRUE(store_->ListFits("sweep-000000000000")->empty());
}

// The onset fit (kind "onset", one per forcing) is stored beside the hinge fit of
// the same forcing and read back as written.
TEST_F(RunStoreTest, OnsetFitsBesideTheHingeFit) {
  std::string sweep = store_->CreateSweep("{}", "", {}, nullptr)->id;
  const std::string key = "A=1e-06,f=120";
  const std::string text =
      R"({"rule":"strict","combined":{"outcome":"between","low_rpm":3.25,"high_rpm":3.375}})";
  ASSERT_TRUE(store_->UpsertFit(sweep, "omega_c", key, "{\"omega_c\":4}").ok());
  StatusOr<FitRecord> onset = store_->UpsertFit(sweep, "onset", key, text);
  ASSERT_TRUE(onset.ok()) << onset.status().ToString();
  StatusOr<FitRecord> got = store_->GetFit(sweep, "onset", key);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->result_json, text);
  EXPECT_EQ(got->kind, "onset");
  EXPECT_EQ(store_->GetFit(sweep, "omega_c", key)->result_json, "{\"omega_c\":4}");
  StatusOr<std::vector<FitRecord>> fits = store_->ListFits(sweep);
  ASSERT_EQ(fits->size(), 2u);
  EXPECT_EQ((*fits)[0].kind, "omega_c");
  EXPECT_EQ((*fits)[1].kind, "onset");
  EXPECT_EQ(store_->UpsertFit(sweep, "onset", "", "{}").status().code(),
            StatusCode::kInvalidArgument);
}

// Points added to a running sweep are queued runs of the sweep with the given
// indices and the sweep's owner; an index already taken is skipped; a finished
// sweep takes none.
TEST_F(RunStoreTest, AddSweepPointsQueuesNewPointsOnce) {
  StatusOr<SweepRecord> sweep =
      store_->CreateSweep("{}", "", {"{\"p\":0}", "{\"p\":1}"}, nullptr, "dana");
  ASSERT_TRUE(sweep.ok());
  StatusOr<std::vector<RunRecord>> added = store_->AddSweepPoints(
      sweep->id, {{5, "{\"p\":5}", "s/a/3.5"}, {1, "{\"dup\":1}", ""}, {9, "{\"p\":9}", ""}});
  ASSERT_TRUE(added.ok()) << added.status().ToString();
  ASSERT_EQ(added->size(), 2u);
  EXPECT_EQ((*added)[0].sweep_point, 5);
  EXPECT_EQ((*added)[0].owner, "dana");
  EXPECT_EQ((*added)[0].name, "s/a/3.5");
  EXPECT_EQ((*added)[0].state, RunState::kQueued);
  EXPECT_EQ((*added)[1].sweep_point, 9);
  StatusOr<std::vector<RunRecord>> runs = store_->ListSweepRuns(sweep->id);
  ASSERT_EQ(runs->size(), 4u);
  EXPECT_EQ((*runs)[1].scene_json, "{\"p\":1}");  // not replaced
  EXPECT_EQ((*runs)[2].sweep_point, 5);
  EXPECT_TRUE(store_->AddSweepPoints(sweep->id, {{5, "{}", ""}})->empty());
  ASSERT_TRUE(store_->UpdateSweepState(sweep->id, RunState::kCancelled, "").ok());
  EXPECT_EQ(store_->AddSweepPoints(sweep->id, {{7, "{}", ""}}).status().code(),
            StatusCode::kFailedPrecondition);
  EXPECT_EQ(store_->AddSweepPoints("sweep-000000000000", {}).status().code(),
            StatusCode::kNotFound);
}

TEST(RunStoreOpenTest, MoreReadingThreadsThanReaderConnections) {
  TempDir dir;
  RunStore::Options options;
  options.max_readers = 1;
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir.File("pool.db"), options);
  ASSERT_TRUE(store.ok());
  StatusOr<RunRecord> run = (*store)->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(run.ok());
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 6; ++t) {
    threads.emplace_back([&] {
      for (int i = 0; i < 100; ++i) {
        if (!(*store)->GetRun(run->id).ok()) ++failures;
        if ((*store)->CountRuns(std::nullopt) != 1) ++failures;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
}

TEST(RunStoreOpenTest, RealClockIsUnixSeconds) {
  TempDir dir;
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir.File("clock.db"));
  ASSERT_TRUE(store.ok());
  StatusOr<RunRecord> run = (*store)->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(run.ok());
  EXPECT_GT(run->created_at, 1.7e9);  // after 2023
  EXPECT_LT(run->created_at, 4.1e9);
}

TEST(RunStoreOpenTest, NotADatabaseFails) {
  TempDir dir;
  {
    FILE* f = fopen(dir.File("x.db").c_str(), "w");
    ASSERT_NE(f, nullptr);
    for (int i = 0; i < 100; ++i) fputs("definitely not sqlite\n", f);
    fclose(f);
  }
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir.File("x.db"));
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss);
}

}  // namespace
}  // namespace drum::storage
