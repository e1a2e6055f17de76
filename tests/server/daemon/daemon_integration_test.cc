// Over 600 lines: every case shares the DaemonTest / CliTest fixtures (a
// drumsimd child process and its store); one case per behaviour of the daemon.
// Integration tests: the real drumsimd process (DRUMSIMD_PATH) on a free loopback
// port with a real SQLite store in a temp dir, driven through drum_client.
// Scenes are tiny (three particles), so each run takes at most a few seconds.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <future>
#include <iterator>
#include <memory>
#include <mutex>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "drum/v1/drum_service.grpc.pb.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using RunMsg = drum::v1::Run;
using drum::v1::RunState;
using drum::v1::Sample;
using HealthStatus = grpc::health::v1::HealthCheckResponse;

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

struct WatchResult {
  std::vector<Sample> samples;
  int progress = 0;
  StatusOr<RunMsg> final_run = Status::Internal("not watched");
};

class DaemonTest : public ::testing::Test {
 protected:
  void StartDaemon(std::vector<std::string> extra_args = {"--workers", "2"}) {
    daemon_ = std::make_unique<DaemonProcess>(dir_.path(), std::move(extra_args));
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }

  DrumClient Client(double timeout = 10) {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = timeout;
    return DrumClient(o);
  }

  RunMsg Create(const nlohmann::json& scene, const std::string& request_id = "") {
    drum::v1::CreateRunRequest request;
    request.set_scene_json(scene.dump());
    request.set_request_id(request_id);
    StatusOr<RunMsg> run = Client().CreateRun(request);
    EXPECT_TRUE(run.ok()) << run.status().ToString();
    return run.ok() ? *run : RunMsg();
  }

  WatchResult Watch(const std::string& id, int64_t from = 0,
                    std::function<bool(const Sample&)> keep_going = nullptr) {
    WatchResult r;
    drum::v1::WatchRunRequest request;
    request.set_run_id(id);
    request.set_from_index(from);
    r.final_run = Client().WatchRun(
        request,
        [&](const drum::v1::WatchRunResponse& e) {
          if (e.has_sample()) {
            r.samples.push_back(e.sample());
            if (keep_going && !keep_going(e.sample())) return false;
          }
          if (e.has_progress()) ++r.progress;
          return true;
        },
        /*deadline_seconds=*/60);
    return r;
  }

  // Polls GetRun until `pred` holds; the last record (check pred on it).
  RunMsg WaitFor(const std::string& id, const std::function<bool(const RunMsg&)>& pred,
                 double seconds = 30) {
    const auto start = std::chrono::steady_clock::now();
    RunMsg last;
    while (SecondsSince(start) < Patience(seconds)) {
      StatusOr<RunMsg> r = Client().GetRun(id);
      if (r.ok()) {
        last = *r;
        if (pred(last)) return last;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return last;
  }

  static void ExpectConsecutive(const std::vector<Sample>& samples, int64_t from, int64_t count) {
    ASSERT_EQ(static_cast<int64_t>(samples.size()), count);
    for (int64_t k = 0; k < count; ++k) ASSERT_EQ(samples[k].index(), from + k) << "position " << k;
  }

  static bool SameSample(const Sample& a, const Sample& b) {
    return a.SerializeAsString() == b.SerializeAsString();
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(DaemonTest, CreateRunReturnsQueuedAndWatchStreamsEverySample) {
  StartDaemon();
  RunMsg created = Create(TinyScene(0.2, 0.001));
  EXPECT_EQ(created.state(), drum::v1::RUN_STATE_QUEUED);
  EXPECT_EQ(created.id().rfind("run-", 0), 0u);
  EXPECT_NE(created.scene_json().find("omega_rpm"), std::string::npos) << "scene is resolved";

  WatchResult w = Watch(created.id());
  ASSERT_TRUE(w.final_run.ok()) << w.final_run.status().ToString();
  EXPECT_EQ(w.final_run->state(), drum::v1::RUN_STATE_SUCCEEDED);
  ExpectConsecutive(w.samples, 0, 200);
  EXPECT_NEAR(w.samples.back().time(), 0.2, 1e-9);
  EXPECT_GT(w.samples.back().kinetic_rigid(), 0);

  StatusOr<RunMsg> got = Client().GetRun(created.id());
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(got->sample_count(), 200);
  EXPECT_EQ(got->attempts(), 1);
  EXPECT_GT(got->summary().steps(), 0);
  EXPECT_GT(got->summary().particle_steps_per_second(), 0);
  EXPECT_TRUE(got->has_finish_time());

  // From the middle of a finished run, and beyond its end.
  WatchResult middle = Watch(created.id(), 150);
  ASSERT_TRUE(middle.final_run.ok());
  ExpectConsecutive(middle.samples, 150, 50);
  for (size_t k = 0; k < middle.samples.size(); ++k) {
    EXPECT_TRUE(SameSample(middle.samples[k], w.samples[150 + k]));
  }
  WatchResult beyond = Watch(created.id(), 1000);
  ASSERT_TRUE(beyond.final_run.ok());
  EXPECT_TRUE(beyond.samples.empty());
}

// output.snapshot_interval: the daemon writes the run's ParaView series to
// <snapshots>/<run id>/ (default snapshots/ next to the store).
TEST_F(DaemonTest, RunWithSnapshotIntervalWritesAParaViewSeries) {
  StartDaemon();
  nlohmann::json scene = TinyScene(0.05, 0.01);
  scene["output"]["snapshot_interval"] = 0.01;
  RunMsg created = Create(scene);
  RunMsg done = WaitFor(created.id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_SUCCEEDED || r.state() == drum::v1::RUN_STATE_FAILED;
  });
  ASSERT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED) << done.failure_reason();
  const std::filesystem::path dir =
      std::filesystem::path(daemon_->store()).parent_path() / "snapshots" / created.id();
  ASSERT_TRUE(std::filesystem::exists(dir / "snapshots.pvd")) << dir;
  int vtp = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    vtp += e.path().extension() == ".vtp" && e.path().filename().string().starts_with("snapshot_");
  EXPECT_EQ(vtp, 6) << "t = 0 and every 0.01 s of 0.05 s";
  EXPECT_TRUE(std::filesystem::exists(dir / "drum_000005.vtp")) << "the drum beside each snapshot";
  // A run without the key writes no snapshots: its folder holds only particles.csv.
  RunMsg plain = Create(TinyScene(0.02, 0.01));
  WaitFor(plain.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.parent_path() / plain.id())) {
    EXPECT_EQ(e.path().filename(), "particles.csv");
    ++files;
  }
  EXPECT_EQ(files, 1);
}

TEST_F(DaemonTest, WatcherThatReconnectsFromItsIndexMissesNothing) {
  StartDaemon();
  RunMsg run = Create(TinyScene(40, 0.01));  // 4000 samples, a few seconds of work
  // Watch live until index 300, then disconnect while the run goes on.
  WatchResult first = Watch(run.id(), 0, [](const Sample& s) { return s.index() < 300; });
  ASSERT_FALSE(first.samples.empty());
  EXPECT_EQ(first.final_run.status().code(), StatusCode::kCancelled);
  const int64_t next = first.samples.back().index() + 1;
  // Ending the watch did not touch the run: still RUNNING, so the reconnect
  // below joins a live run from the middle (stored part, then live samples).
  StatusOr<RunMsg> meanwhile = Client().GetRun(run.id());
  ASSERT_TRUE(meanwhile.ok());
  EXPECT_EQ(meanwhile->state(), drum::v1::RUN_STATE_RUNNING);
  EXPECT_LT(meanwhile->sample_count(), 4000);
  WatchResult second = Watch(run.id(), next);
  ASSERT_TRUE(second.final_run.ok()) << second.final_run.status().ToString();
  EXPECT_EQ(second.final_run->state(), drum::v1::RUN_STATE_SUCCEEDED);
  std::vector<Sample> joined = first.samples;
  joined.insert(joined.end(), second.samples.begin(), second.samples.end());
  ExpectConsecutive(joined, 0, 4000);
  // Identical to one uninterrupted read of the stored run.
  WatchResult whole = Watch(run.id());
  ASSERT_EQ(whole.samples.size(), joined.size());
  for (size_t k = 0; k < joined.size(); ++k)
    ASSERT_TRUE(SameSample(joined[k], whole.samples[k])) << k;
  // Ending those watches did not touch the run.
  EXPECT_EQ(Client().GetRun(run.id())->attempts(), 1);
}

TEST_F(DaemonTest, TenWatchersAtOnceReceiveIdenticalSequences) {
  StartDaemon();
  RunMsg run = Create(TinyScene(10, 0.005));  // 2000 samples
  std::vector<WatchResult> results(10);
  std::vector<std::jthread> threads;
  for (int i = 0; i < 10; ++i) {
    threads.emplace_back([&, i] {
      std::this_thread::sleep_for(std::chrono::milliseconds(30 * i));  // join at different times
      results[i] = Watch(run.id());
    });
  }
  for (auto& t : threads) t.join();
  for (int i = 0; i < 10; ++i) {
    ASSERT_TRUE(results[i].final_run.ok()) << i << ": " << results[i].final_run.status().ToString();
    EXPECT_EQ(results[i].final_run->state(), drum::v1::RUN_STATE_SUCCEEDED);
    ExpectConsecutive(results[i].samples, 0, 2000);
    for (size_t k = 0; k < results[i].samples.size(); ++k) {
      ASSERT_TRUE(SameSample(results[i].samples[k], results[0].samples[k]))
          << "watcher " << i << " index " << k;
    }
  }
}

// A cancel stops the engine within a bounded amount of work: the run (100000
// samples, minutes of engine time) stores at most 1000 more samples after the
// cancel (1% of the run: the samples in flight to the store, up to one batch
// of 64, and the steps the engine makes while the stop reaches its worker
// process). Counted in samples, not seconds, so a loaded machine slows both
// sides alike; the 60 s deadline only catches a cancel that never arrives.
TEST_F(DaemonTest, CancelStopsARunningEngineWithinAThousandSamples) {
  StartDaemon();
  RunMsg run = Create(TinyScene(1000, 0.01));  // would take minutes
  RunMsg running = WaitFor(run.id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 10;
  });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING);

  StatusOr<RunMsg> cancel = Client().CancelRun(run.id());
  ASSERT_TRUE(cancel.ok()) << cancel.status().ToString();
  const int64_t at_cancel = cancel->sample_count();
  RunMsg cancelled = WaitFor(
      run.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_CANCELLED; }, 60);
  EXPECT_EQ(cancelled.state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_GE(at_cancel, 10);
  EXPECT_LE(cancelled.sample_count() - at_cancel, 1000)
      << "samples stored after the cancel: " << cancelled.sample_count() << " - " << at_cancel;
  std::fprintf(stderr, "cancel: %lld samples stored after CancelRun\n",
               static_cast<long long>(cancelled.sample_count() - at_cancel));

  // Idempotent; the stream of a cancelled run ends with its final record.
  StatusOr<RunMsg> again = Client().CancelRun(run.id());
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->state(), drum::v1::RUN_STATE_CANCELLED);
  WatchResult w = Watch(run.id());
  ASSERT_TRUE(w.final_run.ok());
  EXPECT_EQ(w.final_run->state(), drum::v1::RUN_STATE_CANCELLED);
  ExpectConsecutive(w.samples, 0, cancelled.sample_count());

  // A finished run cannot be cancelled; an unknown one is not found.
  RunMsg done = Create(TinyScene(0.05, 0.01));
  ASSERT_TRUE(Watch(done.id()).final_run.ok());
  EXPECT_EQ(Client().CancelRun(done.id()).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(Client().CancelRun("run-000000000000").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Client().GetRun("run-000000000000").status().code(), StatusCode::kNotFound);
}

