// Integration tests of `drumsimd --executor slurm` on a real Slurm cluster:
// the ordinary client tools (sbatch, squeue, scancel, scontrol) on PATH, e.g.
// the one-node cluster of ci/slurm-single-node.sh (`bash ci/slurm-single-node.sh
// up`). Without sbatch on PATH every test skips with a message. CTest label
// `slurm` (.ci/run fails if they were skipped there).
//
// The daemon, its store and its shared directory are in a temp dir of this
// machine; on the one-node cluster the jobs run here too, as the same user, so
// the worker binary (DRUMSIMD_PATH) and the shared directory are reachable at
// the same paths, and 127.0.0.1 is the advertised address.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "drum/v1/worker_service.grpc.pb.h"
#include "server/exec/slurm/slurm_cli.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using RunMsg = drum::v1::Run;
using drum::v1::Sample;

// "" when a Slurm cluster answers here, else why not (the skip message). The
// client tools alone are not enough: without a readable slurm.conf every
// command retries for 60 s, and with one but no controller it fails.
std::string WhyNoSlurm() {
  StatusOr<server::CommandResult> r = server::RunCommand({"sh", "-c", "command -v sbatch"}, 10);
  if (!r.ok() || r->exit_code != 0) return "sbatch is not on PATH";
  const char* conf = std::getenv("SLURM_CONF");
  const std::string path = conf != nullptr && conf[0] != '\0' ? conf : "/etc/slurm/slurm.conf";
  if (access(path.c_str(), R_OK) != 0) return "no readable " + path;
  r = server::RunCommand({"sinfo", "-h", "-o", "%T"}, 15);
  if (!r.ok() || r->exit_code != 0) return "sinfo does not answer (no controller running)";
  return "";
}

// squeue's state of a job ("" if Slurm no longer shows it).
std::string JobState(const std::string& job) {
  server::SlurmCli cli{server::SlurmCli::Options()};
  StatusOr<std::map<std::string, server::SlurmJobInfo>> q = cli.Queue({job});
  if (!q.ok() || q->count(job) == 0) return "";
  return q->at(job).state;
}

class SlurmIntegrationTest : public ::testing::Test {
 protected:
  void SetUp() override {
    static const std::string why = WhyNoSlurm();
    if (!why.empty())
      GTEST_SKIP() << "no Slurm here: " << why << " (bash ci/slurm-single-node.sh up)";
  }
  void TearDown() override {
    for (auto* d : {&local_, &slurm_}) {
      if (HasFailure() && *d)
        std::fprintf(stderr, "--- drumsimd log ---\n%s\n", (*d)->Log().c_str());
    }
  }

