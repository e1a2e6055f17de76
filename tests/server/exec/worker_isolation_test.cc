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
#include <utility>
#include <vector>

#include "client/drum_client.h"
#include "convert/work_assignment.h"
#include "drum/v1/worker_service.grpc.pb.h"
#include "server/exec/run_hub.h"
#include "server/exec/worker_service.h"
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
    while (SecondsSince(start) < Patience(seconds)) {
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

// ---- WorkerService (in-process, over a loopback TCP port) ----

using WorkStream = grpc::ClientReaderWriter<drum::v1::WorkerMessage, drum::v1::DaemonMessage>;
using Metadata = std::vector<std::pair<std::string, std::string>>;

class WorkerServiceTest : public WorkerSessionTest {
 protected:
  void TearDown() override {
    if (server_) {
      server_->Shutdown(std::chrono::system_clock::now());
      server_->Wait();
    }
  }
  // Serves a WorkerService on a loopback TCP port and a unix socket.
  void StartServer(server::WorkerServiceOptions options = server::WorkerServiceOptions()) {
    service_ = std::make_unique<server::WorkerService>(&sessions_, nullptr, options);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.AddListeningPort("unix:" + dir_.File("w.sock"), grpc::InsecureServerCredentials());
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_TRUE(server_ != nullptr && port_ != 0);
    stub_ = drum::v1::WorkerService::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(port_), grpc::InsecureChannelCredentials()));
    unix_stub_ = drum::v1::WorkerService::NewStub(
        grpc::CreateChannel("unix:" + dir_.File("w.sock"), grpc::InsecureChannelCredentials()));
  }
  // A call with `metadata`; its own deadline (`seconds`) is by default far
  // beyond the service's hello deadline.
  static std::unique_ptr<grpc::ClientContext> Context(const Metadata& metadata = {},
                                                      double seconds = 300) {
    auto context = std::make_unique<grpc::ClientContext>();
    context->set_deadline(std::chrono::system_clock::now() +
                          std::chrono::duration_cast<std::chrono::system_clock::duration>(
                              std::chrono::duration<double>(seconds)));
    for (const auto& [key, value] : metadata) context->AddMetadata(key, value);
    return context;
  }
  // The metadata of a worker of this attempt's run with `secret`.
  Metadata WorkerMetadata(const std::string& secret) const {
    return {{server::kWorkRunMetadataKey, attempt_->run().id},
            {server::kWorkSecretMetadataKey, secret}};
  }
  static grpc::Status Drain(WorkStream* stream) {
    drum::v1::DaemonMessage m;
    while (stream->Read(&m)) {
    }
    return stream->Finish();
  }
  // Polls `pred` until it holds or `seconds` pass (only a hang takes that long).
  static bool Eventually(const std::function<bool()>& pred, double seconds = 60) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    while (!pred()) {
      if (std::chrono::steady_clock::now() > end) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return true;
  }
  // Opens `n` calls on `stub` that carry this attempt's run and `secret` in
  // their metadata but send no hello; returns once the service counts them all.
  void OpenAdmitted(drum::v1::WorkerService::Stub* stub, int n, const std::string& secret) {
    const int before = service_->unauthenticated_streams();
    for (int i = 0; i < n; ++i) {
      admitted_contexts_.push_back(Context(WorkerMetadata(secret)));
      admitted_.push_back(stub->Work(admitted_contexts_.back().get()));
    }
    ASSERT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == before + n; }))
        << service_->unauthenticated_streams() << " counted, " << before + n << " expected";
  }
  // Cancels the calls OpenAdmitted opened; each ends CANCELLED.
  void CancelAdmitted() {
    for (auto& c : admitted_contexts_) c->TryCancel();
    for (auto& stream : admitted_)
      EXPECT_EQ(Drain(stream.get()).error_code(), grpc::StatusCode::CANCELLED);
    admitted_.clear();
    admitted_contexts_.clear();
  }
  std::shared_ptr<server::WorkerSession> OpenSession(const std::string& secret) {
    auto session = std::make_shared<server::WorkerSession>(secret, attempt_.get(), assignment_);
    sessions_.Add(session);
    return session;
  }
  drum::v1::WorkerMessage Hello(const std::string& secret) const {
    drum::v1::WorkerMessage hello;
    hello.mutable_hello()->set_run_id(attempt_->run().id);
    hello.mutable_hello()->set_secret(secret);
    hello.mutable_hello()->set_worker_name("test");
    return hello;
  }
  // A worker of this attempt on `stub`: metadata, hello, the assignment, a
  // result; the call ends OK.
  void AttachAndFinish(drum::v1::WorkerService::Stub* stub, const std::string& secret) {
    auto context = Context(WorkerMetadata(secret));
    std::unique_ptr<WorkStream> stream = stub->Work(context.get());
    ASSERT_TRUE(stream->Write(Hello(secret)));
    drum::v1::DaemonMessage m;
    ASSERT_TRUE(stream->Read(&m)) << "the worker was turned away: "
                                  << stream->Finish().error_message();
    EXPECT_TRUE(m.has_assignment());
    drum::v1::WorkerMessage result;
    result.mutable_result()->set_status_code(0);
    ASSERT_TRUE(stream->Write(result));
    const grpc::Status ended = Drain(stream.get());
    EXPECT_TRUE(ended.ok()) << ended.error_message();
  }

  server::WorkerSessions sessions_;
  std::unique_ptr<server::WorkerService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::unique_ptr<drum::v1::WorkerService::Stub> stub_, unix_stub_;
  std::vector<std::unique_ptr<grpc::ClientContext>> admitted_contexts_;
  std::vector<std::unique_ptr<WorkStream>> admitted_;
};

