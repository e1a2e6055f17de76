// Crash safety: a child process writes to the store in a loop and is SIGKILLed at a
// random moment; everything it was told was committed must be there, whole.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstring>
#include <memory>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "engine/sample.h"
#include "storage/database.h"
#include "storage/run_store.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using drum::engine::Sample;
using testing::TempDir;

constexpr int64_t kBatch = 64;

std::vector<Sample> Batch(int64_t k) {
  std::vector<Sample> batch;
  for (int64_t i = k * kBatch; i < (k + 1) * kBatch; ++i) {
    Sample s;
    s.index = i;
    s.time = 0.001 * static_cast<double>(i);
    s.step = 100 * i;
    s.kinetic_translational = 1e-6 + 1e-9 * static_cast<double>(i);
    s.surface_angle = static_cast<double>(i % 90);
    batch.push_back(s);
  }
  return batch;
}

bool WriteAll(int fd, const void* data, size_t size) {
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    ssize_t n = write(fd, p, size);
    if (n < 0) return false;
    p += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

// Child body: never returns. Reports k on the pipe after batch k and run "req-k"
// were both committed (the calls returned OK).
[[noreturn]] void ChildLoop(const std::string& path, const std::string& run_id, int fd) {
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  if (!store.ok()) _exit(2);
  for (int64_t k = 0;; ++k) {
    if (!(*store)->AppendSamples(run_id, Batch(k)).ok()) _exit(3);
    if (!(*store)
             ->CreateRun("{\"k\":" + std::to_string(k) + "}", "req-" + std::to_string(k), "", -1,
                         nullptr)
             .ok()) {
      _exit(4);
    }
    if (!(*store)->UpdateProgress(run_id, static_cast<double>(k), 1e9, 1, 1, "rotating").ok()) {
      _exit(5);
    }
    if (!WriteAll(fd, &k, sizeof(k))) _exit(6);
  }
}

class CrashTest : public ::testing::TestWithParam<int> {};

TEST_P(CrashTest, KillNineLosesNothingCommitted) {
  TempDir dir;
  ASSERT_TRUE(dir.ok());
  const std::string path = dir.File("crash.db");
  std::string run_id;
  {
    StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
    ASSERT_TRUE(store.ok());
    StatusOr<RunRecord> run = (*store)->CreateRun("{}", "", "", -1, nullptr);
    ASSERT_TRUE(run.ok());
    run_id = run->id;
    ASSERT_TRUE((*store)->ClaimNextQueued("child").ok());
  }  // closed before fork: the child inherits no SQLite connection

  std::mt19937 rng(static_cast<unsigned>(GetParam()) * 7919u + 17u);
  const int delay_ms = std::uniform_int_distribution<int>(30, 400)(rng);

  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    close(fds[0]);
    ChildLoop(path, run_id, fds[1]);
  }
  close(fds[1]);
  // The kill comes delay_ms after the child's first commit (not after the
  // fork), so a loaded machine that is slow to start the child still tests a
  // kill in the middle of its writes.
  std::vector<int64_t> reported;
  int64_t first = 0;
  if (read(fds[0], &first, sizeof(first)) == static_cast<ssize_t>(sizeof(first)))
    reported.push_back(first);
  std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
  ASSERT_EQ(kill(pid, SIGKILL), 0);
  int wstatus = 0;
  ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
  ASSERT_TRUE(WIFSIGNALED(wstatus)) << "child exited early with status " << WEXITSTATUS(wstatus);
  ASSERT_EQ(WTERMSIG(wstatus), SIGKILL);

  // Every complete report; a torn last write (killed mid-write) is dropped.
  int64_t k = 0;
  while (read(fds[0], &k, sizeof(k)) == static_cast<ssize_t>(sizeof(k))) reported.push_back(k);
  close(fds[0]);
  ASSERT_FALSE(reported.empty()) << "child committed nothing in " << delay_ms << " ms";
  RecordProperty("kill_after_ms", delay_ms);
  RecordProperty("batches_reported", static_cast<int>(reported.size()));

  {
    StatusOr<Database> db = Database::Open(path);
    ASSERT_TRUE(db.ok()) << db.status().ToString();
    EXPECT_EQ(*db->QueryText("PRAGMA integrity_check"), "ok");
    EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM pragma_foreign_key_check"), 0);
  }
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  const int64_t last = reported.back();
  const int64_t count = (*store)->SampleCount(run_id);
  // All reported batches, plus at most the one committed before its report was sent.
  EXPECT_GE(count, (last + 1) * kBatch);
  EXPECT_LE(count, (last + 2) * kBatch);
  EXPECT_EQ(count % kBatch, 0) << "a partial batch was stored";
  StatusOr<std::vector<Sample>> samples = (*store)->ReadSamples(run_id, 0, 0);
  ASSERT_TRUE(samples.ok());
  ASSERT_EQ(static_cast<int64_t>(samples->size()), count);
  for (int64_t i = 0; i < count; ++i) {
    ASSERT_EQ((*samples)[i].index, i);
    ASSERT_EQ((*samples)[i].step, 100 * i);
  }
  for (int64_t r : reported) {
    bool created = true;
    StatusOr<RunRecord> run =
        (*store)->CreateRun("{}", "req-" + std::to_string(r), "", -1, &created);
    ASSERT_TRUE(run.ok());
    EXPECT_FALSE(created) << "run req-" << r << " was reported committed but is missing";
    EXPECT_EQ(run->scene_json, "{\"k\":" + std::to_string(r) + "}");
  }
  StatusOr<RunRecord> progress = (*store)->GetRun(run_id);
  ASSERT_TRUE(progress.ok());
  EXPECT_GE(progress->progress_sim_time, static_cast<double>(last));
  // And the run the child held is requeued on "restart".
  StatusOr<RequeueReport> requeued = (*store)->RequeueInterrupted();
  ASSERT_TRUE(requeued.ok());
  EXPECT_EQ(requeued->requeued, std::vector<std::string>{run_id});
}

INSTANTIATE_TEST_SUITE_P(RandomKillMoments, CrashTest, ::testing::Range(0, 6));

}  // namespace
}  // namespace drum::storage