  void StartSlurmDaemon(std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"--executor",
                                     "slurm",
                                     "--shared-dir",
                                     slurm_dir_.File("shared"),
                                     "--slurm-poll-interval",
                                     "1",
                                     "--no-reuse-results",
                                     "--checkpoint-interval",
                                     "1"};
    args.insert(args.end(), extra.begin(), extra.end());
    slurm_ = std::make_unique<DaemonProcess>(slurm_dir_.path(), args);
    slurm_->Start();
    ASSERT_TRUE(slurm_->WaitServing(20)) << slurm_->Log();
  }
  void StartLocalDaemon() {
    local_ = std::make_unique<DaemonProcess>(
        local_dir_.path(), std::vector<std::string>{"--workers", "1", "--no-reuse-results"});
    local_->Start();
    ASSERT_TRUE(local_->WaitServing(20)) << local_->Log();
  }

  static DrumClient Client(const DaemonProcess& d) {
    DrumClient::Options o;
    o.server = d.address();
    o.timeout_seconds = 10;
    return DrumClient(o);
  }
  static RunMsg Create(const DaemonProcess& d, const nlohmann::json& scene) {
    drum::v1::CreateRunRequest request;
    request.set_scene_json(scene.dump());
    StatusOr<RunMsg> run = Client(d).CreateRun(request);
    EXPECT_TRUE(run.ok()) << run.status().ToString();
    return run.ok() ? *run : RunMsg();
  }
  static RunMsg WaitFor(const DaemonProcess& d, const std::string& id,
                        const std::function<bool(const RunMsg&)>& pred, double seconds = 60) {
    const auto end =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(Patience(seconds));
    RunMsg last;
    while (std::chrono::steady_clock::now() < end) {
      StatusOr<RunMsg> r = Client(d).GetRun(id);
      if (r.ok()) {
        last = *r;
        if (pred(last)) return last;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return last;
  }
  // Watches the run to its end; `on_sample` sees each sample as it arrives
  // (with the run's state from GetRun at that moment, for live checks).
  static std::vector<Sample> Watch(const DaemonProcess& d, const std::string& id,
                                   StatusOr<RunMsg>* final_run,
                                   const std::function<bool(const Sample&)>& on_sample = nullptr) {
    std::vector<Sample> samples;
    drum::v1::WatchRunRequest request;
    request.set_run_id(id);
    *final_run = Client(d).WatchRun(
        request,
        [&](const drum::v1::WatchRunResponse& e) {
          if (e.has_sample()) {
            samples.push_back(e.sample());
            if (on_sample && !on_sample(e.sample())) return false;
          }
          return true;
        },
        /*deadline_seconds=*/180);
    return samples;
  }

  TempDir local_dir_, slurm_dir_;
  std::unique_ptr<DaemonProcess> local_, slurm_;
};

// The engine is deterministic: the same scene through Slurm and through the
// local pool stores the same samples, bit for bit; the run records its job.
TEST_F(SlurmIntegrationTest, ARunThroughSlurmSucceedsWithTheSamplesOfTheLocalExecutor) {
  const nlohmann::json scene = TinyScene(0.2, 0.002);
  StartLocalDaemon();
  RunMsg local_run = Create(*local_, scene);
  StatusOr<RunMsg> local_final = Status::Internal("");
  std::vector<Sample> local_samples = Watch(*local_, local_run.id(), &local_final);
  ASSERT_TRUE(local_final.ok()) << local_final.status().ToString();
  ASSERT_EQ(local_final->state(), drum::v1::RUN_STATE_SUCCEEDED);
  ASSERT_EQ(local_samples.size(), 100u);

  StartSlurmDaemon();
  RunMsg run = Create(*slurm_, scene);
  StatusOr<RunMsg> final_run = Status::Internal("");
  std::vector<Sample> samples = Watch(*slurm_, run.id(), &final_run);
  ASSERT_TRUE(final_run.ok()) << final_run.status().ToString();
  EXPECT_EQ(final_run->state(), drum::v1::RUN_STATE_SUCCEEDED) << final_run->failure_reason();
  StatusOr<RunMsg> got = Client(*slurm_).GetRun(run.id());
  ASSERT_TRUE(got.ok());
  EXPECT_FALSE(got->slurm_job_id().empty());
  EXPECT_EQ(got->worker(), "slurm job " + got->slurm_job_id());
  ASSERT_EQ(samples.size(), local_samples.size());
  for (size_t k = 0; k < samples.size(); ++k) {
    ASSERT_EQ(samples[k].SerializeAsString(), local_samples[k].SerializeAsString())
        << "sample " << k;
  }
  // And what the store kept (a second watch of the finished run reads it).
  StatusOr<RunMsg> again = Status::Internal("");
  std::vector<Sample> stored = Watch(*slurm_, run.id(), &again);
  ASSERT_EQ(stored.size(), local_samples.size());
  for (size_t k = 0; k < stored.size(); ++k) {
    ASSERT_EQ(stored[k].SerializeAsString(), local_samples[k].SerializeAsString())
        << "stored sample " << k;
  }
}

// WatchRun of a run executing in a Slurm job streams its samples live; a
// cancel stops the worker and ends the job.
TEST_F(SlurmIntegrationTest, WatchStreamsARunExecutingInSlurmLiveAndCancelEndsItsJob) {
  StartSlurmDaemon();
  RunMsg run = Create(*slurm_, TinyScene(1000, 0.01));  // would take minutes
  int live = 0;
  std::string job;
  StatusOr<RunMsg> final_run = Status::Internal("");
  std::thread canceller;
  std::vector<Sample> samples = Watch(*slurm_, run.id(), &final_run, [&](const Sample&) {
    if (live < 5) {
      StatusOr<RunMsg> now = Client(*slurm_).GetRun(run.id());
      if (now.ok() && now->state() == drum::v1::RUN_STATE_RUNNING) {
        job = now->slurm_job_id();
        ++live;
        if (live == 5) {
          canceller = std::thread([&] { EXPECT_TRUE(Client(*slurm_).CancelRun(run.id()).ok()); });
        }
      }
    }
    return true;
  });
  if (canceller.joinable()) canceller.join();
  EXPECT_EQ(live, 5) << "samples arrived while the run was RUNNING in Slurm";
  ASSERT_FALSE(job.empty());
  ASSERT_TRUE(final_run.ok()) << final_run.status().ToString();
  EXPECT_EQ(final_run->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_GE(samples.size(), 5u);
  // The job ends (the worker stopped, or scancel).
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  std::string state;
  while (std::chrono::steady_clock::now() < end) {
    state = JobState(job);
    if (state.empty() || server::IsFinishedSlurmState(state)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_TRUE(state.empty() || server::IsFinishedSlurmState(state))
      << "job " << job << " is " << state;
}

// A job held pending (--begin in an hour) is QUEUED with its job id; its
// cancel scancels it.
TEST_F(SlurmIntegrationTest, CancelOfAPendingJobScancelsIt) {
  StartSlurmDaemon({"--slurm-extra-args", "--begin=now+3600"});
  RunMsg run = Create(*slurm_, TinyScene(0.05, 0.01));
  RunMsg pending = WaitFor(
      *slurm_, run.id(), [](const RunMsg& r) { return !r.slurm_job_id().empty(); }, 30);
  ASSERT_FALSE(pending.slurm_job_id().empty());
  EXPECT_EQ(pending.state(), drum::v1::RUN_STATE_QUEUED);
  EXPECT_EQ(JobState(pending.slurm_job_id()), "PENDING");
  StatusOr<RunMsg> cancelled = Client(*slurm_).CancelRun(run.id());
  ASSERT_TRUE(cancelled.ok()) << cancelled.status().ToString();
  EXPECT_EQ(cancelled->state(), drum::v1::RUN_STATE_CANCELLED);
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  std::string state = "PENDING";
  while (std::chrono::steady_clock::now() < end && state == "PENDING") {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    state = JobState(pending.slurm_job_id());
  }
  EXPECT_TRUE(state.empty() || state == "CANCELLED") << state;
}

// kill -9 of the daemon while its job runs: the job's worker pauses its
// engine and reconnects; the restarted daemon finds the job still RUNNING in
// Slurm and takes it back (same job: nothing runs twice), the worker resends
// what the store lacks, and the run SUCCEEDS with every sample exactly once.
TEST_F(SlurmIntegrationTest, KillNineOfTheDaemonWhileAJobRunsThenRestartReattachesTheJob) {
  StartSlurmDaemon();
  RunMsg run = Create(*slurm_, TinyScene(60, 0.1));  // several wall seconds
  RunMsg running = WaitFor(*slurm_, run.id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 100;
  });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING);
  const std::string first_job = running.slurm_job_id();
  slurm_->Signal(SIGKILL);
  slurm_->Wait(10);
  EXPECT_EQ(JobState(first_job), "RUNNING") << "the job outlives the daemon";
  slurm_->Start();
  ASSERT_TRUE(slurm_->WaitServing(20)) << slurm_->Log();
  RunMsg done = WaitFor(
      *slurm_, run.id(), [](const RunMsg& r) { return r.state() >= drum::v1::RUN_STATE_SUCCEEDED; },
      120);
  EXPECT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED) << done.failure_reason();
  EXPECT_EQ(done.slurm_job_id(), first_job) << "reattached, not run again";
  EXPECT_EQ(done.attempts(), 1);
  EXPECT_EQ(done.interruptions(), 1) << "the daemon's crash, counted as for the local pool";
  EXPECT_EQ(done.sample_count(), 600);
  EXPECT_NE(slurm_->Log().find("reattached to its Slurm job " + first_job), std::string::npos)
      << slurm_->Log();
  StatusOr<RunMsg> final_run = Status::Internal("");
  std::vector<Sample> samples = Watch(*slurm_, run.id(), &final_run);
  ASSERT_EQ(samples.size(), 600u);
  for (size_t k = 0; k < samples.size(); ++k)
    ASSERT_EQ(samples[k].index(), static_cast<int64_t>(k));
}

// A job killed by Slurm mid-run (`scancel --full --signal=KILL`): the run is
// requeued and a new job continues it from its last checkpoint to the end.
TEST_F(SlurmIntegrationTest, AJobKilledBySlurmMidRunIsRequeuedAndResumesFromItsCheckpoint) {
  StartSlurmDaemon();
  RunMsg run = Create(*slurm_, TinyScene(60, 0.1));
  RunMsg running = WaitFor(*slurm_, run.id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 150;
  });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING);
  const std::string first_job = running.slurm_job_id();
  StatusOr<server::CommandResult> killed =
      server::RunCommand({"scancel", "--full", "--signal=KILL", first_job}, 30);
  ASSERT_TRUE(killed.ok() && killed->exit_code == 0)
      << (killed.ok() ? killed->err : killed.status().ToString());
  RunMsg done = WaitFor(
      *slurm_, run.id(), [](const RunMsg& r) { return r.state() >= drum::v1::RUN_STATE_SUCCEEDED; },
      120);
  EXPECT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED) << done.failure_reason();
  EXPECT_NE(done.slurm_job_id(), first_job);
  // Slurm delivers a catchable signal first (the worker then checkpoints and
  // stops itself: not an interruption) or the worker dies (one interruption).
  EXPECT_LE(done.interruptions(), 1);
  EXPECT_GT(done.summary().resumed_from_step(), 0) << "continued from its checkpoint";
  EXPECT_EQ(done.sample_count(), 600);
}