// A call that does not carry an open attempt's run and secret in its metadata
// is finished at once with PERMISSION_DENIED, before the service reads a
// message: these clients write nothing and still get that status, though the
// hello alarm is 600 s here (so nothing but that refusal can end them before
// their own deadline, which only a hang reaches). They take no place under the cap: with all but
// one place held by admitted calls, twice the cap of strangers, network and
// local, are all refused on their metadata (none RESOURCE_EXHAUSTED), and a
// worker with its secret still attaches in the last place.
TEST_F(WorkerServiceTest, CallsWithoutTheSecretInTheirMetadataAreRefusedBeforeAnyRead) {
  server::WorkerServiceOptions options;
  options.hello_seconds = 600;
  StartServer(options);
  const std::string secret = server::NewWorkerSecret();
  std::shared_ptr<server::WorkerSession> session = OpenSession(secret);
  const int cap = server::kMaxUnauthenticatedWorkStreams;
  OpenAdmitted(stub_.get(), cap - 1, secret);

  std::string wrong = secret;
  wrong[0] = wrong[0] == '0' ? '1' : '0';
  const std::string run = attempt_->run().id;
  using server::kWorkRunMetadataKey;
  using server::kWorkSecretMetadataKey;
  const std::vector<Metadata> strangers = {
      {},                                                             // bare
      {{kWorkRunMetadataKey, run}},                                   // no secret
      {{kWorkSecretMetadataKey, secret}},                             // no run
      {{kWorkRunMetadataKey, run}, {kWorkSecretMetadataKey, wrong}},  // a wrong secret
      {{kWorkRunMetadataKey, run}, {kWorkSecretMetadataKey, ""}},     // an empty secret
      {{kWorkRunMetadataKey, "run-000000000000"}, {kWorkSecretMetadataKey, secret}},  // no such run
      {{kWorkRunMetadataKey, run},
       {kWorkSecretMetadataKey, wrong},
       {kWorkSecretMetadataKey, secret}},  // two secrets
  };
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<WorkStream>> streams;
  const int n = 2 * cap + 8;
  for (int i = 0; i < n; ++i) {
    contexts.push_back(Context(strangers[i % strangers.size()], Patience(15)));
    // One in eight over the unix socket (the local kind, capped apart).
    streams.push_back((i % 8 == 0 ? unix_stub_ : stub_)->Work(contexts.back().get()));
  }
  int denied = 0;
  for (size_t i = 0; i < streams.size(); ++i) {
    const grpc::Status s = Drain(streams[i].get());
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED)
        << "stranger " << i << " (kind " << i % strangers.size() << "): " << s.error_code() << " "
        << s.error_message();
    EXPECT_NE(s.error_message().find("metadata"), std::string::npos) << s.error_message();
    denied += s.error_code() == grpc::StatusCode::PERMISSION_DENIED;
  }
  std::printf("%d strangers' Work calls, none writing: %d PERMISSION_DENIED\n", n, denied);
  EXPECT_EQ(service_->refused_at_cap(), 0) << "a stranger was counted against the cap";
  EXPECT_EQ(service_->unauthenticated_streams(), cap - 1);

  // The right run and secret: admitted into the cap's last place, attached.
  AttachAndFinish(stub_.get(), secret);
  EXPECT_EQ(service_->refused_at_cap(), 0);
  std::optional<drum::v1::WorkerResult> got = session->Close(30);
  EXPECT_TRUE(got.has_value());
  CancelAdmitted();
  EXPECT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == 0; }));
}

