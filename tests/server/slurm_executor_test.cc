// The SlurmExecutor's state machine against fake sbatch / squeue / scontrol /
// scancel scripts written into a temp dir. A fake job is a file
// <state>/jobs/<id> holding "STATE|REASON|EXITCODE"; the test moves it through
// Slurm's states (or deletes it: the job vanished), and plays the job's worker
// itself through the WorkerSessions table (attach, samples, result), as the
// WorkerService.Work handler does for a real worker.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <string>
#include <thread>

#include "server/run_hub.h"
#include "server/slurm_cli.h"
#include "server/slurm_executor.h"
#include "server/worker_session.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using server::SlurmExecutor;
using storage::RunRecord;
using storage::RunState;

const char kSbatch[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "sbatch: error: Batch job submission failed: Unable to contact slurm controller" >&2; exit 1; fi
n=$(cat "$S/next" 2>/dev/null || echo 100); echo $((n + 1)) > "$S/next"
mkdir -p "$S/jobs"; echo "PENDING|Priority|0:0" > "$S/jobs/$n"
for a in "$@"; do printf '%s\n' "$a"; done > "$S/args.$n"
echo "$n"
)SH";

const char kSqueue[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "squeue: error: Unable to contact slurm controller (connect failure)" >&2; exit 1; fi
echo "$@" >> "$S/squeue.calls"
for a in "$@"; do ids="$a"; done
for id in $(echo "$ids" | tr ',' ' '); do
  if [ -f "$S/jobs/$id" ]; then IFS='|' read st r e < "$S/jobs/$id"; echo "$id|$st|$r"; fi
done
)SH";

const char kScontrol[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "scontrol: error: Unable to contact slurm controller" >&2; exit 1; fi
for a in "$@"; do id="$a"; done
if [ -f "$S/jobs/$id" ]; then IFS='|' read st r e < "$S/jobs/$id"; echo "JobId=$id JobName=x JobState=$st Reason=$r ExitCode=$e"; exit 0; fi
echo "slurm_load_jobs error: Invalid job id specified" >&2; exit 1
)SH";

const char kScancel[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "scancel: error: Unable to contact slurm controller" >&2; exit 1; fi
echo "$1" >> "$S/scancelled"
if [ -f "$S/jobs/$1" ]; then echo "CANCELLED|None|0:15" > "$S/jobs/$1"; fi
)SH";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void WriteScript(const std::string& path, const char* text) {
  std::ofstream(path) << text;
  ::chmod(path.c_str(), 0755);
}

bool WaitFor(const std::function<bool()>& done, double seconds = 10) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return done();
}

class SlurmExecutorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fake_ = dir_.File("slurm");
    std::filesystem::create_directories(fake_ + "/jobs");
    ::setenv("FAKE_SLURM", fake_.c_str(), 1);
    WriteScript(dir_.File("sbatch"), kSbatch);
    WriteScript(dir_.File("squeue"), kSqueue);
    WriteScript(dir_.File("scontrol"), kScontrol);
    WriteScript(dir_.File("scancel"), kScancel);
    StatusOr<std::unique_ptr<storage::RunStore>> store = storage::RunStore::Open(dir_.File("runs.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    hub_ = std::make_unique<server::RunHub>(store_.get());
    options_.cli.sbatch = dir_.File("sbatch");
    options_.cli.squeue = dir_.File("squeue");
    options_.cli.scontrol = dir_.File("scontrol");
    options_.cli.scancel = dir_.File("scancel");
    options_.cli.timeout_seconds = 10;
    options_.worker_command = "/opt/drumsim/bin/drumsimd";
    options_.advertise = "head.example:50051";
    options_.shared_dir = dir_.File("shared");
    options_.checkpoint_dir = dir_.File("shared/checkpoints");
    options_.partition = "ci";
    options_.extra_args = {"--qos=normal"};
    options_.max_interruptions = 3;
    options_.poll_interval = 0.1;
    options_.max_backoff = 0.4;
    options_.result_grace = 0.3;
    options_.sessions = &sessions_;
  }
  void TearDown() override {
    if (executor_) executor_->Drain();
  }

  void StartExecutor() {
    executor_ = std::make_unique<SlurmExecutor>(store_.get(), hub_.get(), options_);
    executor_->Start();
  }
  RunRecord Create() {
    StatusOr<RunRecord> run = store_->CreateRun(TinyScene(0.01, 0.005).dump(), "", "", -1, nullptr);
    EXPECT_TRUE(run.ok());
    if (executor_) executor_->Notify();
    return run.ok() ? *run : RunRecord();
  }
  RunRecord Get(const std::string& id) {
    StatusOr<RunRecord> r = store_->GetRun(id);
    return r.ok() ? *r : RunRecord();
  }
  // Waits until the run has a (new) Slurm job and returns its id.
  std::string WaitJob(const std::string& run_id, const std::string& not_this = "") {
    std::string job;
    WaitFor([&] {
      job = Get(run_id).slurm_job_id;
      return !job.empty() && job != not_this;
    });
    return job;
  }
  void SetJob(const std::string& job, const std::string& line) { std::ofstream(fake_ + "/jobs/" + job) << line << "\n"; }

  // The job's worker: attaches to the run's session as the Work handler does.
  std::shared_ptr<server::WorkerSession> Attach(const std::string& run_id, std::vector<drum::v1::DaemonMessage>* sent) {
    std::shared_ptr<server::WorkerSession> s;
    WaitFor([&] { return (s = sessions_.Find(run_id)) != nullptr; });
    if (!s) return nullptr;
    if (!s->Attach([sent](const drum::v1::DaemonMessage& m) {
          if (sent != nullptr) sent->push_back(m);
          return true;
        })) {
      return nullptr;
    }
    return s;
  }
  static void Report(server::WorkerSession* s, StatusCode code, int samples) {
    s->Feed([&](server::RunAttempt* a) {
      for (int i = 0; i < samples; ++i) {
        engine::Sample sample;
        sample.index = i;
        sample.step = 10 * i;
        sample.time = 0.005 * (i + 1);
        a->OnSample(sample);
      }
      a->Flush();
    });
    drum::v1::WorkerResult result;
    result.set_status_code(static_cast<int>(code));
    result.set_status_message(code == StatusCode::kOk ? "" : "diverged: energy runaway");
    s->SetResult(result);
    s->Detach();
  }

  TempDir dir_;
  std::string fake_;
  std::unique_ptr<storage::RunStore> store_;
  std::unique_ptr<server::RunHub> hub_;
  server::WorkerSessions sessions_;
  SlurmExecutor::Options options_;
  std::unique_ptr<SlurmExecutor> executor_;
};

TEST(SlurmTimeTest, FromParticleStepsWithMarginAndFloor) {
  EXPECT_EQ(server::SlurmTimeMinutes(0), 5);
  EXPECT_EQ(server::SlurmTimeMinutes(1e9), 5);  // 100 s x 3 = 5 min
  // The paper's scene, 5.4e9 particle-steps: 540 s x 3 = 27 min.
  EXPECT_EQ(server::SlurmTimeMinutes(5.4e9), 27);
  EXPECT_EQ(server::SlurmTimeMinutes(1e13), 50000);
}