// A sweep through Slurm (each point one job) stores the Delta K_min of every
// point exactly as the same sweep on the local pool.
TEST_F(SlurmIntegrationTest, ASweepThroughSlurmStoresTheDeltaKMinOfTheLocalPool) {
  drum::v1::CreateSweepRequest request;
  request.set_scene_json(TinyScene(3.0, 0.01).dump());
  drum::v1::Forcing* f = request.add_forcings();
  f->set_amplitude(0);
  f->set_frequency(120);
  f->set_label("a");
  for (double w : {2.0, 4.0, 6.0}) request.add_omega_rpm(w);
  auto run_sweep = [&](const DaemonProcess& d) {
    StatusOr<drum::v1::Sweep> created = Client(d).CreateSweep(request);
    EXPECT_TRUE(created.ok()) << created.status().ToString();
    if (!created.ok()) return drum::v1::Sweep();
    StatusOr<drum::v1::Sweep> final_sweep = Client(d).WatchSweep(
        created->id(), [](const drum::v1::WatchSweepResponse&) { return true; }, 180);
    EXPECT_TRUE(final_sweep.ok()) << final_sweep.status().ToString();
    return final_sweep.ok() ? *final_sweep : drum::v1::Sweep();
  };
  StartLocalDaemon();
  const drum::v1::Sweep local = run_sweep(*local_);
  StartSlurmDaemon();
  const drum::v1::Sweep slurm = run_sweep(*slurm_);
  std::vector<std::string> array_ids;
  ASSERT_EQ(local.points_size(), 3);
  ASSERT_EQ(slurm.points_size(), 3);
  for (int p = 0; p < 3; ++p) {
    EXPECT_EQ(slurm.points(p).run_state(), drum::v1::RUN_STATE_SUCCEEDED) << p;
    ASSERT_EQ(slurm.points(p).has_delta_k_min(), local.points(p).has_delta_k_min()) << p;
    EXPECT_EQ(slurm.points(p).delta_k_min(), local.points(p).delta_k_min())
        << "point " << p << ", bit for bit";
    StatusOr<RunMsg> r = Client(*slurm_).GetRun(slurm.points(p).run_id());
    ASSERT_TRUE(r.ok());
    EXPECT_FALSE(r->slurm_job_id().empty()) << "point " << p << " ran as a Slurm job";
    array_ids.push_back(r->slurm_job_id());
  }
  // One job array for the sweep: "<array>_<task>".
  ASSERT_EQ(array_ids.size(), 3u);
  const std::string array = server::SlurmBaseJobId(array_ids[0]);
  for (size_t p = 0; p < 3; ++p) EXPECT_EQ(array_ids[p], array + "_" + std::to_string(p));
}