// An admitted call (its secret in the metadata) that sends no hello is ended
// by its hello alarm (1 s), not by this side's deadline (300 s), and is no
// longer counted.
TEST_F(WorkerServiceTest, AdmittedCallsWithoutAHelloEndAtTheirHelloDeadline) {
  StartServer();
  const std::string secret = server::NewWorkerSecret();
  std::shared_ptr<server::WorkerSession> session = OpenSession(secret);
  const auto opened = std::chrono::steady_clock::now();
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<std::unique_ptr<WorkStream>> streams;
  for (int i = 0; i < 16; ++i) {
    contexts.push_back(Context(WorkerMetadata(secret)));
    streams.push_back(stub_->Work(contexts.back().get()));
  }
  for (auto& stream : streams) {
    const grpc::Status s = Drain(stream.get());
    EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << s.error_message();
    EXPECT_NE(s.error_message().find("no valid hello"), std::string::npos) << s.error_message();
  }
  const double took = SecondsSince(opened);
  std::printf("16 admitted Work calls without a hello ended by their hello alarm after %.2f s\n",
              took);
  EXPECT_LT(took, 60.0) << "the calls waited for their own deadline";
  EXPECT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == 0; }));
  EXPECT_FALSE(session->ever_attached());
}

// At most kMaxUnauthenticatedWorkStreams admitted network calls without a
// hello are open at once: the next is RESOURCE_EXHAUSTED before anything is
// read. Local (unix socket) calls are capped apart: a local worker still
// attaches.
TEST_F(WorkerServiceTest, AdmittedCallsAreCappedApartForNetworkAndLocalCalls) {
  server::WorkerServiceOptions options;
  options.hello_seconds = 600;  // the cap stays full until this test ends the calls
  StartServer(options);
  const std::string secret = server::NewWorkerSecret();
  std::shared_ptr<server::WorkerSession> session = OpenSession(secret);
  OpenAdmitted(stub_.get(), server::kMaxUnauthenticatedWorkStreams, secret);
  auto extra_context = Context(WorkerMetadata(secret));
  std::unique_ptr<WorkStream> extra = stub_->Work(extra_context.get());
  const grpc::Status refused = Drain(extra.get());
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused.error_message();
  EXPECT_EQ(service_->refused_at_cap(), 1);

  AttachAndFinish(unix_stub_.get(), secret);
  EXPECT_EQ(service_->refused_at_cap(), 1);
  CancelAdmitted();
  EXPECT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == 0; }));
}