TEST_F(SlurmExecutorTest, ARunIsOneJobPendingIsQueuedTheWorkersHelloIsRunningItsResultIsFinal) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  ASSERT_FALSE(job.empty());
  EXPECT_EQ(Get(run.id).state, RunState::kQueued) << "PENDING in Slurm is QUEUED";
  const std::string args = ReadFile(fake_ + "/args." + job);
  EXPECT_NE(args.find("--job-name=drumsim-" + run.id + "\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--time=5\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--signal=B:USR1@60\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--partition=ci\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--qos=normal\n"), std::string::npos) << args;
  const std::string secret_file = options_.shared_dir + "/secrets/" + run.id + "-1.secret";
  EXPECT_NE(args.find("--wrap=exec '/opt/drumsim/bin/drumsimd' worker --server 'head.example:50051' --run '" +
                      run.id + "' --secret-file '" + secret_file + "'"),
            std::string::npos)
      << args;
  struct stat st {};
  ASSERT_EQ(::stat(secret_file.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  std::shared_ptr<server::WorkerSession> session = sessions_.Find(run.id);
  ASSERT_TRUE(session);
  EXPECT_TRUE(session->SecretMatches(ReadFile(secret_file)));

  SetJob(job, "RUNNING|None|0:0");
  std::vector<drum::v1::DaemonMessage> sent;
  ASSERT_TRUE(Attach(run.id, &sent));
  ASSERT_FALSE(sent.empty());
  EXPECT_TRUE(sent[0].has_assignment());
  EXPECT_EQ(sent[0].assignment().checkpoint_path(), options_.checkpoint_dir + "/" + run.id + ".ckpt");
  EXPECT_EQ(Get(run.id).state, RunState::kRunning);
  EXPECT_EQ(Get(run.id).worker, "slurm job " + job);
  // A job that reports twice: the second Work call is refused; the first goes on.
  EXPECT_FALSE(session->Attach([](const drum::v1::DaemonMessage&) { return true; }));
  Report(session.get(), StatusCode::kOk, 3);
  SetJob(job, "COMPLETED|None|0:0");
  ASSERT_TRUE(WaitFor([&] { return Get(run.id).state == RunState::kSucceeded; }));
  EXPECT_EQ(Get(run.id).slurm_job_id, job);
  EXPECT_EQ(store_->SampleCount(run.id), 3);
  EXPECT_TRUE(WaitFor([&] { return executor_->ActiveCount() == 0; }));
  EXPECT_FALSE(std::filesystem::exists(secret_file)) << "the secret is removed with the attempt";
}

TEST_F(SlurmExecutorTest, APhysicsFailureIsNotRetried) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  SetJob(job, "RUNNING|None|0:0");
  std::shared_ptr<server::WorkerSession> session = Attach(run.id, nullptr);
  ASSERT_TRUE(session);
  Report(session.get(), StatusCode::kDiverged, 0);
  ASSERT_TRUE(WaitFor([&] { return Get(run.id).state == RunState::kFailed; }));
  EXPECT_NE(Get(run.id).failure_reason.find("energy runaway"), std::string::npos);
  EXPECT_EQ(Get(run.id).interruptions, 0);
}

TEST_F(SlurmExecutorTest, VanishedAndTimedOutJobsAreRequeuedThenFailedAtTheLimitWithSlurmsState) {
  options_.max_interruptions = 2;
  StartExecutor();
  RunRecord run = Create();
  const std::string first = WaitJob(run.id);
  ASSERT_FALSE(first.empty());
  std::filesystem::remove(fake_ + "/jobs/" + first);  // vanished from squeue and scontrol
  const std::string second = WaitJob(run.id, first);
  ASSERT_FALSE(second.empty()) << "requeued and submitted again";
  EXPECT_EQ(Get(run.id).interruptions, 1);
  EXPECT_EQ(Get(run.id).state, RunState::kQueued);
  EXPECT_EQ(Get(run.id).attempts, 2);
  SetJob(second, "TIMEOUT|TimeLimit|0:15");
  ASSERT_TRUE(WaitFor([&] { return Get(run.id).state == RunState::kFailed; }));
  const RunRecord failed = Get(run.id);
  EXPECT_EQ(failed.interruptions, 2);
  EXPECT_NE(failed.failure_reason.find("Slurm job " + second + " ended TIMEOUT (reason TimeLimit)"),
            std::string::npos)
      << failed.failure_reason;
}

