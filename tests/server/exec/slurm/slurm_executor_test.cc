// Over 600 lines: every case shares the fake-Slurm fixture (scripts, job files,
// a store and a WorkerSessions table); one case per Slurm behaviour.
// The SlurmExecutor's state machine against fake sbatch / squeue / scontrol /
// scancel scripts written into a temp dir. A fake job is a file
// <state>/jobs/<id> holding "STATE|REASON|EXITCODE"; the test moves it through
// Slurm's states (or deletes it: the job vanished), and plays the job's worker
// itself through the WorkerSessions table (attach, samples, result), as the
// WorkerService.Work handler does for a real worker.
#include "server/exec/slurm/slurm_executor.h"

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

#include "server/exec/run_hub.h"
#include "server/exec/slurm/slurm_cli.h"
#include "server/exec/worker_session.h"
#include "server/worker/worker_main.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using server::SlurmExecutor;
using storage::RunRecord;
using storage::RunState;

// sbatch records its arguments in args.<id> and the job's name in
// names/<id>; with --array=0-N it makes the elements jobs/<id>_0..<id>_N.
const char kSbatch[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "sbatch: error: Batch job submission failed: Unable to contact )SH"
                       R"SH(slurm controller" >&2; exit 1; fi
n=$(cat "$S/next" 2>/dev/null || echo 100); echo $((n + 1)) > "$S/next"
mkdir -p "$S/jobs" "$S/names"
last=""
for a in "$@"; do
  case "$a" in
    --array=*) spec="${a#--array=}"; spec="${spec%%%*}"; last="${spec#*-}" ;;
    --job-name=*) name="${a#--job-name=}" ;;
  esac
done
if [ -n "$last" ]; then
  k=0; while [ $k -le $last ]; do echo "PENDING|Priority|0:0" > "$S/jobs/${n}_$k"; echo "$name" )SH"
                       R"SH(> "$S/names/${n}_$k"; k=$((k + 1)); done
else
  echo "PENDING|Priority|0:0" > "$S/jobs/$n"; echo "$name" > "$S/names/$n"
fi
for a in "$@"; do printf '%s\n' "$a"; done > "$S/args.$n"
echo "$n"
)SH";

// squeue -j IDS (an array id lists its elements) or --name=NAMES; -o with %j
// adds the name column.
const char kSqueue[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "squeue: error: Unable to contact slurm controller (connect )SH"
                       R"SH(failure)" >&2; exit 1; fi
echo "$@" >> "$S/squeue.calls"
fmt=""; ids=""; names=""; prev=""
for a in "$@"; do
  case "$prev" in -o) fmt="$a" ;; -j) ids="$a" ;; esac
  case "$a" in --name=*) names="${a#--name=}" ;; esac
  prev="$a"
