// Integration tests of sweeps against the real drumsimd (DRUMSIMD_PATH) and drumsim
// (DRUMSIM_PATH): a tiny sweep (three explicit particles, fractions of a simulated
// second per point) runs every point, stores a fit per forcing and ends SUCCEEDED;
// validation, idempotency, cancelled and failing points, kill -9 mid-sweep, the
// WatchSweep stream and the CLI. Each sweep finishes in a few seconds.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "engine/analysis/selkov_model.h"
#include "server/sweep/sweep_spec.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using drum::v1::Sweep;

double SecondsSince(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

class SweepDaemonTest : public ::testing::Test {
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
  DrumClient Client() {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = 10;
    return DrumClient(o);
  }

  // Forcings A (um) at 120 Hz x `omegas` over TinyScene(duration, 0.01).
  static drum::v1::CreateSweepRequest Request(const std::vector<double>& amplitudes_um,
                                              const std::vector<double>& omegas,
                                              double duration = 0.2) {
    drum::v1::CreateSweepRequest r;
    r.set_scene_json(TinyScene(duration, 0.01).dump());
    for (size_t i = 0; i < amplitudes_um.size(); ++i) {
      drum::v1::Forcing* f = r.add_forcings();
      f->set_amplitude(amplitudes_um[i] * 1e-6);
      f->set_frequency(120);
      f->set_label(std::string(1, static_cast<char>('a' + i)));
    }
    for (double w : omegas) r.add_omega_rpm(w);
    return r;
  }

  Sweep WaitSweep(const std::string& id, const std::function<bool(const Sweep&)>& pred,
                  double seconds = 40) {
    const auto start = std::chrono::steady_clock::now();
    Sweep last;
    while (SecondsSince(start) < Patience(seconds)) {
      StatusOr<Sweep> s = Client().GetSweep(id);
      if (s.ok()) {
        last = *s;
        if (pred(last)) return last;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return last;
  }
  static bool Terminal(const Sweep& s) {
    return s.state() == drum::v1::RUN_STATE_SUCCEEDED || s.state() == drum::v1::RUN_STATE_FAILED ||
           s.state() == drum::v1::RUN_STATE_CANCELLED;
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(SweepDaemonTest, TinySweepRunsEveryPointFitsEachForcingAndWatchEndsWithTheSweep) {
  StartDaemon();
  // Long enough per point (about 2 s wall here, several of WatchSweep's 0.5 s
  // polls) for progress reports while running.
  StatusOr<Sweep> created = Client().CreateSweep(Request({0.0, 0.8}, {2, 5, 10}, 25.0));
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  EXPECT_EQ(created->id().rfind("sweep-", 0), 0u);
  // QUEUED, or RUNNING if a worker claimed the first point before the reply.
  EXPECT_TRUE(created->state() == drum::v1::RUN_STATE_QUEUED ||
              created->state() == drum::v1::RUN_STATE_RUNNING)
      << created->state();
  ASSERT_EQ(created->points_size(), 6);
  std::set<std::string> run_ids;
  for (const auto& p : created->points()) {
    // A worker may have claimed the first points already.
    EXPECT_TRUE(p.run_state() == drum::v1::RUN_STATE_QUEUED ||
                p.run_state() == drum::v1::RUN_STATE_RUNNING);
    run_ids.insert(p.run_id());
  }
  EXPECT_EQ(run_ids.size(), 6u);
  // Each point is an ordinary run that knows its sweep, with the point's scene.
  StatusOr<drum::v1::Run> run = Client().GetRun(created->points(4).run_id());
  ASSERT_TRUE(run.ok());
  EXPECT_EQ(run->sweep_id(), created->id());
  EXPECT_EQ(run->sweep_point(), 4);
  nlohmann::json scene = nlohmann::json::parse(run->scene_json());
  EXPECT_DOUBLE_EQ(scene["drum"]["omega_rpm"].get<double>(), 5);
  EXPECT_DOUBLE_EQ(scene["vibration"]["amplitude"].get<double>(), 0.8e-6);
  EXPECT_EQ(Client().GetRun(created->points(0).run_id())->sweep_point(), 0);

  // WatchSweep: every point at the start, progress of running points, the fits,
  // then the final sweep as the last message. Six points in three waves on two
  // workers take about a minute on a loaded machine; the 300 s deadline only
  // catches a watch that never ends.
  std::vector<drum::v1::WatchSweepResponse> events;
  StatusOr<Sweep> final_sweep = Client().WatchSweep(
      created->id(),
      [&](const drum::v1::WatchSweepResponse& e) {
        events.push_back(e);
        return true;
      },
      300);
  ASSERT_TRUE(final_sweep.ok()) << final_sweep.status().ToString();
  ASSERT_FALSE(events.empty());
  ASSERT_TRUE(events.back().has_sweep());
  for (int p = 0; p < 6; ++p) {
    ASSERT_TRUE(events[p].has_point()) << p;
    EXPECT_EQ(events[p].point().index(), p);
  }
  int running_progress = 0, succeeded = 0, fits = 0;
  for (const auto& e : events) {
    if (e.has_point() && e.point().run_state() == drum::v1::RUN_STATE_RUNNING &&
        e.point().has_progress() && e.point().progress().end_time() > 0) {
      ++running_progress;
    }
    if (e.has_point() && e.point().run_state() == drum::v1::RUN_STATE_SUCCEEDED) ++succeeded;
    if (e.has_omega_c_fit()) ++fits;
  }
  EXPECT_GT(running_progress, 0);
  EXPECT_EQ(succeeded, 6) << "each point's end once";
  EXPECT_EQ(fits, 2);

  const Sweep& s = *final_sweep;
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_TRUE(s.has_finish_time());
  ASSERT_EQ(s.omega_c_fits_size(), 2);
  for (int f = 0; f < 2; ++f) {
    const auto& fit = s.omega_c_fits(f);
    EXPECT_EQ(fit.forcing_index(), f);
    EXPECT_NE(fit.outcome(), drum::v1::HINGE_OUTCOME_UNSPECIFIED);
    EXPECT_EQ(fit.n_points(), 3);
    EXPECT_EQ(fit.used_points_size(), 3);
    EXPECT_EQ(fit.excluded_points_size(), 0);
  }
  EXPECT_EQ(s.omega_c_fits(1).forcing_key(), "A=8e-07,f=120");
  for (const auto& p : s.points()) {
    EXPECT_EQ(p.run_state(), drum::v1::RUN_STATE_SUCCEEDED);
    EXPECT_TRUE(p.has_delta_k_min());
  }
  // GetSweep agrees, and ListSweeps lists it.
  StatusOr<Sweep> got = Client().GetSweep(s.id());
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->omega_c_fits_size(), 2);
  drum::v1::ListSweepsRequest list;
  StatusOr<drum::v1::ListSweepsResponse> page = Client().ListSweeps(list);
  ASSERT_TRUE(page.ok());
  ASSERT_EQ(page->sweeps_size(), 1);
  EXPECT_EQ(page->sweeps(0).id(), s.id());
  EXPECT_EQ(Client().GetSweep("sweep-000000000000").status().code(), StatusCode::kNotFound);
  // Watching a finished sweep: the points, the fit(s), the final sweep at once.
  std::vector<drum::v1::WatchSweepResponse> again;
  StatusOr<Sweep> replay = Client().WatchSweep(s.id(), [&](const auto& e) {
    again.push_back(e);
    return true;
  });
  ASSERT_TRUE(replay.ok());
  EXPECT_EQ(again.size(), 6u + 2u + 2u + 1u);  // points, hinge fits, onset fits, the sweep
  EXPECT_EQ(
      Client().WatchSweep("sweep-000000000000", [](const auto&) { return true; }).status().code(),
      StatusCode::kNotFound);
}

// --refine onset through the daemon: the sweep ends with an onset fit per
// forcing (per seed, combined, the band over three thresholds re-analysed from
// the stored samples), every refinement point is a run of the sweep above the
// grid, every chain's bracket is within the tolerance, and a daemon with one
// worker gives the same points, regimes and Delta K_min bits as one with two.
// The three tiny grains under a 0.2 mm vibration have a strict regime that
// changes with Omega when the threshold is 0.078 m g d (about 1e-9 J): discrete
// at 1, 10 and 15 rpm, continuous at 20 and 30 rpm, so the coarse bracket
// (10, 30] is bisected at 20 and 15 to (15, 20], 5 rpm wide.
TEST_F(SweepDaemonTest, OnsetRefinementIsStoredAndTheSameForAnyWorkerCount) {
  auto run = [&](const std::vector<std::string>& args, const std::string& dir) {
    daemon_ = std::make_unique<DaemonProcess>(dir, args);
    daemon_->Start();
    EXPECT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
    drum::v1::CreateSweepRequest req = Request({200.0}, {1, 10, 30}, 0.3);
    nlohmann::json scene = nlohmann::json::parse(req.scene_json());
    scene["analysis"]["strict_return_threshold"] = 0.078;
    req.set_scene_json(scene.dump());
    req.set_seeds(2);
    req.set_refine("onset");
    req.set_refine_tolerance_rpm(5);
    StatusOr<Sweep> s = Client().CreateSweep(req);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    Sweep done = WaitSweep(s->id(), Terminal, 240);
    daemon_->Signal(SIGTERM);
    EXPECT_EQ(daemon_->Wait(30), 0);
    return done;
  };
  const Sweep two = run({"--workers", "2", "--no-reuse-results"}, dir_.path());
  ASSERT_EQ(two.state(), drum::v1::RUN_STATE_SUCCEEDED) << two.failure_reason();
  EXPECT_EQ(two.refine(), "onset");
  ASSERT_EQ(two.onset_fits_size(), 1);
  const drum::v1::OnsetFit& fit = two.onset_fits(0);
  ASSERT_EQ(fit.seeds_size(), 2);
  EXPECT_EQ(fit.band_size(), 3);
  EXPECT_DOUBLE_EQ(fit.threshold_mgd(), 0.078);
  int refined = 0;
  const int grid = two.omega_rpm_size() * 2;
  for (const auto& p : two.points()) {
    EXPECT_EQ(p.refinement(), p.index() >= grid);
    refined += p.refinement();
    EXPECT_EQ(p.run_state(), drum::v1::RUN_STATE_SUCCEEDED);
    EXPECT_FALSE(p.build_version().empty());
  }
  int chain_points = 0;
  for (const auto& seed : fit.seeds()) {
    chain_points += seed.refinement_points();
    EXPECT_TRUE(seed.stalled() ||
                seed.onset().high_rpm() - seed.onset().low_rpm() <= 5 * (1 + 1e-9))
        << seed.DebugString();
    EXPECT_EQ(seed.onset().outcome(), "between");
    EXPECT_DOUBLE_EQ(seed.onset().low_rpm(), 15);
    EXPECT_DOUBLE_EQ(seed.onset().high_rpm(), 20);
    EXPECT_TRUE(seed.converged());
    EXPECT_EQ(seed.refinement_points(), 2);
  }
  EXPECT_EQ(chain_points, refined);
  EXPECT_EQ(refined, 4);
  EXPECT_DOUBLE_EQ(fit.combined().omega_rpm(), 17.5);
  // The band's regimes come from the stored samples: every threshold has an answer.
  for (const auto& b : fit.band())
    EXPECT_NE(b.combined().outcome(), "no_data") << b.threshold_mgd();

  TempDir other;
  const Sweep one = run({"--workers", "1", "--no-reuse-results"}, other.path());
  ASSERT_EQ(one.points_size(), two.points_size());
  for (int i = 0; i < one.points_size(); ++i) {
    EXPECT_EQ(one.points(i).index(), two.points(i).index());
    EXPECT_EQ(one.points(i).omega_rpm(), two.points(i).omega_rpm());
    EXPECT_EQ(one.points(i).regime_strict(), two.points(i).regime_strict());
    EXPECT_EQ(one.points(i).delta_k_min(), two.points(i).delta_k_min()) << i;
  }
  EXPECT_EQ(one.onset_fits(0).combined().omega_rpm(), fit.combined().omega_rpm());
}

TEST_F(SweepDaemonTest, ValidationNamesTheFieldAndRequestIdIsIdempotent) {
  StartDaemon({"--workers", "1", "--queue-limit", "10"});
  drum::v1::CreateSweepRequest bad = Request({0.0, 0.8, -1e6}, {2, 5});
  StatusOr<Sweep> r = Client().CreateSweep(bad);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.status().message(),
            "forcings[2].amplitude: value -1 is out of range; allowed [0, 0.001] m");
  bad = Request({0.0}, {500});
  EXPECT_EQ(Client().CreateSweep(bad).status().message(),
            "omega_rpm[0]: value 500 is out of range; allowed [0, 120] rpm");
  bad = Request({0.0}, {2});
  bad.set_scene_json(R"({"drum": {"diameter": -1}})");
  r = Client().CreateSweep(bad);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(r.status().message().rfind("scene: drum.diameter: value -1", 0), 0u)
      << r.status().message();
  bad = Request({700.0}, {2});  // A = 0.7 mm > d/2: refused by the engine for the point
  r = Client().CreateSweep(bad);
  EXPECT_EQ(
      r.status().message().rfind("point 0 (forcings[0] x omega_rpm[0]): vibration.amplitude", 0),
      0u)
      << r.status().message();
  drum::v1::ListSweepsRequest list;
  EXPECT_EQ(Client().ListSweeps(list)->sweeps_size(), 0) << "nothing stored";
  EXPECT_EQ(Client().ListRuns(drum::v1::ListRunsRequest())->runs_size(), 0);

  // The queue limit counts the sweep's points.
  EXPECT_EQ(Client().CreateSweep(Request({0.0, 0.5, 1.0, 1.5}, {2, 4, 6})).status().code(),
            StatusCode::kResourceExhausted);

  drum::v1::CreateSweepRequest good = Request({0.0}, {2, 4, 6}, 0.05);
  good.set_request_id("sweep-req-1");
  StatusOr<Sweep> a = Client().CreateSweep(good);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  StatusOr<Sweep> b = Client().CreateSweep(good);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ(a->id(), b->id());
  EXPECT_EQ(a->points(0).run_id(), b->points(0).run_id());
  EXPECT_EQ(Client().ListRuns(drum::v1::ListRunsRequest())->runs_size(), 3) << "runs made once";
  good.add_omega_rpm(8);
  EXPECT_EQ(Client().CreateSweep(good).status().code(), StatusCode::kAlreadyExists);
  Sweep done = WaitSweep(a->id(), Terminal);
  EXPECT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED);
}

TEST_F(SweepDaemonTest, CancelledAndFailedPointsAreReportedInTheFitNotDropped) {
  StartDaemon({"--workers", "1"});
  // The first point runs long, so the others are still queued when we cancel one.
  drum::v1::CreateSweepRequest req = Request({0.0}, {2, 4, 6, 8, 10}, 3.0);
  StatusOr<Sweep> s = Client().CreateSweep(req);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_TRUE(Client().CancelRun(s->points(2).run_id()).ok());
  Sweep done = WaitSweep(s->id(), Terminal);
  ASSERT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED);
  ASSERT_EQ(done.omega_c_fits_size(), 1);
  const auto& fit = done.omega_c_fits(0);
  EXPECT_EQ(fit.n_points(), 4);
  ASSERT_EQ(fit.excluded_points_size(), 1);
  EXPECT_EQ(fit.excluded_points(0).point_index(), 2);
  EXPECT_DOUBLE_EQ(fit.excluded_points(0).omega_rpm(), 6);
  EXPECT_EQ(fit.excluded_points(0).run_state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_EQ(fit.excluded_points(0).reason().rfind("CANCELLED", 0), 0u);
  EXPECT_EQ(done.points(2).run_state(), drum::v1::RUN_STATE_CANCELLED);

  // Every point diverges (a particle shot out of the drum): the sweep FAILED, each
  // point listed with the engine's reason, and the watch ends ABORTED with the sweep.
  drum::v1::CreateSweepRequest failing = Request({0.0, 0.5}, {2, 4}, 0.1);
  nlohmann::json bad = TinyScene(0.1, 0.01);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  failing.set_scene_json(bad.dump());
  StatusOr<Sweep> f = Client().CreateSweep(failing);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  StatusOr<Sweep> watched = Client().WatchSweep(
      f->id(), [](const auto&) { return true; }, 60);
  ASSERT_TRUE(watched.ok()) << watched.status().ToString();
  EXPECT_EQ(watched->state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_EQ(watched->failure_reason(), "every point failed");
  ASSERT_EQ(watched->omega_c_fits_size(), 2);
  for (const auto& ff : watched->omega_c_fits()) {
    EXPECT_EQ(ff.outcome(), drum::v1::HINGE_OUTCOME_INSUFFICIENT_DATA);
    ASSERT_EQ(ff.excluded_points_size(), 2);
    EXPECT_NE(ff.excluded_points(0).reason().find("escaped"), std::string::npos)
        << ff.excluded_points(0).reason();
  }
}

// CancelSweep: the running point stops within a fraction of a second, the queued
// ones become CANCELLED, the sweep ends CANCELLED; a repeat is OK; a finished
// sweep answers FAILED_PRECONDITION; an unknown id NOT_FOUND; the CLI too.
TEST_F(SweepDaemonTest, CancelSweepStopsItsPointsAndIsIdempotent) {
  StartDaemon({"--workers", "1"});
  // Each point runs for tens of seconds: none can finish before the cancel.
  StatusOr<Sweep> s = Client().CreateSweep(Request({0.0, 0.8}, {2, 4, 6}, 60.0));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  Sweep running = WaitSweep(s->id(), [](const Sweep& x) {
    for (const auto& p : x.points())
      if (p.run_state() == drum::v1::RUN_STATE_RUNNING && p.progress().sim_time() > 0) return true;
    return false;
  });
  ASSERT_EQ(running.state(), drum::v1::RUN_STATE_RUNNING) << running.DebugString();
  StatusOr<Sweep> c = Client().CancelSweep(s->id());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  for (const auto& p : c->points()) EXPECT_NE(p.run_state(), drum::v1::RUN_STATE_QUEUED);
  // Six points of tens of seconds each on one worker: a sweep terminal within
  // the 30 s deadline was cancelled, not finished.
  Sweep done = WaitSweep(s->id(), Terminal, 30);
  ASSERT_EQ(done.state(), drum::v1::RUN_STATE_CANCELLED) << done.DebugString();
  EXPECT_EQ(done.failure_reason(), "every point was cancelled");
  for (const auto& p : done.points()) EXPECT_EQ(p.run_state(), drum::v1::RUN_STATE_CANCELLED);
  // Every forcing is finished (all cancelled): fits with no usable point, reported.
  EXPECT_EQ(done.omega_c_fits_size(), 2);
  for (const auto& f : done.omega_c_fits()) EXPECT_EQ(f.excluded_points_size(), 3);

  StatusOr<Sweep> again = Client().CancelSweep(s->id());
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_EQ(Client().CancelSweep("sweep-000000000000").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(Client().CancelSweep("").status().code(), StatusCode::kInvalidArgument);

  StatusOr<Sweep> quick = Client().CreateSweep(Request({0.0}, {2, 4, 6}, 0.05));
  ASSERT_TRUE(quick.ok()) << quick.status().ToString();
  Sweep quick_done = WaitSweep(quick->id(), Terminal);
  ASSERT_EQ(quick_done.state(), drum::v1::RUN_STATE_SUCCEEDED);
  StatusOr<Sweep> late = Client().CancelSweep(quick->id());
  EXPECT_EQ(late.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(late.status().message().find("already SUCCEEDED"), std::string::npos)
      << late.status().message();

  // The CLI: exit 0 on a cancelled sweep; a finished one is refused (exit code 6).
  const std::string base = "DRUMSIM_SERVER=" + daemon_->address() + " " + DRUMSIM_PATH;
  EXPECT_EQ(WEXITSTATUS(std::system((base + " sweep cancel " + s->id() + " >/dev/null").c_str())),
            0);
  EXPECT_EQ(
      WEXITSTATUS(std::system((base + " sweep cancel " + quick->id() + " 2>/dev/null").c_str())),
      6);
}

TEST_F(SweepDaemonTest, KillNineMidSweepThenRestartCompletesItWithItsFits) {
  StartDaemon({"--workers", "1"});
  // 2 forcings x 3 speeds, about 0.5 s of work per point: killed after the first.
  StatusOr<Sweep> s = Client().CreateSweep(Request({0.0, 0.8}, {2, 5, 10}, 4.0));
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  Sweep mid = WaitSweep(s->id(), [](const Sweep& x) {
    int done = 0;
    for (const auto& p : x.points()) done += p.run_state() == drum::v1::RUN_STATE_SUCCEEDED;
    return done >= 1;
  });
  ASSERT_EQ(mid.state(), drum::v1::RUN_STATE_RUNNING);
  daemon_->Signal(SIGKILL);
  EXPECT_EQ(daemon_->Wait(10), 128 + SIGKILL);
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  Sweep done = WaitSweep(s->id(), Terminal, 60);
  ASSERT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED) << done.DebugString();
  EXPECT_EQ(done.omega_c_fits_size(), 2);
  for (const auto& p : done.points()) EXPECT_EQ(p.run_state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_NE(daemon_->Log().find("requeued"), std::string::npos);
}

// The drumsim sweep commands and plot sweep against the daemon.
TEST_F(SweepDaemonTest, CliSubmitWatchGetListAndPlot) {
  StartDaemon();
  std::ofstream(dir_.File("tiny.json")) << TinyScene(0.2, 0.01).dump();
  auto drumsim = [&](const std::string& args, std::string* out) {
    const std::string cmd = "DRUMSIM_SERVER=" + daemon_->address() + " " + DRUMSIM_PATH + " " +
                            args + " 2>" + dir_.File("cli.err");
    FILE* p = popen(cmd.c_str(), "r");
    if (p == nullptr) return -1;
    out->clear();
    char buf[4096];
    while (fgets(buf, sizeof(buf), p) != nullptr) *out += buf;
    const int status = pclose(p);
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  };
  std::string out;
  ASSERT_EQ(drumsim("sweep submit --scene " + dir_.File("tiny.json") +
                        " --set time.sample_interval=0.005 --forcing 0:120:a --forcing "
                        "0.833:120:h --omega 2 --omega 4 --omega 6 --request-id cli-1 --watch",
                    &out),
            0)
      << out;
  const std::string id = out.substr(0, out.find('\n'));
  ASSERT_EQ(id.rfind("sweep-", 0), 0u) << out;
  EXPECT_NE(out.find("fit    forcing h"), std::string::npos) << out;

  ASSERT_EQ(drumsim("sweep get " + id, &out), 0);
  EXPECT_NE(out.find("state:     SUCCEEDED"), std::string::npos) << out;
  EXPECT_NE(out.find("Omega_c per forcing"), std::string::npos) << out;
  EXPECT_NE(out.find("0.833"), std::string::npos) << "A in um" << out;
  ASSERT_EQ(drumsim("sweep get " + id + " -o json", &out), 0);
  nlohmann::json j = nlohmann::json::parse(out, nullptr, false);
  ASSERT_FALSE(j.is_discarded()) << out;
  EXPECT_EQ(j["state"], "SUCCEEDED");
  EXPECT_EQ(j["points"].size(), 6u);
  EXPECT_EQ(j["points"][0]["run_state"], "SUCCEEDED");
  EXPECT_DOUBLE_EQ(j["base_scene"]["time"]["sample_interval"].get<double>(), 0.005);
  ASSERT_EQ(drumsim("sweep list -o json", &out), 0);
  EXPECT_EQ(nlohmann::json::parse(out).size(), 1u);
  ASSERT_EQ(drumsim("sweep watch " + id, &out), 0) << "a finished sweep: exits at once";
  EXPECT_EQ(drumsim("sweep get sweep-000000000000", &out), 5);
  EXPECT_EQ(drumsim("sweep submit --forcing 1:120 --omega 500", &out), 2);
  EXPECT_EQ(drumsim("sweep submit --forcing nope --omega 5", &out), 2);

  const std::string prefix = dir_.File("plots/sw");
  std::filesystem::create_directories(dir_.File("plots"));
  ASSERT_EQ(drumsim("plot sweep " + id + " --out " + prefix, &out), 0) << out;
  for (const char* suffix : {"_hinge.png", "_hinge.svg", "_hinge.csv", "_hinge_fits.csv",
                             "_critical.png", "_critical.csv", "_critical_points.csv"}) {
    EXPECT_GT(std::filesystem::file_size(prefix + suffix), 0u) << suffix;
  }
  std::ifstream hinge(prefix + "_hinge.csv");
  std::string header;
  std::getline(hinge, header);
  EXPECT_EQ(header, "forcing,omega,delta_k_min,fitted");
}

}  // namespace
}  // namespace drum::server_test

namespace drum::server_test {
namespace {

// A stored sweep over the study's forcings a-k and h+ whose onset fits are
// synthetic: at a-h the study model's Omega_c plus `shift_rpm` in a 0.125 rpm
// bracket, i-k continuous at every speed (no discrete regime, as the model
// says), h+ (not a study forcing) far off at 6 rpm. Returns the sweep id.
std::string StoreSyntheticOnsets(storage::RunStore* store, double shift_rpm) {
  server::SweepSpec spec;
  spec.base_scene = TinyScene(0.2, 0.01);
  spec.forcings = server::PaperForcings();
  server::SweepForcing hplus;
  hplus.amplitude = 1.0e-6;
  hplus.frequency = 120;
  hplus.label = "h+";
  hplus.key = server::ForcingKey(hplus.amplitude, hplus.frequency);
  spec.forcings.push_back(hplus);
  spec.omega_rpm = {1, 2, 3, 4, 5, 6, 8};
  StatusOr<storage::SweepRecord> sweep =
      store->CreateSweep(server::SweepSpecToJson(spec).dump(), "", {}, nullptr);
  EXPECT_TRUE(sweep.ok()) << sweep.status().ToString();
  const analysis::SelkovParams study;
  for (size_t i = 0; i < spec.forcings.size(); ++i) {
    const server::SweepForcing& f = spec.forcings[i];
    nlohmann::json combined;
    if (f.label == "h+") {
      combined = {
          {"outcome", "between"}, {"omega_rpm", 6.0}, {"low_rpm", 5.9375}, {"high_rpm", 6.0625}};
    } else {
      StatusOr<std::optional<double>> model =
          analysis::UpperCriticalOmegaIfAny(f.amplitude * 1e6, study);
      EXPECT_TRUE(model.ok());
      if (model->has_value()) {
        const double w = **model + shift_rpm;
        combined = {{"outcome", "between"},
                    {"omega_rpm", w},
                    {"low_rpm", w - 0.0625},
                    {"high_rpm", w + 0.0625}};
      } else {
        combined = {{"outcome", "always"}, {"omega_rpm", 1.0}, {"high_rpm", 1.0}};
      }
    }
    const nlohmann::json fit = {
        {"forcing_index", i}, {"forcing_key", f.key}, {"rule", "strict"}, {"combined", combined}};
    EXPECT_TRUE(store->UpsertFit(sweep->id, "onset", f.key, fit.dump()).ok());
  }
  EXPECT_TRUE(store->UpdateSweepState(sweep->id, storage::RunState::kSucceeded, "").ok());
  return sweep->id;
}

// `plot critical --sweep ID --fit` fits (r1, r2, k) to the stored onsets at the
// study's forcings only and prints the rms of onset - model there: onsets made
// from the study's model give back its parameters (from a start away from them)
// and an rms near 0; the same onsets 0.5 rpm higher give an rms of 0.5 against
// the study's model. h+ is listed, not fitted.
TEST(OnsetModelFitTest, PlotCriticalFitsTheModelToStoredOnsetsAtTheStudysForcings) {
  TempDir dir;
  std::string exact, shifted;
  {
    StatusOr<std::unique_ptr<storage::RunStore>> store =
        storage::RunStore::Open(dir.File("drumsim.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    exact = StoreSyntheticOnsets(store->get(), 0.0);
    shifted = StoreSyntheticOnsets(store->get(), 0.5);
  }
  DaemonProcess daemon(dir.path(), {"--workers", "1"});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  auto plot = [&](const std::string& id, const std::string& model_flags) {
    return RunCommand("DRUMSIM_SERVER=" + daemon.address() + " " + DRUMSIM_PATH +
                      " plot critical --sweep " + id + " --fit --out " + dir.File(id) + " " +
                      model_flags);
  };
  auto rms = [](const std::string& output, const std::string& which) {
    const std::string key = "rms(onset - " + which + " model) at the study's forcings: ";
    const size_t at = output.find(key);
    return at == std::string::npos ? -1.0 : std::atof(output.c_str() + at + key.size());
  };
  // Started away from the study's parameters, the fit finds them.
  CommandResult r = plot(exact, "--r1 1.0 --r2 1.5 --k 4");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("model fitted to 11 onsets at the study's forcings"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("over 8 onsets"), std::string::npos) << r.output;
  EXPECT_GT(rms(r.output, "given"), 0.05) << r.output;
  EXPECT_GE(rms(r.output, "fitted"), 0.0) << r.output;
  EXPECT_LT(rms(r.output, "fitted"), 0.01) << r.output;
  // The fitted parameters: "fitted: r1 = X +- ..., r2 = Y +- ..., k = Z +- ...".
  const size_t at = r.output.find("fitted: r1 = ");
  ASSERT_NE(at, std::string::npos) << r.output;
  double r1 = 0, r2 = 0, k = 0;
  ASSERT_EQ(std::sscanf(r.output.c_str() + at, "fitted: r1 = %lf +- %*s r2 = %lf +- %*s k = %lf",
                        &r1, &r2, &k),
            3)
      << r.output.substr(at, 200);
  EXPECT_NEAR(r1, 1.4109, 0.01 * 1.4109);
  EXPECT_NEAR(r2, 2.7767, 0.01 * 2.7767);
  EXPECT_NEAR(k, 5.6663, 0.01 * 5.6663);
  const size_t hplus = r.output.find(" h+ ", r.output.find("FITTED_MODEL"));  // the fit's table
  ASSERT_NE(hplus, std::string::npos) << r.output;
  EXPECT_NE(r.output.substr(hplus, 40).find("no"), std::string::npos) << r.output;

  // Against the study's own parameters (the default), onsets 0.5 rpm higher: rms 0.5.
  r = plot(shifted, "");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NEAR(rms(r.output, "given"), 0.5, 1e-3) << r.output;
  EXPECT_NE(r.output.find("over 8 onsets"), std::string::npos) << r.output;
  for (const char* ext : {".svg", ".png", "_points.csv"}) {
    EXPECT_TRUE(std::filesystem::exists(dir.File(shifted + ext))) << ext;
  }
}

}  // namespace
}  // namespace drum::server_test