// The paper's scale: 4500 one-millimetre grains in the paper's drum (placed
// on a lattice as explicit particles, so the rotating phase starts at once at
// the paper's cost per step), 10 rpm, A = 0.8 um, one sample per 1000 steps. A
// cancel stops the engine and records CANCELLED within 20 samples of the
// cancel (20000 steps, seconds of engine time, of the run's 60000 samples);
// the 60 s deadline only catches a cancel that never arrives.
TEST_F(DaemonTest, CancelStopsAPaperScaleRunWithinTwentySamples) {
  StartDaemon({"--workers", "1"});
  nlohmann::json particles = nlohmann::json::array();
  const double spacing = 1.05e-3, radius = 0.025 - 0.6e-3;
  for (double z = -radius; z <= radius && particles.size() < 4500; z += spacing) {
    for (double y = -radius; y <= radius && particles.size() < 4500; y += spacing) {
      if (y * y + z * z > radius * radius) continue;
      for (int i = -4; i <= 4 && particles.size() < 4500; ++i)
        particles.push_back({{"position", {i * spacing, y, z}}});
    }
  }
  ASSERT_EQ(particles.size(), 4500u);
  nlohmann::json scene = {{"particles", {{"explicit", particles}}},
                          {"time", {{"duration", 600}, {"sample_interval", 0.01}}}};
  RunMsg run = Create(scene);
  RunMsg running = WaitFor(
      run.id(),
      [](const RunMsg& r) {
        return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
      },
      60);
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING) << daemon_->Log();
  const auto start = std::chrono::steady_clock::now();
  StatusOr<RunMsg> cancel = Client().CancelRun(run.id());
  ASSERT_TRUE(cancel.ok()) << cancel.status().ToString();
  const int64_t at_cancel = cancel->sample_count();
  RunMsg cancelled = WaitFor(
      run.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_CANCELLED; }, 60);
  EXPECT_EQ(cancelled.state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_LE(cancelled.sample_count() - at_cancel, 20)
      << "samples stored after the cancel: " << cancelled.sample_count() << " - " << at_cancel;
  std::fprintf(stderr,
               "paper-scale cancel: %lld samples stored and %.3f s from CancelRun to CANCELLED\n",
               static_cast<long long>(cancelled.sample_count() - at_cancel), SecondsSince(start));
}