done
show() {
  IFS='|' read st r e < "$S/jobs/$1"
  case "$fmt" in *%j*) echo "$1|$(cat "$S/names/$1")|$st|$r" ;; *) echo "$1|$st|$r" ;; esac
}
if [ -n "$names" ]; then
  for f in "$S"/jobs/*; do
    [ -f "$f" ] || continue; id=$(basename "$f")
    for nm in $(echo "$names" | tr ',' ' '); do [ "$(cat "$S/names/$id")" = "$nm" ] && show )SH"
                       R"SH("$id"; done
  done
  exit 0
fi
for id in $(echo "$ids" | tr ',' ' '); do
  for f in "$S/jobs/$id" "$S/jobs/${id}"_*; do [ -f "$f" ] && show "$(basename "$f")"; done
done
exit 0
)SH";

const char kScontrol[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "scontrol: error: Unable to contact slurm controller" >&2; exit 1; fi
for a in "$@"; do id="$a"; done
if [ -f "$S/jobs/$id" ]; then IFS='|' read st r e < "$S/jobs/$id"; echo "JobId=$id JobName=x )SH"
                         R"SH(JobState=$st Reason=$r ExitCode=$e"; exit 0; fi
echo "slurm_load_jobs error: Invalid job id specified" >&2; exit 1
)SH";

// One line per call in `scancelled`: its arguments. An array id cancels its
// elements.
const char kScancel[] = R"SH(#!/bin/sh
S="$FAKE_SLURM"
if [ -e "$S/down" ]; then echo "scancel: error: Unable to contact slurm controller" >&2; exit 1; fi
echo "$*" >> "$S/scancelled"
for id in "$@"; do
  for f in "$S/jobs/$id" "$S/jobs/${id}"_*; do [ -f "$f" ] && echo "CANCELLED|None|0:15" > )SH"
                        R"SH("$f"; done
done
exit 0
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
  const auto end =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(Patience(seconds));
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
    std::filesystem::create_directories(fake_ + "/names");
    ::setenv("FAKE_SLURM", fake_.c_str(), 1);
    WriteScript(dir_.File("sbatch"), kSbatch);
    WriteScript(dir_.File("squeue"), kSqueue);
    WriteScript(dir_.File("scontrol"), kScontrol);
    WriteScript(dir_.File("scancel"), kScancel);
    StatusOr<std::unique_ptr<storage::RunStore>> store =
        storage::RunStore::Open(dir_.File("runs.db"));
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
  // A sweep of `points` queued runs (what CreateSweep stores), in point order.
  std::vector<RunRecord> CreateSweep(int points, std::string* sweep_id) {
    std::vector<std::string> scenes(points, TinyScene(0.01, 0.005).dump());
    StatusOr<storage::SweepRecord> sweep = store_->CreateSweep("{}", "", scenes, nullptr);
    EXPECT_TRUE(sweep.ok()) << sweep.status().ToString();
    std::vector<RunRecord> runs;
    if (!sweep.ok()) return runs;
    *sweep_id = sweep->id;
    StatusOr<std::vector<RunRecord>> listed = store_->ListSweepRuns(sweep->id);
    EXPECT_TRUE(listed.ok());
    if (listed.ok()) runs = *listed;
    if (executor_) executor_->Notify();
    return runs;
  }
  int SqueueCalls() {
    std::ifstream in(fake_ + "/squeue.calls");
    int n = 0;
    for (std::string line; std::getline(in, line);) ++n;
    return n;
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
  void SetJob(const std::string& job, const std::string& line) {
    std::ofstream(fake_ + "/jobs/" + job) << line << "\n";
  }

  // The job's worker: attaches to the run's session as the Work handler does.
  std::shared_ptr<server::WorkerSession> Attach(const std::string& run_id,
                                                std::vector<drum::v1::DaemonMessage>* sent) {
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
  EXPECT_NE(
      args.find(
          "--wrap=exec '/opt/drumsim/bin/drumsimd' worker --server 'head.example:50051' --run '" +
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
  EXPECT_EQ(sent[0].assignment().checkpoint_path(),
            options_.checkpoint_dir + "/" + run.id + ".ckpt");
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
  ASSERT_TRUE(
      WaitFor([&] { return ReadFile(fake_ + "/scancelled").find(job) != std::string::npos; }));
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

TEST_F(SlurmExecutorTest, ARestartWithoutTheAttemptsSecretsScancelsTheJobsAndRequeuesTheirRuns) {
  // What a killed daemon left: a run RUNNING in job 7 (RequeueInterrupted made
  // it QUEUED, keeping the job id) and a run pending in job 8; their secrets
  // are gone, so no worker of theirs could ever be taken back.
  RunRecord a = Create();
  RunRecord b = Create();
  for (const auto& [id, job] :
       {std::pair{a.id, std::string("7")}, std::pair{b.id, std::string("8")}}) {
    StatusOr<std::optional<RunRecord>> claimed = store_->ClaimNextQueued("slurm");
    ASSERT_TRUE(claimed.ok() && claimed->has_value());
    ASSERT_TRUE(store_->SetSlurmJob((*claimed)->id, job).ok());
  }
  ASSERT_TRUE(store_->StartSlurmRun(a.id, "slurm job 7").ok());
  SetJob("7", "RUNNING|None|0:0");
  SetJob("8", "PENDING|Priority|0:0");
  std::ofstream(fake_ + "/names/7") << "drumsim-" << a.id << "\n";
  std::ofstream(fake_ + "/names/8") << "drumsim-" << b.id << "\n";
  StatusOr<storage::RequeueReport> report = store_->RequeueInterrupted(3);
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(Get(a.id).state, RunState::kQueued);
  EXPECT_EQ(Get(a.id).interruptions, 1);
  executor_ = std::make_unique<SlurmExecutor>(store_.get(), hub_.get(), options_);
  executor_->Start(*report);
  ASSERT_TRUE(WaitFor([&] { return executor_->Reconciled(); }));
  const std::string scancelled = ReadFile(fake_ + "/scancelled");
  EXPECT_NE(scancelled.find("7 8\n"), std::string::npos) << "one scancel call: " << scancelled;
  // Both are submitted again as new jobs; nothing is left RUNNING.
  EXPECT_FALSE(WaitJob(a.id, "7").empty());
  EXPECT_FALSE(WaitJob(b.id, "8").empty());
  EXPECT_EQ(Get(a.id).interruptions, 1) << "the crash was counted once";
  EXPECT_EQ(Get(b.id).interruptions, 0);
}

// kill -9 of the daemon with a sweep's array in Slurm: element 0 running (its
// worker is reconnecting), element 1 pending, element 2 vanished, plus a job
// with the sweep's name that no run records (the crash cut the submission
// off). The restart re-opens the sessions of 0 and 1 (same jobs: nothing runs
// twice), requeues 2 counting an interruption, and scancels the orphan.
TEST_F(SlurmExecutorTest, ARestartReattachesLiveJobsRequeuesAVanishedOneAndScancelsAnOrphan) {
  std::string sweep;
  std::vector<RunRecord> points = CreateSweep(3, &sweep);
  ASSERT_EQ(points.size(), 3u);
  // What the killed daemon left (its executor is gone without a drain):
  // array 300, element 0 RUNNING with 2 samples stored, 1 pending, 2 gone.
  const std::string array = "300";
  std::filesystem::create_directories(options_.shared_dir + "/secrets");
  std::filesystem::create_directories(options_.shared_dir + "/arrays");
  const std::string index = options_.shared_dir + "/arrays/" + sweep + "-0123abcd.index";
  std::ofstream index_out(index);
  for (int k = 0; k < 3; ++k) {
    StatusOr<std::optional<RunRecord>> claimed = store_->ClaimNextQueued("slurm");
    ASSERT_TRUE(claimed.ok() && claimed->has_value());
    ASSERT_EQ((*claimed)->id, points[k].id);
    const std::string job = array + "_" + std::to_string(k);
    ASSERT_TRUE(store_->SetSlurmJob(points[k].id, job).ok());
    const std::string secret_file = options_.shared_dir + "/secrets/" + points[k].id + "-1.secret";
    std::ofstream(secret_file) << "secret" << k;
    index_out << k << "\t" << points[k].id << "\t" << secret_file << "\n";
    std::ofstream(fake_ + "/names/" + job) << "drumsim-" << sweep << "\n";
  }
  index_out.close();
  ASSERT_TRUE(store_->StartSlurmRun(points[0].id, "slurm job 300_0").ok());
  std::vector<engine::Sample> stored(2);
  for (int i = 0; i < 2; ++i) {
    stored[i].index = i;
    stored[i].time = 0.005 * (i + 1);
  }
  ASSERT_TRUE(store_->AppendSamples(points[0].id, stored).ok());
  SetJob(array + "_0", "RUNNING|None|0:0");
  SetJob(array + "_1", "PENDING|Priority|0:0");
  const std::string secret0 = "secret0";
  SetJob("555", "RUNNING|None|0:0");
  std::ofstream(fake_ + "/names/555") << "drumsim-" << sweep << "\n";
  StatusOr<storage::RequeueReport> report = store_->RequeueInterrupted(3);
  ASSERT_TRUE(report.ok());
  EXPECT_EQ(Get(points[0].id).interruptions, 1) << "RequeueInterrupted counted the crash";

  // The controller is down at the restart: nothing changes until it answers.
  std::ofstream(fake_ + "/down") << "";
  executor_ = std::make_unique<SlurmExecutor>(store_.get(), hub_.get(), options_);
  executor_->Start(*report);
  std::this_thread::sleep_for(std::chrono::milliseconds(600));
  EXPECT_FALSE(executor_->Reconciled());
  EXPECT_EQ(Get(points[2].id).slurm_job_id, array + "_2");
  std::filesystem::remove(fake_ + "/down");
  ASSERT_TRUE(WaitFor([&] { return executor_->Reconciled(); }));
  EXPECT_NE(ReadFile(fake_ + "/scancelled").find("555"), std::string::npos);
  EXPECT_EQ(ReadFile(fake_ + "/scancelled").find(array + "_0"), std::string::npos);
  EXPECT_EQ(ReadFile(fake_ + "/scancelled").find(array + "_1"), std::string::npos);
  EXPECT_NE(ReadFile(fake_ + "/squeue.calls").find("--name=drumsim-"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(index)) << "kept: elements 0 and 1 still read it";

  // Element 0's worker reconnects with the same secret and is told what the store holds.
  std::shared_ptr<server::WorkerSession> again;
  ASSERT_TRUE(WaitFor([&] { return (again = sessions_.Find(points[0].id)) != nullptr; }));
  EXPECT_TRUE(again->SecretMatches(secret0));
  std::vector<drum::v1::DaemonMessage> sent;
  ASSERT_TRUE(again->Attach([&sent](const drum::v1::DaemonMessage& m) {
    sent.push_back(m);
    return true;
  }));
  ASSERT_FALSE(sent.empty());
  EXPECT_EQ(sent[0].assignment().stored_samples(), 2);
  EXPECT_EQ(Get(points[0].id).state, RunState::kRunning);
  EXPECT_EQ(Get(points[0].id).slurm_job_id, array + "_0") << "the same job: nothing runs twice";
  Report(again.get(), StatusCode::kOk, 3);
  SetJob(array + "_0", "COMPLETED|None|0:0");
  ASSERT_TRUE(WaitFor([&] { return Get(points[0].id).state == RunState::kSucceeded; }));
  EXPECT_EQ(store_->SampleCount(points[0].id), 3);
  EXPECT_EQ(Get(points[0].id).interruptions, 1);
  // Element 1 keeps its pending job; element 2 is requeued (a new single job).
  EXPECT_EQ(Get(points[1].id).slurm_job_id, array + "_1");
  EXPECT_NE(sessions_.Find(points[1].id), nullptr);
  const std::string fresh = WaitJob(points[2].id, array + "_2");
  ASSERT_FALSE(fresh.empty());
  EXPECT_EQ(fresh.find('_'), std::string::npos) << "requeued alone: a single job";
  EXPECT_EQ(Get(points[2].id).interruptions, 1) << "vanished without a report";
  EXPECT_NE(ReadFile(fake_ + "/args." + fresh).find("--job-name=drumsim-" + points[2].id + "\n"),
            std::string::npos);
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

// --threads-per-run: each job asks Slurm for that many CPUs and its worker's
// engine is told to use them (WorkAssignment.engine_threads).
TEST_F(SlurmExecutorTest, ThreadsPerRunAskCpusPerTaskAndReachTheWorker) {
  options_.threads_per_run = 4;
  StartExecutor();
  RunRecord a = Create();
  const std::string job = WaitJob(a.id);
  ASSERT_FALSE(job.empty());
  const std::string args = ReadFile(fake_ + "/args." + job);
  EXPECT_NE(args.find("--cpus-per-task=4\n"), std::string::npos) << args;
  SetJob(job, "RUNNING|None|0:0");
  std::vector<drum::v1::DaemonMessage> sent;
  std::shared_ptr<server::WorkerSession> session = Attach(a.id, &sent);
  ASSERT_TRUE(session);
  ASSERT_FALSE(sent.empty());
  ASSERT_TRUE(sent.front().has_assignment());
  EXPECT_EQ(sent.front().assignment().engine_threads(), 4);
  Report(session.get(), StatusCode::kOk, 1);
}

// The points of a sweep are one job array: its submission line, the index
// file each element reads, the "<array>_<task>" ids, one squeue per poll for
// the whole array, and an element that reports twice.
TEST_F(SlurmExecutorTest, ASweepIsOneJobArrayWhoseElementsFindTheirRunsInTheIndexFile) {
  options_.max_concurrent = 2;
  StartExecutor();
  std::string sweep;
  std::vector<RunRecord> points = CreateSweep(3, &sweep);
  ASSERT_EQ(points.size(), 3u);
  std::vector<std::string> jobs(3);
  ASSERT_TRUE(WaitFor([&] {
    for (int k = 0; k < 3; ++k) jobs[k] = Get(points[k].id).slurm_job_id;
    return !jobs[0].empty() && !jobs[1].empty() && !jobs[2].empty();
  }));
  const std::string array = server::SlurmBaseJobId(jobs[0]);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(jobs[k], array + "_" + std::to_string(k));
    EXPECT_EQ(Get(points[k].id).state, RunState::kQueued);
  }
  EXPECT_FALSE(std::filesystem::exists(fake_ + "/args." + std::to_string(std::stoi(array) + 1)))
      << "one sbatch for the sweep";
  const std::string args = ReadFile(fake_ + "/args." + array);
  EXPECT_NE(args.find("--array=0-2%2\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--job-name=drumsim-" + sweep + "\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--time=5\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--signal=B:USR1@60\n"), std::string::npos) << args;
  EXPECT_NE(args.find("--output=" + options_.shared_dir + "/logs/" + sweep + "-%A_%a.out\n"),
            std::string::npos)
      << args;
  const std::string prefix =
      "--wrap=exec '/opt/drumsim/bin/drumsimd' worker --server 'head.example:50051' --array-index "
      "'";
  const size_t at = args.find(prefix);
  ASSERT_NE(at, std::string::npos) << args;
  const std::string index =
      args.substr(at + prefix.size(), args.find('\'', at + prefix.size()) - at - prefix.size());
  EXPECT_NE(args.find("--reconnect-timeout 600"), std::string::npos) << args;
  struct stat st {};
  ASSERT_EQ(::stat(index.c_str(), &st), 0) << index;
  EXPECT_EQ(st.st_mode & 0777, 0600u);
  for (int k = 0; k < 3; ++k) {
    StatusOr<server::ArrayIndexEntry> e = server::ReadArrayIndex(index, k);
    ASSERT_TRUE(e.ok()) << e.status().ToString();
    EXPECT_EQ(e->run_id, points[k].id);
    EXPECT_TRUE(sessions_.Find(points[k].id)->SecretMatches(ReadFile(e->secret_file)));
  }
  EXPECT_EQ(server::ReadArrayIndex(index, 3).status().code(), StatusCode::kNotFound);

  // Polling: each poll is one squeue of the array job (-r lists its
  // elements), never one per run.
  ASSERT_TRUE(WaitFor([&] { return SqueueCalls() >= 2; }));
  std::istringstream calls(ReadFile(fake_ + "/squeue.calls"));
  for (std::string line; std::getline(calls, line);) {
    EXPECT_EQ(line, "-h -r -t all -o %i|%T|%r -j " + array);
  }
  for (int k = 0; k < 3; ++k) {
    SetJob(jobs[k], "RUNNING|None|0:0");
    std::shared_ptr<server::WorkerSession> session = Attach(points[k].id, nullptr);
    ASSERT_TRUE(session);
    EXPECT_EQ(Get(points[k].id).worker, "slurm job " + jobs[k]);
    // An element that reports twice: its second Work call is refused.
    EXPECT_FALSE(session->Attach([](const drum::v1::DaemonMessage&) { return true; }));
    Report(session.get(), StatusCode::kOk, 2);
    SetJob(jobs[k], "COMPLETED|None|0:0");
  }
  for (const RunRecord& p : points) {
    ASSERT_TRUE(WaitFor([&] { return Get(p.id).state == RunState::kSucceeded; })) << p.id;
  }
  EXPECT_TRUE(WaitFor([&] { return !std::filesystem::exists(index); }))
      << "removed with the last element";
}

// Elements of one array end badly in three ways: vanished (pending), TIMEOUT,
// NODE_FAIL (running): each run is requeued with one interruption and
// submitted again in a new job; the others of the array are untouched.
TEST_F(SlurmExecutorTest, AVanishedATimedOutAndANodeFailedElementAreRequeuedInNewJobs) {
  StartExecutor();
  std::string sweep;
  std::vector<RunRecord> points = CreateSweep(4, &sweep);
  std::vector<std::string> jobs(4);
  ASSERT_TRUE(WaitFor([&] {
    for (int k = 0; k < 4; ++k) jobs[k] = Get(points[k].id).slurm_job_id;
    return !jobs[0].empty() && !jobs[1].empty() && !jobs[2].empty() && !jobs[3].empty();
  }));
  std::filesystem::remove(fake_ + "/jobs/" + jobs[0]);
  SetJob(jobs[1], "TIMEOUT|TimeLimit|0:15");
  SetJob(jobs[2], "RUNNING|None|0:0");
  std::shared_ptr<server::WorkerSession> session = Attach(points[2].id, nullptr);
  ASSERT_TRUE(session);
  session->Detach();  // the node died under it
  SetJob(jobs[2], "NODE_FAIL|NodeDown|0:0");
  for (int k = 0; k < 3; ++k) {
    const std::string next = WaitJob(points[k].id, jobs[k]);
    ASSERT_FALSE(next.empty()) << "element " << k << " submitted again";
    EXPECT_NE(server::SlurmBaseJobId(next), server::SlurmBaseJobId(jobs[k]))
        << "a new job: " << next;
    EXPECT_EQ(Get(points[k].id).interruptions, 1) << k;
    // Alone (a single job named after the run), or with the sweep's other
    // points requeued at the same poll (a new array named after the sweep).
    const std::string args = ReadFile(fake_ + "/args." + server::SlurmBaseJobId(next));
    const std::string name = next.find('_') == std::string::npos ? points[k].id : sweep;
    EXPECT_NE(args.find("--job-name=drumsim-" + name + "\n"), std::string::npos)
        << next << ": " << args;
  }
  EXPECT_EQ(Get(points[3].id).slurm_job_id, jobs[3]) << "the fourth element is untouched";
  EXPECT_EQ(Get(points[3].id).interruptions, 0);
}

// Cancel of one pending element scancels "<array>_<task>" alone; the cancel
// of the whole sweep (every point, as CancelSweep does) is one scancel of the
// array job.
TEST_F(SlurmExecutorTest, CancelOfAPendingElementScancelsItAloneAndOfTheSweepScancelsTheArrayOnce) {
  StartExecutor();
  std::string sweep;
  std::vector<RunRecord> points = CreateSweep(3, &sweep);
  std::vector<std::string> jobs(3);
  ASSERT_TRUE(WaitFor([&] {
    for (int k = 0; k < 3; ++k) jobs[k] = Get(points[k].id).slurm_job_id;
    return !jobs[0].empty() && !jobs[1].empty() && !jobs[2].empty();
  }));
  const std::string array = server::SlurmBaseJobId(jobs[0]);
  ASSERT_TRUE(store_->RequestCancel(points[1].id).ok());
  EXPECT_TRUE(executor_->Cancel(points[1].id));
  ASSERT_TRUE(WaitFor([&] { return ReadFile(fake_ + "/scancelled") == jobs[1] + "\n"; }))
      << ReadFile(fake_ + "/scancelled");
  EXPECT_TRUE(WaitFor([&] { return executor_->ActiveCount() == 2; }));
  EXPECT_EQ(Get(points[1].id).state, RunState::kCancelled);
  EXPECT_EQ(sessions_.Find(points[1].id), nullptr) << "a worker that starts anyway is refused";
  EXPECT_EQ(Get(points[0].id).state, RunState::kQueued);

  // Element 0 runs; the rest of the sweep is cancelled.
  SetJob(jobs[0], "RUNNING|None|0:0");
  std::vector<drum::v1::DaemonMessage> sent;
  std::shared_ptr<server::WorkerSession> session = Attach(points[0].id, &sent);
  ASSERT_TRUE(session);
  for (int k : {0, 2}) {
    ASSERT_TRUE(store_->RequestCancel(points[k].id).ok());
    EXPECT_TRUE(executor_->Cancel(points[k].id));
  }
  ASSERT_TRUE(WaitFor([&] {
    return ReadFile(fake_ + "/scancelled") == jobs[1] + "\n" + array + "\n";
  })) << ReadFile(fake_ + "/scancelled");
  ASSERT_TRUE(sent.back().has_stop());
  EXPECT_FALSE(sent.back().stop().checkpoint());
  Report(session.get(), StatusCode::kCancelled, 1);
  for (const RunRecord& p : points) {
    ASSERT_TRUE(WaitFor([&] { return Get(p.id).state == RunState::kCancelled; })) << p.id;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(ReadFile(fake_ + "/scancelled"), jobs[1] + "\n" + array + "\n")
      << "nothing else was scancelled";
}

TEST(SlurmCliTest, SqueueLinesOfArraysAndNamesAreParsed) {
  TempDir dir;
  const std::string squeue = dir.File("squeue");
  const std::string script =
      "#!/bin/sh\necho \"$@\" > " + dir.File("argv") +
      "\n"
      "printf "
      "'42_0|drumsim-sweep-1|RUNNING|None\\n42_1|drumsim-sweep-1|PENDING|JobArrayTaskLimit\\n"
      "43|drumsim-run-x|COMPLETED|\\ngarbage\\n'\n";
  WriteScript(squeue, script.c_str());
  server::SlurmCli::Options o;
  o.squeue = squeue;
  server::SlurmCli cli(o);
  StatusOr<std::map<std::string, server::SlurmJobInfo>> named =
      cli.QueueByName({"drumsim-sweep-1", "drumsim-run-x"});
  ASSERT_TRUE(named.ok()) << named.status().ToString();
  EXPECT_EQ(ReadFile(dir.File("argv")),
            "-h -r -t all -o %i|%j|%T|%r --name=drumsim-sweep-1,drumsim-run-x\n");
  ASSERT_EQ(named->size(), 3u);
  EXPECT_EQ(named->at("42_1").name, "drumsim-sweep-1");
  EXPECT_EQ(named->at("42_1").state, "PENDING");
  EXPECT_EQ(named->at("42_1").reason, "JobArrayTaskLimit");
  EXPECT_EQ(named->at("43").state, "COMPLETED");
  EXPECT_EQ(server::SlurmBaseJobId("42_1"), "42");
  EXPECT_EQ(server::SlurmBaseJobId("43"), "43");
}

TEST(ArrayIndexTest, MalformedLinesAndMissingTasksAreNamed) {
  TempDir dir;
  std::ofstream(dir.File("ok.index")) << "0\trun-a\t/s/a.secret\n1\trun-b\t/s/b.secret\n";
  StatusOr<server::ArrayIndexEntry> e = server::ReadArrayIndex(dir.File("ok.index"), 1);
  ASSERT_TRUE(e.ok());
  EXPECT_EQ(e->run_id, "run-b");
  EXPECT_EQ(e->secret_file, "/s/b.secret");
  EXPECT_EQ(server::ReadArrayIndex(dir.File("ok.index"), 2).status().message(),
            "--array-index " + dir.File("ok.index") + ": no line for array task 2");
  std::ofstream(dir.File("bad.index")) << "0\trun-a\t/s/a.secret\nx\trun-b\t/s/b\n";
  EXPECT_NE(server::ReadArrayIndex(dir.File("bad.index"), 5)
                .status()
                .message()
                .find("line 2: task \"x\""),
            std::string::npos);
  EXPECT_EQ(server::ReadArrayIndex(dir.File("none.index"), 0).status().code(),
            StatusCode::kNotFound);
}

TEST(SlurmCliTest, ACommandThatHangsTimesOutAndOneThatIsMissingIsUnavailable) {
  StatusOr<server::CommandResult> slow = server::RunCommand({"sleep", "5"}, 0.2);
  ASSERT_TRUE(slow.ok());
  EXPECT_TRUE(slow->timed_out);
  server::SlurmCli::Options o;
  o.sbatch = "/nonexistent/sbatch";
  server::SlurmCli cli(o);
  EXPECT_EQ(cli.Submit({}).status().code(), StatusCode::kUnavailable);
  StatusOr<server::CommandResult> echo =
      server::RunCommand({"sh", "-c", "echo out; echo err >&2; exit 3"}, 5);
  ASSERT_TRUE(echo.ok());
  EXPECT_EQ(echo->exit_code, 3);
  EXPECT_EQ(echo->out, "out\n");
  EXPECT_EQ(echo->err, "err\n");
}

}  // namespace
}  // namespace drum::server_test