// A real worker process (DRUMSIMD_PATH worker) that the full cap turns away
// tries again, and attaches once the cap has room: its result reaches the
// session, so the worker sends its run and secret in the call's metadata.
// (The scene is not JSON: the worker reports that at once.)
TEST_F(WorkerServiceTest, AWorkerTurnedAwayByAFullCapTriesAgain) {
  server::WorkerServiceOptions options;
  options.hello_seconds = 600;
  StartServer(options);
  const std::string secret = server::NewWorkerSecret();
  drum::v1::WorkAssignment assignment;
  assignment.set_scene_json("not json");
  auto session = std::make_shared<server::WorkerSession>(secret, attempt_.get(), assignment);
  sessions_.Add(session);
  OpenAdmitted(stub_.get(), server::kMaxUnauthenticatedWorkStreams, secret);
  CommandResult worker;
  std::thread worker_thread([&] {
    worker = RunCommand("DRUMSIM_WORKER_SECRET=" + secret + " " + std::string(DRUMSIMD_PATH) +
                        " worker --server 127.0.0.1:" + std::to_string(port_) + " --run " +
                        attempt_->run().id);
  });
  // The worker has been turned away at least once; now the admitted calls go.
  const bool turned_away = Eventually([&] { return service_->refused_at_cap() >= 1; }, 120);
  for (auto& c : admitted_contexts_) c->TryCancel();
  worker_thread.join();
  ASSERT_TRUE(turned_away);
  EXPECT_EQ(worker.code, 0) << worker.output;
  EXPECT_NE(worker.output.find("the daemon is busy"), std::string::npos) << worker.output;
  std::optional<drum::v1::WorkerResult> got = session->Close(60);
  ASSERT_TRUE(got.has_value()) << worker.output;
  EXPECT_NE(got->status_code(), 0) << "the scene is not JSON";
}

// A worker that names a run id or secret gRPC metadata cannot carry is a
// usage error (exit 2), not a crash of the worker.
TEST(WorkerMainTest, ARunIdOrSecretMetadataCannotCarryIsAUsageError) {
  for (const std::string& env : {std::string("DRUMSIM_WORKER_SECRET='a b'"),
                                 std::string("DRUMSIM_WORKER_SECRET=\"$(printf 'a\\001')\"")}) {
    CommandResult worker = RunCommand(env + " " + std::string(DRUMSIMD_PATH) +
                                      " worker --server 127.0.0.1:1 --run run-000000000001");
    EXPECT_EQ(worker.code, 2) << env << ": " << worker.output;
    EXPECT_NE(worker.output.find("printable ASCII"), std::string::npos) << worker.output;
  }
  CommandResult worker = RunCommand("DRUMSIM_WORKER_SECRET=abc " + std::string(DRUMSIMD_PATH) +
                                    " worker --server 127.0.0.1:1 --run 'run 1'");
  EXPECT_EQ(worker.code, 2) << worker.output;
}

