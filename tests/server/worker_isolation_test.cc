// Engines run in worker processes, not in the daemon: a worker that
// crashes ends only its run, FAILED with the signal named; the daemon and the
// run beside it go on; a daemon killed with SIGKILL leaves no engine behind.
// Plus the WorkerSession rules (one worker per attempt, the secret) in-process.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/types.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "drum/v1/worker_service.grpc.pb.h"
#include "server/exec/run_hub.h"
#include "server/exec/worker_session.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using RunMsg = drum::v1::Run;

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

// The /proc entries of `parent`'s children whose command line holds `needle`.
std::vector<pid_t> ChildrenWith(pid_t parent, const std::string& needle) {
  std::vector<pid_t> out;
  for (const auto& entry : std::filesystem::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream status(entry.path() / "status");
    std::string line;
    pid_t ppid = -1;
    while (std::getline(status, line)) {
      if (line.rfind("PPid:", 0) == 0) ppid = std::stoi(line.substr(5));
    }
    if (ppid != parent) continue;
    std::ifstream cmd(entry.path() / "cmdline");
    std::stringstream text;
    text << cmd.rdbuf();
    std::string args = text.str();
    for (char& c : args) c = c == '\0' ? ' ' : c;
    if (args.find(needle) != std::string::npos) out.push_back(std::stoi(name));
  }
  return out;
}

bool ProcessExists(pid_t pid) { return std::filesystem::exists("/proc/" + std::to_string(pid)); }