TEST_F(SlurmExecutorTest, ANodeFailureOfARunningJobRequeuesItsRunWithItsSamplesKept) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  SetJob(job, "RUNNING|None|0:0");
  std::shared_ptr<server::WorkerSession> session = Attach(run.id, nullptr);
  ASSERT_TRUE(session);
  session->Feed([](server::RunAttempt* a) {
    engine::Sample s;
    s.index = 0;
    s.time = 0.005;
    a->OnSample(s);
  });
  session->Detach();  // the node died: the stream broke without a result
  SetJob(job, "NODE_FAIL|NodeDown|0:0");
  const std::string next = WaitJob(run.id, job);
  ASSERT_FALSE(next.empty());
  EXPECT_EQ(Get(run.id).interruptions, 1);
  EXPECT_EQ(store_->SampleCount(run.id), 1) << "what the worker sent before it died is kept";
}

TEST_F(SlurmExecutorTest, AControllerThatDoesNotAnswerIsRetriedAndNeverFailsARun) {
  std::ofstream(fake_ + "/down") << "";
  StartExecutor();
  RunRecord run = Create();
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  EXPECT_EQ(Get(run.id).state, RunState::kQueued);
  EXPECT_EQ(Get(run.id).slurm_job_id, "");
  EXPECT_EQ(Get(run.id).interruptions, 0);
  std::filesystem::remove(fake_ + "/down");
  const std::string job = WaitJob(run.id);
  ASSERT_FALSE(job.empty()) << "submitted once the controller answers";
  // Down again while the job runs: polls fail, nothing changes.
  SetJob(job, "RUNNING|None|0:0");
  std::ofstream(fake_ + "/down") << "";
  std::filesystem::remove(fake_ + "/jobs/" + job);
  std::this_thread::sleep_for(std::chrono::milliseconds(800));
  EXPECT_EQ(Get(run.id).slurm_job_id, job);
  EXPECT_EQ(Get(run.id).interruptions, 0);
  std::filesystem::remove(fake_ + "/down");
  // Back up: the job is gone, so the run is requeued (one interruption).
  EXPECT_FALSE(WaitJob(run.id, job).empty());
  EXPECT_EQ(Get(run.id).interruptions, 1);
}

TEST_F(SlurmExecutorTest, CancelOfAPendingJobScancelsIt) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  ASSERT_FALSE(job.empty());
  ASSERT_TRUE(store_->RequestCancel(run.id).ok());  // what CancelRun does, then:
  EXPECT_TRUE(executor_->Cancel(run.id));
  ASSERT_TRUE(WaitFor([&] { return ReadFile(fake_ + "/scancelled").find(job) != std::string::npos; }));
  EXPECT_TRUE(WaitFor([&] { return executor_->ActiveCount() == 0; }));
  EXPECT_EQ(Get(run.id).state, RunState::kCancelled);
  // A worker that starts anyway is refused.
  EXPECT_EQ(sessions_.Find(run.id), nullptr);
}

TEST_F(SlurmExecutorTest, CancelOfARunningJobStopsItsWorker) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  SetJob(job, "RUNNING|None|0:0");
  std::vector<drum::v1::DaemonMessage> sent;
  std::shared_ptr<server::WorkerSession> session = Attach(run.id, &sent);
  ASSERT_TRUE(session);
  ASSERT_TRUE(store_->RequestCancel(run.id).ok());
  EXPECT_TRUE(executor_->Cancel(run.id));
  ASSERT_GE(sent.size(), 2u);
  ASSERT_TRUE(sent.back().has_stop());
  EXPECT_FALSE(sent.back().stop().checkpoint());
  Report(session.get(), StatusCode::kCancelled, 1);
  ASSERT_TRUE(WaitFor([&] { return Get(run.id).state == RunState::kCancelled; }));
}