// Cancel of a sweep whose array has one element running and two pending
// (--slurm-max-concurrent 1): every point ends CANCELLED and no element of
// the array is left in Slurm.
TEST_F(SlurmIntegrationTest, CancelOfASweepEndsEveryElementOfItsArray) {
  StartSlurmDaemon({"--slurm-max-concurrent", "1"});
  drum::v1::CreateSweepRequest request;
  request.set_scene_json(TinyScene(1000, 0.01).dump());  // would take minutes
  drum::v1::Forcing* f = request.add_forcings();
  f->set_amplitude(0);
  f->set_frequency(120);
  f->set_label("a");
  for (double w : {2.0, 4.0, 6.0}) request.add_omega_rpm(w);
  StatusOr<drum::v1::Sweep> created = Client(*slurm_).CreateSweep(request);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  ASSERT_EQ(created->points_size(), 3);
  RunMsg first = WaitFor(
      *slurm_, created->points(0).run_id(),
      [](const RunMsg& r) {
        // The worker's hello (not the claim before sbatch) names the job.
        return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
      },
      60);
  ASSERT_EQ(first.state(), drum::v1::RUN_STATE_RUNNING);
  const std::string array = server::SlurmBaseJobId(first.slurm_job_id());
  EXPECT_EQ(JobState(array + "_1"), "PENDING");
  StatusOr<drum::v1::Sweep> cancelled = Client(*slurm_).CancelSweep(created->id());
  ASSERT_TRUE(cancelled.ok()) << cancelled.status().ToString();
  for (int p = 0; p < 3; ++p) {
    RunMsg r = WaitFor(
        *slurm_, created->points(p).run_id(),
        [](const RunMsg& m) { return m.state() >= drum::v1::RUN_STATE_SUCCEEDED; }, 60);
    EXPECT_EQ(r.state(), drum::v1::RUN_STATE_CANCELLED) << p;
  }
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  bool left = true;
  while (left && std::chrono::steady_clock::now() < end) {
    left = false;
    for (int p = 0; p < 3; ++p) {
      const std::string state = JobState(array + "_" + std::to_string(p));
      if (!state.empty() && !server::IsFinishedSlurmState(state)) left = true;
    }
    if (left) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_FALSE(left) << "an element of array " << array << " is still in Slurm";
}

// ---- Jobs calling back over TLS ----

class SlurmTlsTest : public SlurmIntegrationTest {
 protected:
  void StartTlsDaemon(std::vector<std::string> extra = {}) {
    tls_ = MakeTestPki(slurm_dir_);
    std::vector<std::string> args = {"--executor",
                                     "slurm",
                                     "--shared-dir",
                                     slurm_dir_.File("shared"),
                                     "--slurm-poll-interval",
                                     "1",
                                     "--no-reuse-results",
                                     "--tls-cert",
                                     tls_.server_chain,
                                     "--tls-key",
                                     tls_.server_key};
    args.insert(args.end(), extra.begin(), extra.end());
    slurm_ = std::make_unique<DaemonProcess>(slurm_dir_.path(), args);
    slurm_->set_client_options(TlsOptions());
    slurm_->Start();
    ASSERT_TRUE(slurm_->WaitServing(30)) << slurm_->Log();
  }
  DrumClient::Options TlsOptions() const {
    DrumClient::Options o;
    o.server = slurm_ ? slurm_->address() : "";
    o.timeout_seconds = 10;
    o.ca_file = tls_.ca;
    return o;
  }
  DrumClient TlsClient() const { return DrumClient(TlsOptions()); }
  // The worker listener's port, from the daemon's log line "workers call back
  // on HOST:PORT (TLS)" (0 if missing).
  int WorkerPort() const {
    const std::string log = slurm_->Log();
    const std::string key = "workers call back on 127.0.0.1:";
    const size_t at = log.find(key);
    if (at == std::string::npos) return 0;
    const size_t end = log.find(" (TLS)", at);
    if (end == std::string::npos) return 0;
    return std::stoi(log.substr(at + key.size(), end - at - key.size()));
  }
  std::string SharedCa() const { return slurm_dir_.File("shared") + "/daemon-ca.pem"; }

  TestPki tls_;
};

// A sweep on a TLS daemon through Slurm: every job calls back on the worker
// listener, which speaks only TLS, verifying the daemon with the CA the daemon
// left in the shared directory (mode 0600); every point succeeds as a job of
// one array.
TEST_F(SlurmTlsTest, ASweepOnATlsDaemonRunsWithJobsVerifyingTheSharedCa) {
  StartTlsDaemon();
  const int port = WorkerPort();
  ASSERT_GT(port, 0) << slurm_->Log();
  struct stat st {};
  ASSERT_EQ(::stat(SharedCa().c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  {
    std::ifstream shared(SharedCa()), chain(tls_.server_chain);
    std::stringstream a, b;
    a << shared.rdbuf();
    b << chain.rdbuf();
    EXPECT_EQ(a.str(), b.str()) << "the shared CA is the daemon's certificate chain";
  }
  // Plaintext to the worker listener does not get a WorkerService.
  {
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                       grpc::InsecureChannelCredentials());
    auto stub = drum::v1::WorkerService::NewStub(channel);
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    auto stream = stub->Work(&context);
    drum::v1::WorkerMessage hello;
    hello.mutable_hello()->set_run_id("run-000000000000");
    stream->Write(hello);
    drum::v1::DaemonMessage m;
    while (stream->Read(&m)) {
    }
    const grpc::Status s = stream->Finish();
    EXPECT_TRUE(s.error_code() == grpc::StatusCode::UNAVAILABLE ||
                s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
        << s.error_code() << " " << s.error_message();
  }

  drum::v1::CreateSweepRequest request;
  request.set_scene_json(TinyScene(1.0, 0.01).dump());
  drum::v1::Forcing* f = request.add_forcings();
  f->set_amplitude(0);
  f->set_frequency(120);
  f->set_label("a");
  for (double w : {2.0, 4.0, 6.0}) request.add_omega_rpm(w);
  StatusOr<drum::v1::Sweep> created = TlsClient().CreateSweep(request);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  StatusOr<drum::v1::Sweep> done = TlsClient().WatchSweep(
      created->id(), [](const drum::v1::WatchSweepResponse&) { return true; }, 240);
  ASSERT_TRUE(done.ok()) << done.status().ToString();
  ASSERT_EQ(done->points_size(), 3);
  std::string array;
  for (int p = 0; p < 3; ++p) {
    EXPECT_EQ(done->points(p).run_state(), drum::v1::RUN_STATE_SUCCEEDED) << p;
    StatusOr<RunMsg> r = TlsClient().GetRun(done->points(p).run_id());
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_GT(r->sample_count(), 0) << p;
    EXPECT_FALSE(r->slurm_job_id().empty()) << "point " << p << " ran as a Slurm job";
    if (p == 0) array = server::SlurmBaseJobId(r->slurm_job_id());
    EXPECT_EQ(r->slurm_job_id(), array + "_" + std::to_string(p));
  }
}

// A job whose CA does not verify the daemon (here: the shared file replaced
// by an unrelated CA after the daemon wrote it) never reaches the daemon: its
// run never runs in the job and ends FAILED (at --max-interruptions 1; more
// allowed: QUEUED again, counted), the reason naming the job that ended before
// its worker reached the daemon.
TEST_F(SlurmTlsTest, AJobWithAWrongCaFailsItsRunWithAReasonAndNeverRuns) {
  StartTlsDaemon({"--max-interruptions", "1"});
  ASSERT_GT(WorkerPort(), 0) << slurm_->Log();
  {
    std::ifstream other(tls_.other_ca);
    std::stringstream pem;
    pem << other.rdbuf();
    std::ofstream out(SharedCa(), std::ios::trunc);
    out << pem.str();
    ASSERT_TRUE(out.good());
  }
  drum::v1::CreateRunRequest create;
  create.set_scene_json(TinyScene(0.2, 0.01).dump());
  StatusOr<RunMsg> run = TlsClient().CreateRun(create);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  bool ever_running = false;
  bool had_job = false;
  RunMsg last;
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(240);
  while (std::chrono::steady_clock::now() < end) {
    StatusOr<RunMsg> r = TlsClient().GetRun(run->id());
    if (r.ok()) {
      last = *r;
      // (The claim before sbatch shows RUNNING without a job for a moment;
      // a job's run turns RUNNING only when its worker attaches.)
      ever_running = ever_running ||
                     (last.state() == drum::v1::RUN_STATE_RUNNING && !last.slurm_job_id().empty());
      had_job = had_job || !last.slurm_job_id().empty();
      if (last.state() >= drum::v1::RUN_STATE_SUCCEEDED) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_TRUE(had_job) << "the run was submitted to Slurm";
  EXPECT_FALSE(ever_running) << "a worker that cannot verify the daemon never attaches";
  EXPECT_EQ(slurm_->Log().find("RUNNING in Slurm job"), std::string::npos) << slurm_->Log();
  EXPECT_EQ(last.state(), drum::v1::RUN_STATE_FAILED) << last.DebugString();
  EXPECT_EQ(last.sample_count(), 0);
  EXPECT_NE(last.failure_reason().find("before its worker reached the daemon"), std::string::npos)
      << last.failure_reason();
  std::printf("wrong CA: run %s %s: %s\n", last.id().c_str(),
              drum::v1::RunState_Name(last.state()).c_str(), last.failure_reason().c_str());
}

}  // namespace
}  // namespace drum::server_test