class WorkerIsolationTest : public ::testing::Test {
 protected:
  void StartDaemon(const std::string& workers = "2") {
    daemon_ = std::make_unique<DaemonProcess>(dir_.path(),
                                              std::vector<std::string>{"--workers", workers});
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }
  DrumClient Client() {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = 10;
    return DrumClient(o);
  }
  RunMsg Create(const nlohmann::json& scene) {
    drum::v1::CreateRunRequest request;
    request.set_scene_json(scene.dump());
    StatusOr<RunMsg> run = Client().CreateRun(request);
    EXPECT_TRUE(run.ok()) << run.status().ToString();
    return run.ok() ? *run : RunMsg();
  }
  RunMsg WaitFor(const std::string& id, const std::function<bool(const RunMsg&)>& pred,
                 double seconds = 60) {
    const auto start = std::chrono::steady_clock::now();
    RunMsg last;
    while (SecondsSince(start) < seconds) {
      StatusOr<RunMsg> r = Client().GetRun(id);
      if (r.ok()) {
        last = *r;
        if (pred(last)) return last;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return last;
  }
  static bool Terminal(const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_SUCCEEDED || r.state() == drum::v1::RUN_STATE_FAILED ||
           r.state() == drum::v1::RUN_STATE_CANCELLED;
  }
  static bool Streaming(const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(WorkerIsolationTest, AWorkerKilledBySigsegvFailsOnlyItsRunAndTheDaemonStaysUp) {
  StartDaemon();
  // Two runs, one per worker.
  RunMsg victim = Create(TinyScene(30.0, 0.01));  // killed long before its end
  RunMsg innocent = Create(TinyScene(3.0, 0.01));
  ASSERT_TRUE(Streaming(WaitFor(victim.id(), Streaming)));
  ASSERT_TRUE(Streaming(WaitFor(innocent.id(), Streaming)));

  // The engine runs in a child process of the daemon, one per run.
  std::vector<pid_t> victim_workers = ChildrenWith(daemon_->pid(), "--run " + victim.id());
  ASSERT_EQ(victim_workers.size(), 1u) << "one worker process per running run";
  ASSERT_EQ(ChildrenWith(daemon_->pid(), "--run " + innocent.id()).size(), 1u);
  ASSERT_EQ(kill(victim_workers[0], SIGSEGV), 0);

  RunMsg failed = WaitFor(victim.id(), Terminal);
  EXPECT_EQ(failed.state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_NE(failed.failure_reason().find("SIGSEGV"), std::string::npos) << failed.failure_reason();
  EXPECT_EQ(failed.interruptions(), 0) << "a worker's crash is not a daemon interruption";
  RunMsg other = WaitFor(innocent.id(), Terminal);
  EXPECT_EQ(other.state(), drum::v1::RUN_STATE_SUCCEEDED) << other.failure_reason();
  EXPECT_EQ(other.attempts(), 1) << "the run beside it was not restarted";
  EXPECT_EQ(other.sample_count(), 300);
  EXPECT_TRUE(daemon_->running());
  EXPECT_TRUE(daemon_->WaitServing(5));
  // The daemon goes on taking work.
  RunMsg after = Create(TinyScene(0.1, 0.01));
  EXPECT_EQ(WaitFor(after.id(), Terminal).state(), drum::v1::RUN_STATE_SUCCEEDED);
}

TEST_F(WorkerIsolationTest, KillNineOfTheDaemonLeavesNoEngineRunning) {
  StartDaemon();
  RunMsg run = Create(TinyScene(30.0, 0.01));
  ASSERT_TRUE(Streaming(WaitFor(run.id(), Streaming)));
  std::vector<pid_t> workers = ChildrenWith(daemon_->pid(), "--run " + run.id());
  ASSERT_EQ(workers.size(), 1u);
  daemon_->Signal(SIGKILL);
  EXPECT_EQ(daemon_->Wait(10), 128 + SIGKILL);
  const auto start = std::chrono::steady_clock::now();
  while (ProcessExists(workers[0]) && SecondsSince(start) < 10) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // Reaped by init, or a zombie at most: never still computing.
  bool alive = false;
  if (ProcessExists(workers[0])) {
    std::ifstream status("/proc/" + std::to_string(workers[0]) + "/status");
    std::string line;
    while (std::getline(status, line)) {
      if (line.rfind("State:", 0) == 0) alive = line.find('Z') == std::string::npos;
    }
  }
  EXPECT_FALSE(alive) << "worker " << workers[0] << " outlived its daemon";
  // The restarted daemon takes the run up again (an interruption of that run).
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20));
  RunMsg again = WaitFor(run.id(), [](const RunMsg& r) { return r.attempts() == 2; });
  EXPECT_EQ(again.interruptions(), 1);
  ASSERT_TRUE(Client().CancelRun(run.id()).ok());
}

// A symlink planted at <snapshots>/<run id> by another user of a shared
// snapshots folder is not followed: the run fails and nothing is written
// through the link.
TEST_F(WorkerIsolationTest, APlantedSymlinkAtTheRunsSnapshotFolderIsNotFollowed) {
  StartDaemon("1");
  RunMsg blocker = Create(TinyScene(30.0, 0.01));
  ASSERT_TRUE(Streaming(WaitFor(blocker.id(), Streaming)));
  nlohmann::json scene = TinyScene(0.05, 0.01);
  scene["output"]["snapshot_interval"] = 0.01;
  RunMsg target = Create(scene);
  const std::filesystem::path root =
      std::filesystem::path(daemon_->store()).parent_path() / "snapshots";
  const std::filesystem::path elsewhere = dir_.File("elsewhere");
  std::filesystem::create_directories(root);
  std::filesystem::create_directories(elsewhere);
  std::filesystem::create_directory_symlink(elsewhere, root / target.id());
  ASSERT_TRUE(Client().CancelRun(blocker.id()).ok());
  RunMsg ended = WaitFor(target.id(), Terminal);
  EXPECT_EQ(ended.state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_NE(ended.failure_reason().find("symbolic link"), std::string::npos)
      << ended.failure_reason();
  EXPECT_TRUE(std::filesystem::is_empty(elsewhere)) << "nothing written through the link";
}

// ---- WorkerSession (in-process) ----

class WorkerSessionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto opened = storage::RunStore::Open(dir_.File("s.db"));
    ASSERT_TRUE(opened.ok()) << opened.status().ToString();
    store_ = std::move(*opened);
    auto run = store_->CreateRun(TinyScene(0.1, 0.01).dump(), "", "", -1, nullptr);
    ASSERT_TRUE(run.ok());
    hub_ = std::make_unique<server::RunHub>(store_.get());
    attempt_ = std::make_unique<server::RunAttempt>(store_.get(), hub_.get(), *run,
                                                    server::RunAttempt::Options());
    assignment_.set_scene_json("{}");
  }
  TempDir dir_;
  std::unique_ptr<storage::RunStore> store_;
  std::unique_ptr<server::RunHub> hub_;
  std::unique_ptr<server::RunAttempt> attempt_;
  drum::v1::WorkAssignment assignment_;
};

TEST_F(WorkerSessionTest, OnlyItsSecretMatches) {
  const std::string secret = server::NewWorkerSecret();
  EXPECT_EQ(secret.size(), 32u);
  EXPECT_NE(secret, server::NewWorkerSecret()) << "fresh per attempt";
  server::WorkerSession session(secret, attempt_.get(), assignment_);
  EXPECT_TRUE(session.SecretMatches(secret));
  std::string wrong = secret;
  wrong[31] = wrong[31] == '0' ? '1' : '0';
  EXPECT_FALSE(session.SecretMatches(wrong));
  EXPECT_FALSE(session.SecretMatches(""));
  EXPECT_FALSE(session.SecretMatches(secret + "0"));
}

TEST_F(WorkerSessionTest, ASecondWorkerForTheSameAttemptIsRefusedAndAStopWaitsForTheWorker) {
  server::WorkerSession session("s", attempt_.get(), assignment_);
  session.RequestStop(/*checkpoint=*/true);
  std::vector<drum::v1::DaemonMessage> sent;
  ASSERT_TRUE(session.Attach([&](const drum::v1::DaemonMessage& m) {
    sent.push_back(m);
    return true;
  }));
  ASSERT_EQ(sent.size(), 2u) << "the assignment, then the stop asked before the worker attached";
  EXPECT_TRUE(sent[0].has_assignment());
  ASSERT_TRUE(sent[1].has_stop());
  EXPECT_TRUE(sent[1].stop().checkpoint());
  // A job that reports twice: the second Work call for this attempt is refused.
  EXPECT_FALSE(session.Attach([](const drum::v1::DaemonMessage&) { return true; }));
  // A cancel wins over the drain's checkpoint request.
  session.RequestStop(/*checkpoint=*/false);
  ASSERT_EQ(sent.size(), 3u);
  EXPECT_FALSE(sent[2].stop().checkpoint());
  drum::v1::WorkerResult result;
  result.set_status_code(static_cast<int>(StatusCode::kCancelled));
  session.SetResult(result);
  session.Detach();
  std::optional<drum::v1::WorkerResult> got = session.Close(1.0);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->status_code(), static_cast<int>(StatusCode::kCancelled));
  EXPECT_FALSE(session.Send(drum::v1::DaemonMessage())) << "nothing is sent after the stream ended";
}

TEST_F(WorkerSessionTest, AClosedSessionRefusesALateWorker) {
  server::WorkerSession session("s", attempt_.get(), assignment_);
  EXPECT_FALSE(session.Close(0.01).has_value());
  EXPECT_FALSE(session.Attach([](const drum::v1::DaemonMessage&) { return true; }));
  EXPECT_FALSE(session.ever_attached());
}

}  // namespace
}  // namespace drum::server_test

