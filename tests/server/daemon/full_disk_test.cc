// A full disk under the store (a small tmpfs, mounted for the test; it needs
// CAP_SYS_ADMIN and skips without it): samples that cannot be stored stop the
// worker, the run ends FAILED ("storage: ...") once space returns and never
// stays RUNNING without a worker, the daemon's memory stays bounded meanwhile,
// and a restart on the full disk serves reads and refuses writes naming the disk.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using RunMsg = drum::v1::Run;

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// A value from /proc/PID/status ("VmRSS", in kB; "Threads"); -1 if absent.
int64_t ProcStatus(pid_t pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::stoll(line.substr(key.size() + 1));
  }
  return -1;
}

// Children of `parent` (their pids), from /proc.
int CountChildren(pid_t parent) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    if (ProcStatus(std::stoi(name), "PPid") == parent) ++n;
  }
  return n;
}

// A tmpfs of `megabytes` at `dir`, unmounted on destruction.
class SmallDisk {
 public:
  SmallDisk(const std::string& dir, int megabytes) : dir_(dir) {
    std::filesystem::create_directories(dir);
    const std::string options = "size=" + std::to_string(megabytes) + "m,mode=0700";
    mounted_ = ::mount("tmpfs", dir.c_str(), "tmpfs", 0, options.c_str()) == 0;
    error_ = mounted_ ? "" : std::strerror(errno);
  }
  ~SmallDisk() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }
  // Writes <dir>/filler until the disk is full.
  void Fill() {
    const int fd = ::open((dir_ + "/filler").c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
    ASSERT_GE(fd, 0);
    std::vector<char> block(4096, 'x');
    while (::write(fd, block.data(), block.size()) > 0) {
    }
    ::close(fd);
  }
  void Free() { std::filesystem::remove(dir_ + "/filler"); }

 private:
  const std::string dir_;
  bool mounted_ = false;
  std::string error_;
};

class FullDiskTest : public ::testing::Test {
 protected:
  void SetUp() override {
    disk_ = std::make_unique<SmallDisk>(dir_.path() + "/disk", 8);
    if (!disk_->mounted()) GTEST_SKIP() << "cannot mount a tmpfs: " << disk_->error();
  }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
    daemon_.reset();  // kills the daemon before the disk goes
  }
  DrumClient Client() {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = 30;
    return DrumClient(o);
  }
  // Polls GetRun until `pred` holds (or `seconds`); the last record seen.
  RunMsg WaitFor(const std::string& id, const std::function<bool(const RunMsg&)>& pred,
                 double seconds = 120) {
    const auto start = std::chrono::steady_clock::now();
    RunMsg last;
    while (SecondsSince(start) < seconds) {
      StatusOr<RunMsg> r = Client().GetRun(id);
      if (r.ok()) {
        last = *r;
        if (pred(last)) return last;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return last;
  }
  bool WaitForLog(const std::string& text, double seconds = 120) {
    const auto start = std::chrono::steady_clock::now();
    while (SecondsSince(start) < seconds) {
      if (daemon_->Log().find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  }

  TempDir dir_;
  std::unique_ptr<SmallDisk> disk_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(FullDiskTest, UnstorableSamplesStopTheWorkerAndTheRunEndsFailedOnceSpaceReturns) {
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--checkpoint-interval", "0"});
  daemon_->set_store(dir_.path() + "/disk/drumsim.db");
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(60)) << daemon_->Log();
  // Many small samples: the worker streams them as fast as the engine makes them.
  drum::v1::CreateRunRequest request;
  request.set_scene_json(TinyScene(1000, 0.001).dump());
  StatusOr<RunMsg> run = Client().CreateRun(request);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  RunMsg running = WaitFor(run->id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
  });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING) << daemon_->Log();
  const int64_t rss_before = ProcStatus(daemon_->pid(), "VmRSS");
  disk_->Fill();

  // The store refuses a batch; the worker is stopped; the final state waits for space.
  ASSERT_TRUE(WaitForLog("cannot store samples")) << daemon_->Log();
  ASSERT_TRUE(WaitForLog("until space returns")) << daemon_->Log();
  EXPECT_EQ(CountChildren(daemon_->pid()), 0) << "the worker must be stopped";
  // While the disk stays full nothing grows: the worker is gone, no sample is kept.
  const int64_t rss_full = ProcStatus(daemon_->pid(), "VmRSS");
  EXPECT_LT(rss_full - rss_before, 64 * 1024) << "kB: " << rss_before << " -> " << rss_full;
  StatusOr<RunMsg> refused_create = Client().CreateRun(request);
  EXPECT_EQ(refused_create.status().code(), StatusCode::kResourceExhausted)
      << refused_create.status().ToString();
  EXPECT_NE(refused_create.status().message().find("disk"), std::string::npos)
      << refused_create.status().ToString();

  disk_->Free();
  RunMsg failed =
      WaitFor(run->id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_FAILED; });
  ASSERT_EQ(failed.state(), drum::v1::RUN_STATE_FAILED) << daemon_->Log();
  EXPECT_EQ(failed.failure_reason().rfind("storage: ", 0), 0u) << failed.failure_reason();
  EXPECT_NE(failed.failure_reason().find("disk"), std::string::npos) << failed.failure_reason();
  EXPECT_LT(ProcStatus(daemon_->pid(), "VmRSS") - rss_before, 64 * 1024);
  // Writes work again.
  StatusOr<RunMsg> after = Client().CreateRun(request);
  EXPECT_TRUE(after.ok()) << after.status().ToString();
  ASSERT_TRUE(Client().CancelRun(after->id()).ok());
}