TEST_F(DaemonTest, CancelOfAQueuedRunEndsItsWatchers) {
  StartDaemon({"--workers", "1"});
  RunMsg busy = Create(TinyScene(1000, 0.01));
  WaitFor(busy.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
  RunMsg queued = Create(TinyScene(0.1, 0.01));
  WatchResult w;
  std::jthread watcher([&] { w = Watch(queued.id()); });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  StatusOr<RunMsg> c = Client().CancelRun(queued.id());
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->state(), drum::v1::RUN_STATE_CANCELLED);
  watcher.join();
  ASSERT_TRUE(w.final_run.ok()) << w.final_run.status().ToString();
  EXPECT_EQ(w.final_run->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_TRUE(w.samples.empty());
  ASSERT_TRUE(Client().CancelRun(busy.id()).ok());
}

TEST_F(DaemonTest, FailingRunIsRecordedAndDoesNotStallOthers) {
  StartDaemon({"--workers", "2"});
  // One particle shot at the wall at 2 km/s leaves the drum in the first step.
  nlohmann::json bad = TinyScene(0.5, 0.001);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  RunMsg failing = Create(bad);
  RunMsg good = Create(TinyScene(0.3, 0.001));
  WatchResult w = Watch(failing.id());
  ASSERT_TRUE(w.final_run.ok()) << w.final_run.status().ToString();
  EXPECT_EQ(w.final_run->state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_NE(w.final_run->failure_reason().find("escaped"), std::string::npos)
      << w.final_run->failure_reason();
  RunMsg ok = WaitFor(good.id(),
                      [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  EXPECT_EQ(ok.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(ok.sample_count(), 300);
  // GetRun of a failed run is OK and carries the reason.
  StatusOr<RunMsg> got = Client().GetRun(failing.id());
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_EQ(got->failure_reason(), w.final_run->failure_reason());
}

TEST_F(DaemonTest, RetriedCreateWithRequestIdReturnsTheSameRun) {
  StartDaemon();
  RunMsg a = Create(TinyScene(0.05, 0.01), "req-42");
  RunMsg b = Create(TinyScene(0.05, 0.01), "req-42");
  EXPECT_EQ(a.id(), b.id());
  EXPECT_EQ(b.request_id(), "req-42");
  drum::v1::CreateRunRequest other;
  other.set_scene_json(TinyScene(0.07, 0.01).dump());
  other.set_request_id("req-42");
  EXPECT_EQ(Client().CreateRun(other).status().code(), StatusCode::kAlreadyExists);
  StatusOr<drum::v1::ListRunsResponse> list = Client().ListRuns(drum::v1::ListRunsRequest());
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->runs_size(), 1);
}

TEST_F(DaemonTest, EveryValidationErrorIsInvalidArgumentNamingTheKeyPath) {
  StartDaemon();
  const struct {
    std::function<void(drum::v1::CreateRunRequest*)> set;
    std::string path;
    bool range;  // the message states the allowed range
  } cases[] = {
      {[](auto* r) { r->mutable_scene()->mutable_drum()->set_omega_rpm(500); }, "drum.omega_rpm",
       true},
      {[](auto* r) { r->mutable_scene()->mutable_drum()->set_diameter(-1); }, "drum.diameter",
       true},
      {[](auto* r) { r->mutable_scene()->mutable_contact()->set_restitution(1.5); },
       "contact.restitution", true},
      {[](auto* r) { r->mutable_scene()->mutable_contact()->set_collision_time(0); },
       "contact.collision_time", true},
      {[](auto* r) { r->mutable_scene()->mutable_particles()->set_count(0); }, "particles.count",
       true},
      {[](auto* r) { r->mutable_scene()->mutable_particles()->set_diameter(5); },
       "particles.diameter", true},
      {[](auto* r) { r->mutable_scene()->mutable_time()->set_dt(0.5); }, "time.dt", true},
      {[](auto* r) { r->mutable_scene()->mutable_time()->set_sample_interval(-1); },
       "time.sample_interval", true},
      {[](auto* r) { r->mutable_scene()->mutable_vibration()->set_amplitude(1); },
       "vibration.amplitude", true},
      {[](auto* r) {
         auto* g = r->mutable_scene()->mutable_gravity();
         g->set_z(-5000);
       },
       "gravity", true},
      {[](auto* r) {
         auto* p = r->mutable_scene()->mutable_particles()->add_explicit_();
         p->mutable_position()->set_z(1.0);
       },
       "particles.explicit[0].position", true},
      {[](auto* r) {
         r->mutable_scene()->mutable_contact()->set_wall_calibration(
             drum::v1::WALL_CALIBRATION_UNSPECIFIED);
       },
       "contact.wall_calibration", true},
      {[](auto* r) { r->set_scene_json(R"({"drum": {"omega_rpm": "fast"}})"); }, "drum.omega_rpm",
       false},
      {[](auto* r) { r->set_scene_json(R"({"drum": {"colour": "red"}})"); }, "drum.colour", false},
      {[](auto* r) { r->set_scene_json("[1, 2"); }, "scene_json", false},
      {[](auto* r) { r->set_request_id(std::string(300, 'x')); }, "request_id", false},
  };
  for (const auto& c : cases) {
    drum::v1::CreateRunRequest request;
    c.set(&request);
    StatusOr<RunMsg> run = Client().CreateRun(request);
    ASSERT_FALSE(run.ok()) << c.path;
    EXPECT_EQ(run.status().code(), StatusCode::kInvalidArgument)
        << c.path << ": " << run.status().ToString();
    EXPECT_NE(run.status().message().find(c.path), std::string::npos)
        << "expected \"" << c.path << "\" in: " << run.status().message();
    EXPECT_EQ(run.status().message().find("allowed") != std::string::npos, c.range)
        << c.path << ": " << run.status().message();
  }
  // Nothing was stored; other requests are checked too.
  StatusOr<drum::v1::ListRunsResponse> list = Client().ListRuns(drum::v1::ListRunsRequest());
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->runs_size(), 0);
  EXPECT_EQ(Client().GetRun("").status().code(), StatusCode::kInvalidArgument);
  drum::v1::WatchRunRequest negative;
  negative.set_run_id("run-000000000000");
  negative.set_from_index(-1);
  EXPECT_EQ(Client().WatchRun(negative, [](const auto&) { return true; }).status().code(),
            StatusCode::kInvalidArgument);
  drum::v1::ListRunsRequest bad_page;
  bad_page.set_page_token("not-a-token");
  EXPECT_EQ(Client().ListRuns(bad_page).status().code(), StatusCode::kInvalidArgument);
}

TEST_F(DaemonTest, FullQueueIsResourceExhausted) {
  StartDaemon({"--workers", "1", "--queue-limit", "2"});
  RunMsg busy = Create(TinyScene(1000, 0.01));
  WaitFor(busy.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
  RunMsg q1 = Create(TinyScene(0.05, 0.01), "q1");
  RunMsg q2 = Create(TinyScene(0.05, 0.01));
  EXPECT_EQ(q1.state(), drum::v1::RUN_STATE_QUEUED);
  EXPECT_EQ(q2.state(), drum::v1::RUN_STATE_QUEUED);
  drum::v1::CreateRunRequest third;
  third.set_scene_json(TinyScene(0.05, 0.01).dump());
  StatusOr<RunMsg> refused = Client().CreateRun(third);
  EXPECT_EQ(refused.status().code(), StatusCode::kResourceExhausted) << refused.status().ToString();
  // A retry of an accepted request still gets its run.
  third.set_request_id("q1");
  StatusOr<RunMsg> retry = Client().CreateRun(third);
  ASSERT_TRUE(retry.ok()) << retry.status().ToString();
  EXPECT_EQ(retry->id(), q1.id());
  // Room again once the queue moves.
  ASSERT_TRUE(Client().CancelRun(busy.id()).ok());
  WaitFor(q2.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  third.set_request_id("");
  EXPECT_TRUE(Client().CreateRun(third).ok());
}

TEST_F(DaemonTest, ListRunsIsNewestFirstPagedAndFiltered) {
  StartDaemon({"--workers", "1"});
  RunMsg busy = Create(TinyScene(1000, 0.01));
  WaitFor(busy.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
  std::vector<std::string> ids = {busy.id()};
  for (int i = 0; i < 4; ++i) ids.push_back(Create(TinyScene(0.05, 0.01)).id());
  ASSERT_TRUE(Client().CancelRun(ids[1]).ok());
  ASSERT_TRUE(Client().CancelRun(ids[3]).ok());

  std::vector<std::string> listed;
  drum::v1::ListRunsRequest request;
  request.set_page_size(2);
  int pages = 0;
  do {
    StatusOr<drum::v1::ListRunsResponse> page = Client().ListRuns(request);
    ASSERT_TRUE(page.ok()) << page.status().ToString();
    EXPECT_LE(page->runs_size(), 2);
    for (const auto& r : page->runs()) listed.push_back(r.id());
    request.set_page_token(page->next_page_token());
    ++pages;
  } while (!request.page_token().empty() && pages < 10);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(listed, std::vector<std::string>(ids.rbegin(), ids.rend()));

  auto count = [&](RunState state) {
    drum::v1::ListRunsRequest r;
    r.set_state(state);
    StatusOr<drum::v1::ListRunsResponse> page = Client().ListRuns(r);
    EXPECT_TRUE(page.ok());
    for (const auto& run : page->runs()) EXPECT_EQ(run.state(), state);
    return page.ok() ? page->runs_size() : -1;
  };
  EXPECT_EQ(count(drum::v1::RUN_STATE_RUNNING), 1);
  EXPECT_EQ(count(drum::v1::RUN_STATE_QUEUED), 2);
  EXPECT_EQ(count(drum::v1::RUN_STATE_CANCELLED), 2);
  ASSERT_TRUE(Client().CancelRun(busy.id()).ok());
}

TEST_F(DaemonTest, KillNineMidRunThenRestartLosesNothingAndFinishesTheRun) {
  StartDaemon({"--workers", "1"});
  RunMsg done = Create(TinyScene(0.2, 0.001));
  ASSERT_EQ(
      WaitFor(done.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; })
          .state(),
      drum::v1::RUN_STATE_SUCCEEDED);
  RunMsg victim = Create(TinyScene(15, 0.01));  // 1500 samples
  WatchResult before = Watch(victim.id(), 0, [](const Sample& s) { return s.index() < 99; });
  ASSERT_GE(before.samples.size(), 100u);
  RunMsg running = WaitFor(victim.id(), [](const RunMsg& r) { return r.sample_count() >= 100; });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING);

  daemon_->Signal(SIGKILL);
  EXPECT_EQ(daemon_->Wait(10), 128 + SIGKILL);
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();

  RunMsg finished = WaitFor(
      victim.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; }, 60);
  ASSERT_EQ(finished.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(finished.attempts(), 2);
  EXPECT_EQ(finished.sample_count(), 1500);
  WatchResult after = Watch(victim.id());
  ASSERT_TRUE(after.final_run.ok());
  ExpectConsecutive(after.samples, 0, 1500);
  // The restart reproduced the samples stored before the crash exactly.
  for (size_t k = 0; k < before.samples.size(); ++k) {
    ASSERT_TRUE(SameSample(before.samples[k], after.samples[k])) << k;
  }
  // The run finished before the crash is intact.
  StatusOr<RunMsg> first = Client().GetRun(done.id());
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(first->sample_count(), 200);
  EXPECT_EQ(first->attempts(), 1);
  EXPECT_NE(daemon_->Log().find("requeued"), std::string::npos);
}

// The samples of a run, compared with those of a fresh run of the same scene
// (in the same daemon build): bit-identical, index by index.
void ExpectSameSeries(const std::vector<Sample>& got, const std::vector<Sample>& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t k = 0; k < got.size(); ++k) {
    ASSERT_EQ(got[k].SerializeAsString(), want[k].SerializeAsString()) << "sample " << k;
  }
}

// A run whose resolved scene equals one this binary already computed takes
// that run's samples and summary (summary.reused_from_run) instead of running;
// with --no-reuse-results it is computed, and comes out identical.
TEST_F(DaemonTest, IdenticalRunReusesTheComputedResultUnlessTurnedOff) {
  StartDaemon({"--workers", "1"});
  const nlohmann::json scene = TinyScene(2, 0.01);
  RunMsg first = Create(scene);
  RunMsg a = WaitFor(first.id(),
                     [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  ASSERT_EQ(a.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_TRUE(a.summary().reused_from_run().empty());
  EXPECT_FALSE(a.summary().build_id().empty());

  RunMsg second = Create(scene);
  RunMsg b = WaitFor(second.id(),
                     [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  ASSERT_EQ(b.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(b.summary().reused_from_run(), first.id());
  EXPECT_EQ(b.sample_count(), a.sample_count());
  EXPECT_EQ(b.summary().delta_k_min(), a.summary().delta_k_min());
  ExpectSameSeries(Watch(second.id()).samples, Watch(first.id()).samples);
  EXPECT_NE(daemon_->Log().find("identical to run " + first.id()), std::string::npos);

  nlohmann::json other = scene;
  other["drum"]["omega_rpm"] = 20;
  RunMsg third = Create(other);
  RunMsg c = WaitFor(third.id(),
                     [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  EXPECT_TRUE(c.summary().reused_from_run().empty()) << "a different scene is computed";

  daemon_->Signal(SIGTERM);
  ASSERT_EQ(daemon_->Wait(15), 0);
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--no-reuse-results"});
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  RunMsg fourth = Create(scene);
  RunMsg d = WaitFor(fourth.id(),
                     [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; });
  ASSERT_EQ(d.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_TRUE(d.summary().reused_from_run().empty());
  ExpectSameSeries(Watch(fourth.id()).samples,
                   Watch(first.id()).samples);  // determinism, recomputed
}

// SIGTERM mid-run: the engine checkpoints (after the worker persisted every
// sample so far), the run goes back to QUEUED, and the next start continues it
// from the checkpoint: the same 3000 samples as an uninterrupted run, and the
// checkpoint is gone once the run SUCCEEDED.
TEST_F(DaemonTest, DrainCheckpointsAndTheRestartContinuesBitIdentically) {
  // --no-reuse-results: the reference run below must be computed, not copied.
  StartDaemon({"--workers", "1", "--checkpoint-interval", "0", "--no-reuse-results"});
  const nlohmann::json scene = TinyScene(30, 0.01);
  RunMsg victim = Create(scene);
  WaitFor(victim.id(), [](const RunMsg& r) { return r.sample_count() >= 100; });
  daemon_->Signal(SIGTERM);
  ASSERT_EQ(daemon_->Wait(15), 0) << daemon_->Log();
  const std::string checkpoint = dir_.path() + "/checkpoints/" + victim.id() + ".ckpt";
  EXPECT_TRUE(std::filesystem::exists(checkpoint)) << daemon_->Log();
  EXPECT_NE(daemon_->Log().find("continues from its checkpoint at the next start"),
            std::string::npos)
      << daemon_->Log();

  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  RunMsg finished = WaitFor(
      victim.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; }, 60);
  ASSERT_EQ(finished.state(), drum::v1::RUN_STATE_SUCCEEDED) << daemon_->Log();
  EXPECT_EQ(finished.attempts(), 2);
  EXPECT_EQ(finished.interruptions(), 0) << "a drain is not a crash";
  EXPECT_GT(finished.summary().resumed_from_step(), 100 * 1000);
  EXPECT_FALSE(std::filesystem::exists(checkpoint));
  EXPECT_NE(daemon_->Log().find("continued from its checkpoint at step"), std::string::npos);

  RunMsg reference = Create(scene);
  WaitFor(
      reference.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; },
      60);
  WatchResult resumed = Watch(victim.id()), fresh = Watch(reference.id());
  ExpectConsecutive(resumed.samples, 0, 3000);
  ExpectSameSeries(resumed.samples, fresh.samples);
  ASSERT_TRUE(resumed.final_run.ok() && fresh.final_run.ok());
  EXPECT_EQ(resumed.final_run->summary().delta_k_min(), fresh.final_run->summary().delta_k_min());
}

// kill -9 with periodic checkpoints: the restart continues from the last one
// (not from the beginning) and still reproduces the uninterrupted series; a
// run that is RUNNING at --max-interruptions crashes is FAILED, not requeued.
TEST_F(DaemonTest, KillNineResumesFromThePeriodicCheckpointAndCrashLoopsEnd) {
  StartDaemon({"--workers", "1", "--checkpoint-interval", "0.1", "--max-interruptions", "2",
               "--no-reuse-results"});
  const nlohmann::json scene = TinyScene(30, 0.01);
  RunMsg victim = Create(scene);
  const std::string checkpoint = dir_.path() + "/checkpoints/" + victim.id() + ".ckpt";
  WaitFor(victim.id(), [&](const RunMsg& r) {
    return r.sample_count() >= 200 && std::filesystem::exists(checkpoint);
  });
  daemon_->Signal(SIGKILL);
  EXPECT_EQ(daemon_->Wait(10), 128 + SIGKILL);
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  RunMsg finished = WaitFor(
      victim.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; }, 60);
  ASSERT_EQ(finished.state(), drum::v1::RUN_STATE_SUCCEEDED) << daemon_->Log();
  EXPECT_EQ(finished.interruptions(), 1);
  EXPECT_GT(finished.summary().resumed_from_step(), 0);
  RunMsg reference = Create(scene);
  WaitFor(
      reference.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; },
      60);
  ExpectSameSeries(Watch(victim.id()).samples, Watch(reference.id()).samples);

  // A run the daemon keeps dying under: requeued after the first crash, FAILED at the second.
  RunMsg crasher = Create(TinyScene(1000, 0.01));
  RunMsg behind = Create(TinyScene(0.05, 0.01));
  for (int crash = 1; crash <= 2; ++crash) {
    WaitFor(crasher.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
    daemon_->Signal(SIGKILL);
    EXPECT_EQ(daemon_->Wait(10), 128 + SIGKILL);
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  StatusOr<RunMsg> failed = Client().GetRun(crasher.id());
  ASSERT_TRUE(failed.ok());
  EXPECT_EQ(failed->state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_NE(failed->failure_reason().find("daemon restart"), std::string::npos)
      << failed->failure_reason();
  EXPECT_EQ(failed->interruptions(), 2);
  EXPECT_EQ(WaitFor(behind.id(),
                    [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_SUCCEEDED; })
                .state(),
            drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_FALSE(std::filesystem::exists(dir_.path() + "/checkpoints/" + crasher.id() + ".ckpt"))
      << "a failed run's checkpoint is removed at start-up";
}

// During the start-up delay health is NOT_SERVING and the API refuses work
// with UNAVAILABLE (a create may land only once the store is recovered; no
// create ever gets another code); then SERVING, under both names.
TEST_F(DaemonTest, HealthIsNotServingDuringStartup) {
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--startup-delay-ms", "1500"});
  daemon_->Start();
  int not_serving = 0, unavailable = 0;
  std::vector<std::string> other_codes;
  bool saw_serving = false;
  const auto start = std::chrono::steady_clock::now();
  while (!saw_serving && SecondsSince(start) < 60) {
    DrumClient client = Client(5);  // fresh channel: no reconnect backoff
    auto s = client.CheckHealth();
    if (s.ok() && *s == HealthStatus::SERVING) saw_serving = true;
    if (s.ok() && *s == HealthStatus::NOT_SERVING) {
      ++not_serving;
      drum::v1::CreateRunRequest r;
      r.set_scene_json(TinyScene(0.05, 0.01).dump());
      StatusOr<RunMsg> created = client.CreateRun(r);
      if (!created.ok() && created.status().code() == StatusCode::kUnavailable) ++unavailable;
      if (!created.ok() && created.status().code() != StatusCode::kUnavailable) {
        other_codes.push_back(created.status().ToString());
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_GT(not_serving, 0) << "health must be NOT_SERVING before the store is open";
  EXPECT_GT(unavailable, 0) << "CreateRun must be refused before the store is open";
  EXPECT_TRUE(other_codes.empty()) << other_codes.front();
  ASSERT_TRUE(saw_serving) << daemon_->Log();
  // The API answers by its own name too; an unknown name is NOT_FOUND.
  EXPECT_EQ(*Client().CheckHealth("drum.v1.DrumService"), HealthStatus::SERVING);
  EXPECT_EQ(Client().CheckHealth("no.such.Service").status().code(), StatusCode::kNotFound);
}

// A health watch opened before SIGTERM sees SERVING, then NOT_SERVING; once it
// has, the process still runs through --drain-grace-ms, reports NOT_SERVING
// under both names, and refuses every create with UNAVAILABLE.
TEST_F(DaemonTest, HealthIsNotServingDuringTheDrainAndCreatesAreRefused) {
  StartDaemon({"--workers", "1", "--drain-grace-ms", "4000"});
  std::mutex seen_mu;
  std::vector<HealthStatus::ServingStatus> seen;  // GUARDED_BY(seen_mu)
  std::atomic<bool> health_open{false};
  std::promise<void> not_serving;
  std::jthread health_watch([&] {
    Client().WatchHealth(
        [&](HealthStatus::ServingStatus s) {
          {
            std::lock_guard<std::mutex> lock(seen_mu);
            seen.push_back(s);
          }
          health_open = true;
          if (s == HealthStatus::NOT_SERVING) not_serving.set_value();
          return s != HealthStatus::NOT_SERVING;
        },
        60);
  });
  const auto opened = std::chrono::steady_clock::now();
  while (!health_open && SecondsSince(opened) < 30) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(health_open) << "the health watch did not open";
  daemon_->Signal(SIGTERM);
  ASSERT_EQ(not_serving.get_future().wait_for(std::chrono::seconds(30)), std::future_status::ready)
      << daemon_->Log();
  DrumClient client = Client(5);
  StatusOr<HealthStatus::ServingStatus> whole = client.CheckHealth();
  StatusOr<HealthStatus::ServingStatus> api = client.CheckHealth("drum.v1.DrumService");
  ASSERT_TRUE(whole.ok() && api.ok()) << "the daemon must still answer during the grace";
  EXPECT_EQ(*whole, HealthStatus::NOT_SERVING);
  EXPECT_EQ(*api, HealthStatus::NOT_SERVING);
  for (int i = 0; i < 5; ++i) {
    drum::v1::CreateRunRequest r;
    r.set_scene_json(TinyScene(0.05, 0.01).dump());
    r.set_request_id("after-not-serving-" + std::to_string(i));
    StatusOr<RunMsg> refused = client.CreateRun(r);
    EXPECT_EQ(refused.status().code(), StatusCode::kUnavailable) << refused.status().ToString();
  }
  EXPECT_EQ(daemon_->Wait(30), 0) << "drumsimd exits 0 after draining";
  health_watch.join();
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(seen.front(), HealthStatus::SERVING);
  EXPECT_EQ(seen.back(), HealthStatus::NOT_SERVING);
  StatusOr<std::unique_ptr<storage::RunStore>> store = storage::RunStore::Open(daemon_->store());
  ASSERT_TRUE(store.ok());
  EXPECT_EQ((*store)->CountRuns(storage::RunState::kQueued), 0) << "nothing stored after the flip";
}

// The running run's watcher ends UNAVAILABLE after its samples; the run is
// QUEUED again and runs at the next start (from its checkpoint;
// DrainCheckpointsAndTheRestartContinuesBitIdentically checks that).
TEST_F(DaemonTest, DrainRequeuesTheRunningRun) {
  StartDaemon({"--workers", "1"});
  RunMsg run = Create(TinyScene(1000, 0.01));
  WaitFor(run.id(), [](const RunMsg& r) {
    return r.state() == drum::v1::RUN_STATE_RUNNING && r.sample_count() > 0;
  });
  std::atomic<bool> run_watch_open{false};
  WatchResult w;
  std::jthread run_watch([&] {
    w = Watch(run.id(), 0, [&](const Sample&) {
      run_watch_open = true;
      return true;
    });
  });
  const auto opened = std::chrono::steady_clock::now();
  while (!run_watch_open && SecondsSince(opened) < 30) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(run_watch_open) << "the watch did not open";
  daemon_->Signal(SIGTERM);
  EXPECT_EQ(daemon_->Wait(30), 0) << "drumsimd exits 0 after draining";
  run_watch.join();
  EXPECT_EQ(w.final_run.status().code(), StatusCode::kUnavailable)
      << w.final_run.status().ToString();
  EXPECT_FALSE(w.samples.empty());
  {
    StatusOr<std::unique_ptr<storage::RunStore>> store = storage::RunStore::Open(daemon_->store());
    ASSERT_TRUE(store.ok());
    EXPECT_EQ((*store)->GetRun(run.id())->state, storage::RunState::kQueued);
  }
  daemon_->Start();
  RunMsg again = WaitFor(
      run.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; }, 60);
  EXPECT_EQ(again.state(), drum::v1::RUN_STATE_RUNNING);
  EXPECT_EQ(again.attempts(), 2);
  ASSERT_TRUE(Client().CancelRun(run.id()).ok());
}

// During --drain-grace-ms no run starts: the one worker, freed by a cancel
// once health says NOT_SERVING, leaves the queued run alone.
TEST_F(DaemonTest, NoRunStartsDuringTheDrainGrace) {
  StartDaemon({"--workers", "1", "--drain-grace-ms", "4000"});
  RunMsg running = Create(TinyScene(1000, 0.01));
  RunMsg queued = Create(TinyScene(0.05, 0.01));
  WaitFor(running.id(), [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
  std::atomic<bool> health_open{false};
  std::promise<void> not_serving;
  std::jthread health_watch([&] {
    Client().WatchHealth(
        [&](HealthStatus::ServingStatus s) {
          health_open = true;
          if (s == HealthStatus::NOT_SERVING) not_serving.set_value();
          return s != HealthStatus::NOT_SERVING;
        },
        60);
  });
  const auto opened = std::chrono::steady_clock::now();
  while (!health_open && SecondsSince(opened) < 30) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(health_open);
  daemon_->Signal(SIGTERM);
  ASSERT_EQ(not_serving.get_future().wait_for(std::chrono::seconds(30)), std::future_status::ready);
  ASSERT_TRUE(Client().CancelRun(running.id()).ok());
  EXPECT_EQ(daemon_->Wait(30), 0) << daemon_->Log();
  health_watch.join();
  StatusOr<std::unique_ptr<storage::RunStore>> store = storage::RunStore::Open(daemon_->store());
  ASSERT_TRUE(store.ok());
  StatusOr<storage::RunRecord> left = (*store)->GetRun(queued.id());
  ASSERT_TRUE(left.ok());
  EXPECT_EQ(left->state, storage::RunState::kQueued);
  EXPECT_EQ(left->attempts, 0) << "a run was claimed after NOT_SERVING\n" << daemon_->Log();
}

// The unix time of the daemon's drain line ("2026-12-18T13:05:09.123Z info
// SIGTERM received: draining (NOT_SERVING)..."), truncated to the millisecond
// as logged; -1 if the log has none.
double DrainLineTime(const std::string& log) {
  const size_t at = log.find("received: draining (NOT_SERVING)");
  if (at == std::string::npos) return -1;
  const size_t line = log.rfind('\n', at) == std::string::npos ? 0 : log.rfind('\n', at) + 1;
  std::tm tm{};
  int ms = 0;
  if (std::sscanf(log.c_str() + line, "%d-%d-%dT%d:%d:%d.%dZ", &tm.tm_year, &tm.tm_mon, &tm.tm_mday,
                  &tm.tm_hour, &tm.tm_min, &tm.tm_sec, &ms) != 7) {
    return -1;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  return static_cast<double>(timegm(&tm)) + ms / 1000.0;
}

// A scene of 2000 explicit particles on a grid in the paper's drum: about
// 100 kB of JSON, so each create spends a while in validation, the window in
// which a create is under way while the drain begins.
nlohmann::json GridScene() {
  nlohmann::json particles = nlohmann::json::array();
  for (int i = -3; i <= 3 && particles.size() < 2000; ++i) {
    for (int j = -19; j <= 19 && particles.size() < 2000; ++j) {
      for (int k = -19; k <= 19 && particles.size() < 2000; ++k) {
        const double y = j * 0.0012, z = k * 0.0012;
        if (std::sqrt(y * y + z * z) > 0.023) continue;
        particles.push_back({{"position", {i * 0.0012, y, z}}});
      }
    }
  }
  return {{"particles", {{"explicit", particles}}},
          {"time", {{"duration", 0.002}, {"sample_interval", 0.001}}}};
}

// 30 drains (three tests of 10, so each stays within the CTest timeout), each
// under 4 clients that submit GridScene runs as fast as they are answered and go
// on through the drain until they have been refused three times. Per drain: no
// run is stored after the NOT_SERVING line (its created_at is before the line's
// millisecond ends), every acknowledged create is stored QUEUED (or ran), every
// refusal is UNAVAILABLE, and no refused create is stored.
class DrainUnderLoadTest : public DaemonTest, public ::testing::WithParamInterface<int> {};

TEST_P(DrainUnderLoadTest, TenDrainsUnderFourSubmittingClientsStoreNothingAfterNotServing) {
  constexpr int kDrains = 10, kClients = 4, kBeforeSignal = 3, kRefusalsEach = 3;
  int late_runs = 0, lost = 0, wrong_code = 0, refused_but_stored = 0, acknowledged_total = 0;
  std::vector<std::string> problems;
  const std::string scene = GridScene().dump();
  for (int drain = 0; drain < kDrains; ++drain) {
    TempDir dir;
    DaemonProcess daemon(dir.path(), {"--workers", "1", "--drain-grace-ms", "200"});
    daemon.Start();
    ASSERT_TRUE(daemon.WaitServing(30)) << daemon.Log();
    std::mutex mu;
    std::vector<std::string> acknowledged;      // run ids; GUARDED_BY(mu)
    std::vector<std::string> refused_requests;  // GUARDED_BY(mu)
    std::vector<std::string> refusal_statuses;  // non-UNAVAILABLE ones; GUARDED_BY(mu)
    std::atomic<int> ready{0};
    std::vector<std::jthread> clients;
    for (int c = 0; c < kClients; ++c) {
      clients.emplace_back([&, c] {
        DrumClient::Options o;
        o.server = daemon.address();
        o.timeout_seconds = 60;
        DrumClient client(o);
        int refusals = 0;
        for (int n = 0; refusals < kRefusalsEach; ++n) {
          drum::v1::CreateRunRequest r;
          r.set_scene_json(scene);
          r.set_request_id("d" + std::to_string(GetParam() * kDrains + drain) + "-c" +
                           std::to_string(c) + "-" + std::to_string(n));
          StatusOr<RunMsg> run = client.CreateRun(r);
          std::lock_guard<std::mutex> lock(mu);
          if (run.ok()) {
            acknowledged.push_back(run->id());
          } else {
            ++refusals;
            refused_requests.push_back(r.request_id());
            if (run.status().code() != StatusCode::kUnavailable) {
              refusal_statuses.push_back(run.status().ToString());
            }
          }
          if (n + 1 == kBeforeSignal) ++ready;
        }
      });
    }
    while (ready < kClients) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    daemon.Signal(SIGTERM);
    for (auto& t : clients) t.join();
    ASSERT_EQ(daemon.Wait(60), 0) << daemon.Log();
    const double line_time = DrainLineTime(daemon.Log());
    ASSERT_GT(line_time, 0) << daemon.Log();

    StatusOr<std::unique_ptr<storage::RunStore>> store = storage::RunStore::Open(daemon.store());
    ASSERT_TRUE(store.ok());
    std::vector<storage::RunRecord> stored;
    std::string token;
    do {
      StatusOr<std::vector<storage::RunRecord>> page =
          (*store)->ListRuns(std::nullopt, 1000, token, &token);
      ASSERT_TRUE(page.ok()) << page.status().ToString();
      stored.insert(stored.end(), page->begin(), page->end());
    } while (!token.empty());
    std::set<std::string> stored_ids, stored_requests;
    for (const storage::RunRecord& r : stored) {
      stored_ids.insert(r.id);
      stored_requests.insert(r.request_id);
      // The line's clock is truncated to the millisecond.
      if (r.created_at >= line_time + 0.001) {
        ++late_runs;
        problems.push_back(
            "drain " + std::to_string(drain) + ": run " + r.id + " (" + r.request_id + ") stored " +
            std::to_string((r.created_at - line_time) * 1000) + " ms after the NOT_SERVING line");
      }
    }
    for (const std::string& id : acknowledged) {
      ++acknowledged_total;
      StatusOr<storage::RunRecord> r = (*store)->GetRun(id);
      if (!r.ok() ||
          (r->state != storage::RunState::kQueued && r->state != storage::RunState::kSucceeded)) {
        ++lost;
        problems.push_back("drain " + std::to_string(drain) + ": acknowledged run " + id + " is " +
                           (r.ok() ? storage::RunStateName(r->state) : r.status().ToString()));
      }
    }
    for (const std::string& request : refused_requests) {
      if (stored_requests.count(request) != 0) {
        ++refused_but_stored;
        problems.push_back("drain " + std::to_string(drain) + ": refused " + request +
                           " was stored");
      }
    }
    wrong_code += static_cast<int>(refusal_statuses.size());
    for (const std::string& s : refusal_statuses) {
      problems.push_back("drain " + std::to_string(drain) + ": refused with " + s);
    }
  }
  std::string all;
  for (const std::string& p : problems) all += p + "\n";
  EXPECT_EQ(late_runs, 0) << all;
  EXPECT_EQ(lost, 0) << all;
  EXPECT_EQ(refused_but_stored, 0) << all;
  EXPECT_EQ(wrong_code, 0) << all;
  EXPECT_GE(acknowledged_total, kDrains * kClients * kBeforeSignal);
  std::printf("%d drains, %d acknowledged creates, %d stored after the NOT_SERVING line\n", kDrains,
              acknowledged_total, late_runs);
}

INSTANTIATE_TEST_SUITE_P(ThirtyDrains, DrainUnderLoadTest, ::testing::Range(0, 3));

// grpc.reflection.v1alpha list_services through a generic call (no reflection
// client library is installed): the status and the raw response bytes.
std::pair<grpc::Status, std::string> ListServicesByReflection(const std::string& address) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  const std::string request("\x3a\x00", 2);  // ServerReflectionRequest{list_services: ""}
  grpc::Slice slice(request);
  grpc::ByteBuffer in(&slice, 1), out;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
                 grpc::StubOptions(), &in, &out, [&done](grpc::Status s) { done.set_value(s); });
  grpc::Status status = done.get_future().get();
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (status.ok() && out.Dump(&slices).ok()) {
    for (const auto& sl : slices)
      bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  }
  return {status, bytes};
}

TEST_F(DaemonTest, ReflectionIsServedOnlyWithTheFlag) {
  StartDaemon({"--workers", "1", "--reflection"});
  auto [status, bytes] = ListServicesByReflection(daemon_->address());
  ASSERT_TRUE(status.ok()) << status.error_message();
  EXPECT_NE(bytes.find("drum.v1.DrumService"), std::string::npos);
  EXPECT_NE(bytes.find("grpc.health.v1.Health"), std::string::npos);

  TempDir other_dir;
  DaemonProcess plain(other_dir.path(), {"--workers", "1"});
  plain.Start();
  ASSERT_TRUE(plain.WaitServing(20)) << plain.Log();
  EXPECT_EQ(ListServicesByReflection(plain.address()).first.error_code(),
            grpc::StatusCode::UNIMPLEMENTED);
}

TEST_F(DaemonTest, PrintConfigShowsTheEffectiveConfig) {
  std::ofstream(dir_.File("c.toml")) << "workers = 3\nqueue-limit = 9\n";
  const std::string cmd = std::string(DRUMSIMD_PATH) + " --config " + dir_.File("c.toml") +
                          " --queue-limit 4 --print-config";
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string out;
  char buf[512];
  while (fgets(buf, sizeof(buf), p) != nullptr) out += buf;
  EXPECT_EQ(pclose(p), 0);
  EXPECT_NE(out.find("\nworkers = 3\n"), std::string::npos) << out;
  EXPECT_NE(out.find("\nqueue-limit = 4\n"), std::string::npos) << out;
  EXPECT_NE(out.find("\nlisten = \"127.0.0.1:50051\"\n"), std::string::npos) << out;
}

// Logs: UTC timestamps with the zone, one request line per call with its
// request id and peer (debug for reads, info for Create/Cancel), the client's
// x-request-id kept and echoed, the daemon's own id otherwise.
TEST_F(DaemonTest, LogsNameEachCallsRequestIdAndPeerInUtc) {
  StartDaemon({"--workers", "1", "--log-level", "debug"});
  auto channel = grpc::CreateChannel(daemon_->address(), grpc::InsecureChannelCredentials());
  auto stub = drum::v1::DrumService::NewStub(channel);
  grpc::ClientContext ctx;
  ctx.AddMetadata("x-request-id", "lab-run-42");
  drum::v1::ListRunsRequest request;
  drum::v1::ListRunsResponse response;
  ASSERT_TRUE(stub->ListRuns(&ctx, request, &response).ok());
  auto echoed = ctx.GetServerInitialMetadata().find("x-request-id");
  ASSERT_NE(echoed, ctx.GetServerInitialMetadata().end());
  EXPECT_EQ(std::string(echoed->second.data(), echoed->second.size()), "lab-run-42");

  grpc::ClientContext bad;
  bad.AddMetadata("x-request-id", "has spaces in it");
  drum::v1::GetRunRequest get;
  get.set_run_id("run-000000000000");
  drum::v1::Run run;
  EXPECT_EQ(stub->GetRun(&bad, get, &run).error_code(), grpc::StatusCode::NOT_FOUND);
  auto drawn = bad.GetServerInitialMetadata().find("x-request-id");
  ASSERT_NE(drawn, bad.GetServerInitialMetadata().end());
  const std::string drawn_id(drawn->second.data(), drawn->second.size());
  EXPECT_EQ(drawn_id.rfind("d-", 0), 0u) << drawn_id;

  RunMsg created = Create(TinyScene(0.02, 0.01));
  std::string log;
  for (int i = 0; i < 50; ++i) {  // the log is flushed line by line; give it a moment
    log = daemon_->Log();
    if (log.find("rpc CreateRun") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_NE(log.find("rpc ListRuns req=lab-run-42 peer=ipv4:127.0.0.1:"), std::string::npos) << log;
  EXPECT_NE(log.find("rpc GetRun req=" + drawn_id + " peer="), std::string::npos) << log;
  EXPECT_NE(log.find("-> NOT_FOUND: "), std::string::npos) << log;
  const size_t queued = log.find("run " + created.id() + " QUEUED req=d-");
  EXPECT_NE(queued, std::string::npos) << log;
  // The line starts with an ISO 8601 UTC time: 2026-12-18T13:05:09.123Z
  const size_t line = log.rfind('\n', queued) + 1;
  ASSERT_GT(queued, line + 24);
  EXPECT_EQ(log[line + 10], 'T') << log.substr(line, 40);
  EXPECT_EQ(log[line + 23], 'Z') << log.substr(line, 40);
}

// The drumsim client commands against the daemon.
class CliTest : public DaemonTest {
 protected:
  // Runs drumsim with DRUMSIM_SERVER pointing at the daemon; stdout into *out.
  int Drumsim(const std::string& args, std::string* out, const std::string& server = "") {
    const std::string cmd = "DRUMSIM_SERVER=" + (server.empty() ? daemon_->address() : server) +
                            " " + DRUMSIM_PATH + " " + args + " 2>" + dir_.File("cli.err");
    FILE* p = popen(cmd.c_str(), "r");
    if (p == nullptr) return -1;
    out->clear();
    char buf[4096];
    while (fgets(buf, sizeof(buf), p) != nullptr) *out += buf;
    int status = pclose(p);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
};

// samples.csv of a local `drumsim run`, `drumsim export` of the same scene run
// by the daemon and the lines of a piped `drumsim watch` are one format (the
// engine's field table, client/sample_csv.h): the same header and the same
// bytes (explicit particles, so the runs are identical), the watch lines
// space-separated. The contact observables are in all three.
TEST_F(CliTest, LocalSamplesCsvExportAndWatchLinesAgree) {
  StartDaemon();
  std::ofstream(dir_.File("tiny.json")) << TinyScene(0.05, 0.001).dump();
  std::string out;
  ASSERT_EQ(
      Drumsim("submit --scene " + dir_.File("tiny.json") + " --set drum.omega_rpm=20 --wait", &out),
      0)
      << out;
  const std::string id = out.substr(0, out.find('\n'));
  std::string with_build;
  ASSERT_EQ(Drumsim("export " + id, &with_build), 0);
  // Every exported row ends with the run's id and the build that ran it; without
  // those two columns the export is samples.csv.
  StatusOr<drum::v1::Run> stored = Client().GetRun(id);
  ASSERT_TRUE(stored.ok());
  const std::string build = stored->summary().build_version();
  ASSERT_FALSE(build.empty());
  std::string exported;
  for (size_t at = 0; at < with_build.size();) {
    const size_t nl = with_build.find('\n', at);
    std::string line = with_build.substr(at, nl - at);
    const std::string tail = at == 0 ? ",run_id,build_version" : "," + id + "," + build;
    ASSERT_GE(line.size(), tail.size());
    EXPECT_EQ(line.substr(line.size() - tail.size()), tail) << line;
    exported += line.substr(0, line.size() - tail.size()) + "\n";
    at = nl + 1;
  }
  ASSERT_EQ(Drumsim("run --scene " + dir_.File("tiny.json") +
                        " --set drum.omega_rpm=20 --no-bed-cache --out " + dir_.File("local"),
                    &out),
            0);
  std::ifstream local_file(dir_.File("local/samples.csv"));
  const std::string local((std::istreambuf_iterator<char>(local_file)),
                          std::istreambuf_iterator<char>());
  EXPECT_EQ(local, exported);
  const std::string header = exported.substr(0, exported.find('\n'));
  EXPECT_EQ(header,
            "index,time,step,kinetic_translational,kinetic_rotational,kinetic_rigid,potential,com_"
            "x,com_y,"
            "com_z,surface_angle,elastic_energy,contacts_per_particle,wall_contacts_per_particle");
  std::string watched;
  // --no-headers: the rows alone (a piped watch starts with a header line otherwise).
  ASSERT_EQ(Drumsim("watch " + id + " --no-headers", &watched), 0);
  std::string rows = exported.substr(header.size() + 1);
  std::replace(rows.begin(), rows.end(), ',', ' ');
  EXPECT_EQ(watched, rows);
  // A new run has every field: 14 columns, no empty cell.
  const std::string last = rows.substr(rows.rfind('\n', rows.size() - 2) + 1);
  EXPECT_EQ(std::count(last.begin(), last.end(), ' '), 13) << last;
  EXPECT_EQ(exported.find(",,"), std::string::npos);
  EXPECT_EQ(exported.find(",\n"), std::string::npos);
}

// summary.json of a local `drumsim run` and the summary of `drumsim get -o
// json` for the same scene run by the daemon are one form (drum.v1.RunSummary,
// convert/summary_conversion.h): the same keys, the same values but for the
// timings and the executable's hash; summary.json adds the run's own status
// and scene.
TEST_F(CliTest, LocalSummaryJsonEqualsTheDaemonsSummary) {
  StartDaemon();
  std::ofstream(dir_.File("tiny.json")) << TinyScene(0.05, 0.001).dump();
  std::string out;
  ASSERT_EQ(
      Drumsim("submit --scene " + dir_.File("tiny.json") + " --set drum.omega_rpm=20 --wait", &out),
      0)
      << out;
  const std::string id = out.substr(0, out.find('\n'));
  ASSERT_EQ(Drumsim("get " + id + " -o json", &out), 0);
  const nlohmann::json got = nlohmann::json::parse(out, nullptr, false);
  ASSERT_TRUE(got.is_object()) << out;
  nlohmann::json daemon = got["summary"];
  ASSERT_EQ(Drumsim("run --scene " + dir_.File("tiny.json") +
                        " --set drum.omega_rpm=20 --no-bed-cache --out " + dir_.File("local"),
                    &out),
            0);
  std::ifstream local_file(dir_.File("local/summary.json"));
  nlohmann::json local = nlohmann::json::parse(local_file, nullptr, false);
  ASSERT_TRUE(local.is_object());
  EXPECT_EQ(local["status"], "SUCCEEDED");
  EXPECT_DOUBLE_EQ(local["scene"]["drum"]["omega_rpm"].get<double>(), 20.0);
  for (const char* key : {"status", "scene"}) local.erase(key);
  for (const char* key :
       {"cpu_seconds", "seed", "particles", "neighbor_rebuilds", "profile_ns_per_particle_step",
        "particle_steps_per_cpu_second", "warnings", "steps", "regime"}) {
    EXPECT_TRUE(daemon.contains(key)) << key << " in " << daemon.dump();
  }
  EXPECT_EQ(daemon["particles"], 3);
  EXPECT_TRUE(daemon["steps"].is_number_integer()) << "int64 as numbers, as in summary.json";
  EXPECT_GT(daemon["neighbor_rebuilds"].get<int64_t>(), 0);
  std::vector<std::string> local_keys, daemon_keys;
  for (const auto& [k, v] : local.items()) local_keys.push_back(k);
  for (const auto& [k, v] : daemon.items()) daemon_keys.push_back(k);
  EXPECT_EQ(local_keys, daemon_keys);
  EXPECT_FALSE(local["build_id"].get<std::string>().empty());
  EXPECT_FALSE(daemon["build_id"].get<std::string>().empty());
  for (const char* timing : {"wall_seconds", "cpu_seconds", "particle_steps_per_second",
                             "particle_steps_per_cpu_second", "settle_wall_seconds", "build_id"}) {
    local.erase(timing);
    daemon.erase(timing);
  }
  for (nlohmann::json* j : {&local, &daemon}) {
    for (auto& [stage, ns] : (*j)["profile_ns_per_particle_step"].items()) ns = "timing";
  }
  EXPECT_EQ(local, daemon) << "local " << local.dump() << "\ndaemon " << daemon.dump();
}

// --threads-per-run: the worker's engine shares each step among threads; the
// stored samples equal those of a one-thread daemon, bit for bit.
TEST_F(CliTest, ThreadsPerRunGiveTheSameStoredSamples) {
  nlohmann::json scene = TinyScene(0.05, 0.005);
  std::ofstream(dir_.File("t.json")) << scene.dump();
  std::string one, two, out;
  StartDaemon({"--workers", "1", "--no-reuse-results"});
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("t.json") + " --wait", &out), 0) << out;
  const std::string first_id = out.substr(0, out.find('\n'));
  ASSERT_EQ(Drumsim("export " + first_id, &one), 0);
  daemon_->Signal(SIGTERM);
  ASSERT_EQ(daemon_->Wait(30), 0);
  TempDir other;
  daemon_ = std::make_unique<DaemonProcess>(
      other.path(), std::vector<std::string>{"--workers", "1", "--threads-per-run", "2"});
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("t.json") + " --wait", &out), 0) << out;
  const std::string second_id = out.substr(0, out.find('\n'));
  ASSERT_EQ(Drumsim("export " + second_id, &two), 0);
  EXPECT_EQ(std::count(one.begin(), one.end(), '\n'), 11);
  // The rows name their runs; everything else is the same bits.
  for (auto [text, id] : {std::pair{&one, first_id}, std::pair{&two, second_id}}) {
    for (size_t at = text->find(id); at != std::string::npos; at = text->find(id))
      text->replace(at, id.size(), "RUN");
  }
  EXPECT_EQ(one, two);
  daemon_->Signal(SIGTERM);  // before `other`, its store's folder, goes
  daemon_->Wait(30);
}

// `drumsim export ID --particles FILE --snapshots DIR` fetches the run's files
// over the API (ListRunFiles / ReadRunFile), byte for byte as the daemon wrote
// them; names outside the run's folder and planted symlinks are not served.
TEST_F(CliTest, ExportFetchesParticlesAndSnapshotsOverTheApi) {
  StartDaemon();
  nlohmann::json scene = TinyScene(0.05, 0.01);
  scene["output"]["snapshot_interval"] = 0.01;
  std::ofstream(dir_.File("snap.json")) << scene.dump();
  std::string out;
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("snap.json") + " --wait", &out), 0) << out;
  const std::string id = out.substr(0, out.find('\n'));
  ASSERT_EQ(Drumsim("export " + id + " --particles " + dir_.File("p.csv") + " --snapshots " +
                        dir_.File("snaps"),
                    &out),
            0)
      << out;
  std::ifstream particles(dir_.File("p.csv"));
  std::string header, row;
  std::getline(particles, header);
  EXPECT_EQ(header, "id,x,y,z,vx,vy,vz,wx,wy,wz");
  int rows = 0;
  while (std::getline(particles, row)) ++rows;
  EXPECT_EQ(rows, 3);
  const std::filesystem::path served =
      std::filesystem::path(daemon_->store()).parent_path() / "snapshots" / id;
  int copied = 0;
  for (const auto& e : std::filesystem::directory_iterator(served)) {
    if (e.path().filename() == "particles.csv") continue;
    const std::filesystem::path local = dir_.File("snaps") / e.path().filename();
    std::ifstream a(e.path(), std::ios::binary), b(local, std::ios::binary);
    std::stringstream sa, sb;
    sa << a.rdbuf();
    sb << b.rdbuf();
    EXPECT_EQ(sa.str(), sb.str()) << local;
    ++copied;
  }
  EXPECT_EQ(copied, 13) << "snapshots.pvd and 6 grain + 6 drum files";

  // Only the run's own regular files are served.
  std::filesystem::create_symlink("/etc/passwd", served / "passwd");
  auto channel = grpc::CreateChannel(daemon_->address(), grpc::InsecureChannelCredentials());
  auto stub = drum::v1::DrumService::NewStub(channel);
  for (const std::string name : {"passwd", "../drumsim.db", "/etc/passwd", ""}) {
    grpc::ClientContext ctx;
    drum::v1::ReadRunFileRequest request;
    request.set_run_id(id);
    request.set_name(name);
    drum::v1::ReadRunFileResponse response;
    EXPECT_EQ(stub->ReadRunFile(&ctx, request, &response).error_code(), grpc::StatusCode::NOT_FOUND)
        << name;
  }
  grpc::ClientContext list_ctx;
  drum::v1::ListRunFilesRequest list;
  list.set_run_id(id);
  drum::v1::ListRunFilesResponse files;
  ASSERT_TRUE(stub->ListRunFiles(&list_ctx, list, &files).ok());
  for (const auto& f : files.files()) EXPECT_NE(f.name(), "passwd");
  // A page past the end is refused; an unknown run is NOT_FOUND (exit 5).
  grpc::ClientContext past_ctx;
  drum::v1::ReadRunFileRequest past;
  past.set_run_id(id);
  past.set_name("particles.csv");
  past.set_offset(int64_t{1} << 40);
  drum::v1::ReadRunFileResponse ignored;
  EXPECT_EQ(stub->ReadRunFile(&past_ctx, past, &ignored).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(Drumsim("export run-000000000000 --particles " + dir_.File("x.csv"), &out), 5);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("x.csv")));
}

TEST_F(CliTest, SubmitWatchGetListExportCancel) {
  StartDaemon();
  std::ofstream(dir_.File("tiny.json")) << TinyScene(0.1, 0.001).dump();
  std::string out;
  ASSERT_EQ(
      Drumsim("submit --scene " + dir_.File("tiny.json") + " --set drum.omega_rpm=20 --wait", &out),
      0)
      << out;
  const std::string id = out.substr(0, out.find('\n'));
  ASSERT_EQ(id.rfind("run-", 0), 0u) << out;

  // K(t) of the stored run, with its scene's steady window.
  ASSERT_EQ(Drumsim("plot run " + id + " --out " + dir_.File("kt"), &out), 0);
  for (const char* ext : {".svg", ".png", ".gp", ".csv"}) {
    EXPECT_TRUE(std::filesystem::exists(dir_.File(std::string("kt") + ext))) << ext;
  }
  EXPECT_EQ(Drumsim("plot run run-000000000000 --out " + dir_.File("none"), &out), 5);
  // The text view shows the per-run analysis stored with the run.
  ASSERT_EQ(Drumsim("get " + id, &out), 0);
  EXPECT_NE(out.find("state:     SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find("delta_k_min: "), std::string::npos) << out;
  EXPECT_NE(out.find("regime:    "), std::string::npos) << out;
  ASSERT_EQ(Drumsim("get " + id + " -o json", &out), 0);
  nlohmann::json j = nlohmann::json::parse(out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << out;
  EXPECT_EQ(j["state"], "SUCCEEDED");
  EXPECT_DOUBLE_EQ(j["scene"]["drum"]["omega_rpm"].get<double>(), 20.0);

  ASSERT_EQ(Drumsim("export " + id, &out), 0);
  EXPECT_EQ(
      out.rfind("index,time,step,kinetic_translational,kinetic_rotational,kinetic_rigid,potential",
                0),
      0u);
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 101);

  ASSERT_EQ(Drumsim("watch " + id + " --from 95 --no-headers", &out),
            0);  // not a terminal: one line per sample
  EXPECT_EQ(std::count(out.begin(), out.end(), '\n'), 5);
  EXPECT_EQ(out.rfind("95 ", 0), 0u) << out;

  ASSERT_EQ(Drumsim("list -o json --state succeeded", &out), 0);
  nlohmann::json list = nlohmann::json::parse(out, nullptr, false);
  ASSERT_TRUE(list.is_array());
  EXPECT_EQ(list.size(), 1u);

  // Exit codes: refused (6), not found (5), invalid argument (2), cancelled (4), no server (1).
  EXPECT_EQ(Drumsim("cancel " + id, &out), 6);
  EXPECT_EQ(Drumsim("get run-000000000000", &out), 5);
  EXPECT_EQ(Drumsim("submit --set drum.omega_rpm=500", &out), 2);
  nlohmann::json bad = TinyScene(0.1, 0.001);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  std::ofstream(dir_.File("bad.json")) << bad.dump();
  EXPECT_EQ(Drumsim("submit --scene " + dir_.File("bad.json") + " --watch", &out), 3);
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("tiny.json") + " --set time.duration=1000", &out),
            0);
  const std::string long_id = out.substr(0, out.find('\n'));
  std::jthread canceller([&] {
    WaitFor(long_id, [](const RunMsg& r) { return r.state() == drum::v1::RUN_STATE_RUNNING; });
    std::string ignored;
    Client().CancelRun(long_id);
  });
  EXPECT_EQ(Drumsim("watch " + long_id, &out), 4);
  canceller.join();
  EXPECT_EQ(Drumsim("get " + id + " --timeout 1", &out, "127.0.0.1:" + std::to_string(FreePort())),
            1);
}

// kubectl/scancel habits: `wait ID...` blocks until each run is terminal and
// exits with the worst code (1 at --timeout), `cancel ID...` takes several
// ids, and both binaries answer --version with the build version.
TEST_F(CliTest, WaitAndCancelTakeSeveralRunsAndBothBinariesHaveVersion) {
  StartDaemon();
  std::string out;
  ASSERT_EQ(Drumsim("--version", &out), 0);
  EXPECT_NE(out.find("drumsim 0.1.0+"), std::string::npos) << out;
  FILE* p = popen((std::string(DRUMSIMD_PATH) + " --version").c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[256] = {0};
  const std::string daemon_version = fgets(buf, sizeof(buf), p) != nullptr ? buf : "";
  EXPECT_EQ(pclose(p), 0);
  EXPECT_NE(daemon_version.find("drumsimd 0.1.0+"), std::string::npos) << daemon_version;

  std::ofstream(dir_.File("short.json")) << TinyScene(0.05, 0.01).dump();
  std::ofstream(dir_.File("long.json")) << TinyScene(600.0, 0.1).dump();
  std::string a, b, slow;
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("short.json"), &a), 0);
  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("short.json") + " --set drum.omega_rpm=3", &b),
            0);
  a = a.substr(0, a.find('\n'));
  b = b.substr(0, b.find('\n'));
  ASSERT_EQ(Drumsim("wait " + a + " " + b, &out), 0) << out;
  EXPECT_NE(out.find(a + " SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find(b + " SUCCEEDED"), std::string::npos) << out;

  ASSERT_EQ(Drumsim("submit --scene " + dir_.File("long.json"), &slow), 0);
  slow = slow.substr(0, slow.find('\n'));
  EXPECT_EQ(Drumsim("wait " + slow + " --timeout 0.5", &out), 1) << "still running at the timeout";
  EXPECT_EQ(Drumsim("cancel " + slow + " run-000000000000", &out), 5)
      << "the worst: one id is unknown";
  EXPECT_NE(out.find(slow), std::string::npos) << out;
  EXPECT_EQ(Drumsim("wait " + a + " " + slow, &out), 4) << "the worst of SUCCEEDED and CANCELLED";
  EXPECT_EQ(Drumsim("wait " + a + " --timeout nan", &out), 2) << "a usage error";

  // A refused connection says what to do.
  EXPECT_EQ(Drumsim("list --timeout 2", &out, "127.0.0.1:" + std::to_string(FreePort())), 1);
  std::ifstream err(dir_.File("cli.err"));
  std::stringstream text;
  text << err.rdbuf();
  EXPECT_NE(text.str().find("DRUMSIM_SERVER"), std::string::npos) << text.str();
  EXPECT_NE(text.str().find("drumsimd --listen"), std::string::npos) << text.str();
}

}  // namespace
}  // namespace drum::server_test