namespace drum::server_test {
namespace {

int64_t ThreadsOf(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("Threads:", 0) == 0) return std::stoll(line.substr(8));
  }
  return -1;
}

// The worker channel is not on the public listener, and 2000 bare Work streams
// on --worker-listen (no hello) leave the daemon's thread count bounded: the
// unauthenticated calls are capped and each is closed within a second.
TEST(WorkerChannelTest, NotOnThePublicListenerAndBareStreamsDoNotGrowTheThreads) {
  TempDir dir;
  const int worker_port = FreePort();
  const std::string worker_address = "127.0.0.1:" + std::to_string(worker_port);
  DaemonProcess daemon(dir.path(), {"--workers", "1", "--worker-listen", worker_address});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(60)) << daemon.Log();

  auto public_channel = grpc::CreateChannel(daemon.address(), grpc::InsecureChannelCredentials());
  auto public_stub = drum::v1::WorkerService::NewStub(public_channel);
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto stream = public_stub->Work(&context);
    drum::v1::WorkerMessage hello;
    hello.mutable_hello()->set_run_id("run-000000000000");
    stream->Write(hello);
    stream->WritesDone();
    drum::v1::DaemonMessage m;
    while (stream->Read(&m)) {
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNIMPLEMENTED);
  }

  const int64_t before = ThreadsOf(daemon.pid());
  auto channel = grpc::CreateChannel(worker_address, grpc::InsecureChannelCredentials());
  auto stub = drum::v1::WorkerService::NewStub(channel);
  constexpr int kStreams = 2000;
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<
      std::unique_ptr<grpc::ClientReaderWriter<drum::v1::WorkerMessage, drum::v1::DaemonMessage>>>
      streams;
  int64_t peak = before;
  for (int i = 0; i < kStreams; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    contexts.back()->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    streams.push_back(stub->Work(contexts.back().get()));
    if (i % 100 == 0) peak = std::max(peak, ThreadsOf(daemon.pid()));
  }
  peak = std::max(peak, ThreadsOf(daemon.pid()));
  // Every stream ends (refused or cancelled) without this side doing anything.
  int ended = 0;
  for (auto& stream : streams) {
    drum::v1::DaemonMessage m;
    while (stream->Read(&m)) {
    }
    const grpc::Status s = stream->Finish();
    ended += s.ok() ? 0 : 1;
    peak = std::max(peak, ThreadsOf(daemon.pid()));
  }
  EXPECT_EQ(ended, kStreams);
  // The bound: the synchronous worker server's threads are capped by its
  // ResourceQuota, but gRPC's pollers and streams closing while others open
  // add more (peaks of +88 to +289 seen here); without the separate, capped
  // server the daemon grew by one thread per stream (+2000).
  EXPECT_LE(peak - before, 400) << "threads " << before << " -> " << peak;
  std::printf("%d bare Work streams: daemon threads %lld -> peak %lld\n", kStreams,
              static_cast<long long>(before), static_cast<long long>(peak));
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(60), 0);
}

}  // namespace
}  // namespace drum::server_test