TEST_F(SlurmExecutorTest, ARestartScancelsThePreviousDaemonsJobsAndRequeuesTheirRuns) {
  // What a killed daemon left: a run RUNNING in job 7 (RequeueInterrupted made
  // it QUEUED, keeping the job id) and a run pending in job 8.
  RunRecord a = Create();
  RunRecord b = Create();
  for (const auto& [id, job] : {std::pair{a.id, std::string("7")}, std::pair{b.id, std::string("8")}}) {
    StatusOr<std::optional<RunRecord>> claimed = store_->ClaimNextQueued("slurm");
    ASSERT_TRUE(claimed.ok() && claimed->has_value());
    ASSERT_TRUE(store_->SetSlurmJob((*claimed)->id, job).ok());
  }
  ASSERT_TRUE(store_->StartSlurmRun(a.id, "slurm job 7").ok());
  SetJob("7", "RUNNING|None|0:0");
  SetJob("8", "PENDING|Priority|0:0");
  ASSERT_TRUE(store_->RequeueInterrupted(3).ok());
  EXPECT_EQ(Get(a.id).state, RunState::kQueued);
  EXPECT_EQ(Get(a.id).interruptions, 1);
  StartExecutor();
  const std::string scancelled = ReadFile(fake_ + "/scancelled");
  EXPECT_NE(scancelled.find("7\n"), std::string::npos) << scancelled;
  EXPECT_NE(scancelled.find("8\n"), std::string::npos) << scancelled;
  // Both are submitted again as new jobs; nothing is left RUNNING.
  EXPECT_FALSE(WaitJob(a.id, "7").empty());
  EXPECT_FALSE(WaitJob(b.id, "8").empty());
  EXPECT_EQ(Get(a.id).interruptions, 1) << "the crash was counted once";
  EXPECT_EQ(Get(b.id).interruptions, 0);
}

TEST_F(SlurmExecutorTest, ADrainScancelsPendingJobsAndRequeuesTheirRuns) {
  StartExecutor();
  RunRecord run = Create();
  const std::string job = WaitJob(run.id);
  ASSERT_FALSE(job.empty());
  executor_->Drain();
  EXPECT_NE(ReadFile(fake_ + "/scancelled").find(job), std::string::npos);
  EXPECT_EQ(Get(run.id).state, RunState::kQueued);
  EXPECT_EQ(Get(run.id).slurm_job_id, "");
  EXPECT_EQ(Get(run.id).interruptions, 0);
}

TEST_F(SlurmExecutorTest, MaxConcurrentBoundsTheJobsInSlurm) {
  options_.max_concurrent = 1;
  StartExecutor();
  RunRecord a = Create();
  RunRecord b = Create();
  const std::string job = WaitJob(a.id);
  std::this_thread::sleep_for(std::chrono::milliseconds(400));
  EXPECT_EQ(Get(b.id).slurm_job_id, "") << "waits for a's job";
  SetJob(job, "RUNNING|None|0:0");
  std::shared_ptr<server::WorkerSession> session = Attach(a.id, nullptr);
  ASSERT_TRUE(session);
  Report(session.get(), StatusCode::kOk, 1);
  EXPECT_FALSE(WaitJob(b.id).empty());
}

TEST(SlurmCliTest, ACommandThatHangsTimesOutAndOneThatIsMissingIsUnavailable) {
  StatusOr<server::CommandResult> slow = server::RunCommand({"sleep", "5"}, 0.2);
  ASSERT_TRUE(slow.ok());
  EXPECT_TRUE(slow->timed_out);
  server::SlurmCli::Options o;
  o.sbatch = "/nonexistent/sbatch";
  server::SlurmCli cli(o);
  EXPECT_EQ(cli.Submit({}).status().code(), StatusCode::kUnavailable);
  StatusOr<server::CommandResult> echo = server::RunCommand({"sh", "-c", "echo out; echo err >&2; exit 3"}, 5);
  ASSERT_TRUE(echo.ok());
  EXPECT_EQ(echo->exit_code, 3);
  EXPECT_EQ(echo->out, "out\n");
  EXPECT_EQ(echo->err, "err\n");
}

}  // namespace
}  // namespace drum::server_test