TEST_F(FullDiskTest, RestartOnAFullDiskServesReadsAndRefusesWritesNamingTheDisk) {
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--checkpoint-interval", "0"});
  daemon_->set_store(dir_.path() + "/disk/drumsim.db");
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(60)) << daemon_->Log();
  drum::v1::CreateRunRequest request;
  request.set_scene_json(TinyScene(1000, 0.01).dump());
  StatusOr<RunMsg> run = Client().CreateRun(request);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  StatusOr<RunMsg> queued = Client().CreateRun(request);
  ASSERT_TRUE(queued.ok()) << queued.status().ToString();
  WaitFor(run->id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
  });
  daemon_->Signal(SIGKILL);  // the run is left RUNNING in the store
  ASSERT_EQ(daemon_->Wait(30), 128 + SIGKILL);
  disk_->Fill();

  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(60)) << "a full disk must not stop the daemon\n"
                                        << daemon_->Log();
  StatusOr<RunMsg> read = Client().GetRun(queued->id());
  ASSERT_TRUE(read.ok()) << read.status().ToString();
  EXPECT_EQ(read->state(), drum::v1::RUN_STATE_QUEUED);
  drum::v1::ListRunsRequest list;
  EXPECT_TRUE(Client().ListRuns(list).ok());
  StatusOr<RunMsg> refused = Client().CreateRun(request);
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted) << refused.status().ToString();
  EXPECT_NE(refused.status().message().find("disk"), std::string::npos)
      << refused.status().ToString();
  EXPECT_EQ(CountChildren(daemon_->pid()), 0) << "no run starts on a full disk";

  // Space returns: the interrupted run is requeued and runs again.
  disk_->Free();
  RunMsg again = WaitFor(run->id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.attempts() == 2;
  });
  EXPECT_EQ(again.attempts(), 2) << daemon_->Log();
  EXPECT_EQ(again.interruptions(), 1);
  ASSERT_TRUE(Client().CancelRun(run->id()).ok());
  ASSERT_TRUE(Client().CancelRun(queued->id()).ok());
}

}  // namespace
}  // namespace drum::server_test