// A worker with its attempt's secret gets its assignment, a stop asked from
// another thread, an ack per flush, and its call ends OK with its result in
// the session. Admitted on its metadata, a call whose hello does not repeat
// the run and secret is refused; so are a second worker for the attempt and,
// once the attempt has ended, a replay of its secret (then before any read).
TEST_F(WorkerServiceTest, AWorkerWithItsSecretIsFedAndEndsOkWithItsResult) {
  StartServer();
  const std::string secret = server::NewWorkerSecret();
  std::shared_ptr<server::WorkerSession> session = OpenSession(secret);
  const drum::v1::WorkerMessage hello = Hello(secret);

  {
    // Admitted, but the hello has another secret.
    auto context = Context(WorkerMetadata(secret));
    drum::v1::WorkerMessage wrong = hello;
    wrong.mutable_hello()->set_secret(server::NewWorkerSecret());
    std::unique_ptr<WorkStream> stream = stub_->Work(context.get());
    ASSERT_TRUE(stream->Write(wrong));
    EXPECT_EQ(Drain(stream.get()).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  }
  {
    // Admitted, but the hello names another run.
    auto context = Context(WorkerMetadata(secret));
    drum::v1::WorkerMessage other = hello;
    other.mutable_hello()->set_run_id("run-000000000000");
    std::unique_ptr<WorkStream> stream = stub_->Work(context.get());
    ASSERT_TRUE(stream->Write(other));
    EXPECT_EQ(Drain(stream.get()).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  }
  {
    // Admitted, but the first message is not a hello.
    auto context = Context(WorkerMetadata(secret));
    drum::v1::WorkerMessage progress;
    progress.mutable_progress();
    std::unique_ptr<WorkStream> stream = stub_->Work(context.get());
    ASSERT_TRUE(stream->Write(progress));
    EXPECT_EQ(Drain(stream.get()).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  EXPECT_FALSE(session->ever_attached());
  auto context = Context(WorkerMetadata(secret));
  std::unique_ptr<WorkStream> stream = stub_->Work(context.get());
  ASSERT_TRUE(stream->Write(hello));
  drum::v1::DaemonMessage m;
  ASSERT_TRUE(stream->Read(&m));
  ASSERT_TRUE(m.has_assignment());
  EXPECT_EQ(m.assignment().scene_json(), "{}");
  // The refused calls above leave the count when their reactors are done.
  EXPECT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == 0; }))
      << service_->unauthenticated_streams();
  {
    auto second_context = Context(WorkerMetadata(secret));
    std::unique_ptr<WorkStream> second = stub_->Work(second_context.get());
    ASSERT_TRUE(second->Write(hello));
    EXPECT_EQ(Drain(second.get()).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  // Far more than one write in flight: the queue keeps them in order.
  std::thread stopper([&] {
    for (int i = 0; i < 50; ++i) session->RequestStop(/*checkpoint=*/true);
  });
  for (int i = 0; i < 50; ++i) {
    ASSERT_TRUE(stream->Read(&m));
    EXPECT_TRUE(m.has_stop()) << i;
  }
  stopper.join();
  for (int64_t seq = 1; seq <= 20; ++seq) {
    drum::v1::WorkerMessage flush;
    flush.mutable_flush()->set_sequence(seq);
    ASSERT_TRUE(stream->Write(flush));
  }
  for (int64_t seq = 1; seq <= 20; ++seq) {
    ASSERT_TRUE(stream->Read(&m));
    ASSERT_TRUE(m.has_flush_ack());
    EXPECT_EQ(m.flush_ack().sequence(), seq);
    EXPECT_TRUE(m.flush_ack().ok());
  }
  drum::v1::WorkerMessage result;
  result.mutable_result()->set_status_code(static_cast<int>(StatusCode::kCancelled));
  ASSERT_TRUE(stream->Write(result));
  stream->WritesDone();
  const grpc::Status ended = Drain(stream.get());
  EXPECT_TRUE(ended.ok()) << ended.error_message();
  std::optional<drum::v1::WorkerResult> got = session->Close(30);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->status_code(), static_cast<int>(StatusCode::kCancelled));
  EXPECT_TRUE(session->finished());

  {
    // The attempt is closed but still registered: the replay is admitted on
    // its metadata and refused at its hello.
    auto replay_context = Context(WorkerMetadata(secret));
    std::unique_ptr<WorkStream> replay = stub_->Work(replay_context.get());
    ASSERT_TRUE(replay->Write(hello));
    EXPECT_EQ(Drain(replay.get()).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  }
  // The executor has removed the attempt: the replay is refused on its
  // metadata, before anything is read (it writes nothing).
  sessions_.Remove(attempt_->run().id);
  auto replay_context = Context(WorkerMetadata(secret));
  std::unique_ptr<WorkStream> replay = stub_->Work(replay_context.get());
  EXPECT_EQ(Drain(replay.get()).error_code(), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(Eventually([&] { return service_->unauthenticated_streams() == 0; }))
      << service_->unauthenticated_streams();
}

}  // namespace
}  // namespace drum::server_test

namespace drum::server_test {
namespace {

// A field of /proc/<pid>/status ("Threads", "VmRSS" in kB); -1 if absent.
int64_t StatusField(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(field + ":", 0) == 0) return std::stoll(line.substr(field.size() + 1));
  }
  return -1;
}
int64_t ThreadsOf(pid_t pid) { return StatusField(pid, "Threads"); }
int64_t RssKbOf(pid_t pid) { return StatusField(pid, "VmRSS"); }

// The worker channel is not on the public listener, and 2000 bare Work streams
// on --worker-listen (no run and secret in their metadata, no hello) leave the
// daemon's thread count and memory bounded: each is refused on its metadata,
// PERMISSION_DENIED before anything is read.
// gRPC's executor starts at most 2 threads per core; 8 more for its timer and
// resolver threads and the daemon's own that may wake meanwhile.
const int64_t kThreadBound = 2 * static_cast<int64_t>(std::thread::hardware_concurrency()) + 8;
// Memory: the worker listener takes in at most 8 streams per connection ahead
// of the service (GRPC_ARG_MAX_CONCURRENT_STREAMS), and the service refuses each
// before any read, so gRPC's per-call memory for the 2000 calls comes and goes a
// few at a time. The bound is several times the rise seen on a loaded machine
// with other tests beside it (docs/service.md, "The worker channel").
constexpr int64_t kRssBoundKb = 8 * 1024;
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
  const int64_t rss_before = RssKbOf(daemon.pid());
  auto channel = grpc::CreateChannel(worker_address, grpc::InsecureChannelCredentials());
  auto stub = drum::v1::WorkerService::NewStub(channel);
  constexpr int kStreams = 2000;
  std::vector<std::unique_ptr<grpc::ClientContext>> contexts;
  std::vector<
      std::unique_ptr<grpc::ClientReaderWriter<drum::v1::WorkerMessage, drum::v1::DaemonMessage>>>
      streams;
  int64_t peak = before;
  int64_t rss_peak = rss_before;
  auto sample = [&] {
    peak = std::max(peak, ThreadsOf(daemon.pid()));
    rss_peak = std::max(rss_peak, RssKbOf(daemon.pid()));
  };
  for (int i = 0; i < kStreams; ++i) {
    contexts.push_back(std::make_unique<grpc::ClientContext>());
    // Far beyond the daemon's hello deadline: only the daemon ends these calls.
    contexts.back()->set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(300));
    streams.push_back(stub->Work(contexts.back().get()));
    if (i % 100 == 0) sample();
  }
  sample();
  // Every stream ends without this side writing anything: refused on its
  // metadata (neither the cap nor the hello alarm comes into it).
  int denied = 0, other = 0;
  for (auto& stream : streams) {
    drum::v1::DaemonMessage m;
    while (stream->Read(&m)) {
    }
    const grpc::Status s = stream->Finish();
    if (s.error_code() == grpc::StatusCode::PERMISSION_DENIED &&
        s.error_message().find("metadata") != std::string::npos) {
      ++denied;
    } else {
      ++other;
    }
    sample();
  }
  std::printf(
      "%d bare Work streams: %d refused on their metadata, %d other; "
      "daemon threads %lld -> peak %lld, RSS %lld -> peak %lld kB\n",
      kStreams, denied, other, static_cast<long long>(before), static_cast<long long>(peak),
      static_cast<long long>(rss_before), static_cast<long long>(rss_peak));
  EXPECT_EQ(other, 0);
  EXPECT_EQ(denied, kStreams);
  // The bound: a Work call holds no thread (a callback reactor); what may
  // start are gRPC's own threads (its executor, at most 2 per core, and a
  // timer thread or two), so the count stays near gRPC's pool, whatever the
  // number of streams. The synchronous server grew by one thread per open
  // call up to its cap.
  EXPECT_LE(peak - before, kThreadBound) << "threads " << before << " -> " << peak;
  // Memory: no refused call holds a read buffer or a reactor past its refusal.
  EXPECT_LE(rss_peak - rss_before, kRssBoundKb) << "RSS " << rss_before << " -> " << rss_peak;
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(60), 0);
}

}  // namespace
}  // namespace drum::server_test
