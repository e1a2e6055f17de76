// Over 600 lines: SweepSpec's validation and the coordinator's fits share one
// fixture (a real RunStore in a temp dir with synthetic point results).
// In-process tests of sweeps: the request's validation and preset (SweepSpec),
// and the coordinator's fits and states on a real RunStore with synthetic point
// results (Delta K_min from a known hinge, so transitions and the model fit can be
// checked without DEM runs that would have to show them).
#include "server/sweep/sweep_coordinator.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "engine/analysis/selkov_model.h"
#include "engine/scene.h"
#include "server/sweep/sweep_conversion.h"
#include "server/sweep/sweep_fits.h"
#include "server/sweep/sweep_spec.h"
#include "server/sweep/sweep_watch_hub.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server {
namespace {

using storage::RunState;

drum::v1::CreateSweepRequest TinyRequest() {
  drum::v1::CreateSweepRequest r;
  r.set_scene_json(server_test::TinyScene(0.1, 0.01).dump());
  for (double a : {0.0, 0.8e-6}) {
    drum::v1::Forcing* f = r.add_forcings();
    f->set_amplitude(a);
    f->set_frequency(120);
  }
  for (double w : {2.0, 5.0, 10.0}) r.add_omega_rpm(w);
  return r;
}

std::string ErrorOf(const drum::v1::CreateSweepRequest& r) {
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  EXPECT_FALSE(spec.ok());
  if (spec.ok()) return "";
  EXPECT_EQ(spec.status().code(), StatusCode::kInvalidArgument);
  return spec.status().message();
}

TEST(SweepSpecTest, PointScenesAreTheBaseWithForcingAndSpeedSet) {
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(TinyRequest(), &scenes);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  ASSERT_EQ(spec->PointCount(), 6u);
  ASSERT_EQ(scenes.size(), 6u);
  for (size_t p = 0; p < 6; ++p) {
    nlohmann::json j = nlohmann::json::parse(scenes[p]);
    EXPECT_DOUBLE_EQ(j["drum"]["omega_rpm"].get<double>(), spec->OmegaOf(p)) << p;
    EXPECT_DOUBLE_EQ(j["vibration"]["amplitude"].get<double>(),
                     spec->forcings[spec->ForcingOf(p)].amplitude);
    EXPECT_DOUBLE_EQ(j["time"]["duration"].get<double>(), 0.1) << "base scene kept";
    EXPECT_TRUE(engine::SceneFromJson(j).ok());
  }
  EXPECT_EQ(spec->ForcingOf(4), 1u);
  EXPECT_DOUBLE_EQ(spec->OmegaOf(4), 5.0);
  EXPECT_EQ(spec->forcings[1].key, "A=8e-07,f=120");
  // The stored form round-trips.
  StatusOr<SweepSpec> back = SweepSpecFromJson(SweepSpecToJson(*spec).dump());
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(SweepSpecToJson(*back).dump(), SweepSpecToJson(*spec).dump());
  EXPECT_EQ(SweepSpecFromJson("[1]").status().code(), StatusCode::kDataLoss);
}

// Seeds: point i is forcing i / (W S), speed (i / S) % W, seed base + i % S; the
// stored form keeps them; out-of-range counts name the field.
TEST(SweepSpecTest, SeedsMultiplyThePointsAndSetParticlesSeed) {
  drum::v1::CreateSweepRequest r = TinyRequest();
  nlohmann::json base = nlohmann::json::parse(r.scene_json());
  base["particles"]["seed"] = 7;
  r.set_scene_json(base.dump());
  r.set_seeds(3);
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  ASSERT_EQ(spec->PointCount(), 18u);  // 2 forcings x 3 speeds x 3 seeds
  ASSERT_EQ(scenes.size(), 18u);
  for (size_t p = 0; p < 18; ++p) {
    nlohmann::json j = nlohmann::json::parse(scenes[p]);
    EXPECT_EQ(spec->ForcingOf(p), p / 9) << p;
    EXPECT_DOUBLE_EQ(spec->OmegaOf(p), (std::vector<double>{2.0, 5.0, 10.0})[(p / 3) % 3]) << p;
    EXPECT_EQ(j["particles"]["seed"].get<uint64_t>(), 7 + p % 3) << p;
    EXPECT_DOUBLE_EQ(j["drum"]["omega_rpm"].get<double>(), spec->OmegaOf(p));
  }
  StatusOr<SweepSpec> back = SweepSpecFromJson(SweepSpecToJson(*spec).dump());
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->seeds, 3);
  EXPECT_EQ(back->base_seed, 7u);
  // A spec stored before seeds existed has one seed.
  nlohmann::json old = SweepSpecToJson(*spec);
  old.erase("seeds");
  old.erase("base_seed");
  EXPECT_EQ(SweepSpecFromJson(old.dump())->seeds, 1);
  r.set_seeds(65);
  EXPECT_EQ(ErrorOf(r), "seeds: value 65 is out of range; allowed [1, 64] (0 or unset: 1)");
  r.set_seeds(-1);
  EXPECT_EQ(ErrorOf(r), "seeds: value -1 is out of range; allowed [1, 64] (0 or unset: 1)");
}

// Every seed's point enters its forcing's fit, and the scatter between seeds
// widens the Omega_c interval.
TEST(SweepSpecTest, EverySeedEntersTheFitAndItsScatterWidensTheInterval) {
  drum::v1::CreateSweepRequest r = TinyRequest();
  r.clear_omega_rpm();
  const std::vector<double> omegas = {1, 2, 3, 4, 5, 6, 7, 8};
  for (double w : omegas) r.add_omega_rpm(w);
  r.set_seeds(2);
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  auto fit_with_scatter = [&](double scatter) {
    std::vector<PointResult> points(spec->PointCount());
    for (size_t p = 0; p < points.size(); ++p) {
      const double w = spec->OmegaOf(p);
      const double sign = spec->SeedIndexOf(p) == 0 ? 1.0 : -1.0;
      points[p].index = p;
      points[p].forcing = spec->ForcingOf(p);
      points[p].seed_index = spec->SeedIndexOf(p);
      points[p].omega_rpm = w;
      points[p].state = RunState::kSucceeded;
      points[p].delta_k_min =
          std::max(1e-9, 1e-9 + 5e-9 * (w - 4.5)) + 1e-11 * std::sin(3.1 * w) + sign * scatter;
    }
    return OmegaCFitJson(*spec, 0, points);
  };
  const nlohmann::json tight = fit_with_scatter(1e-11);
  const nlohmann::json loose = fit_with_scatter(1e-9);
  EXPECT_EQ(tight["n"], 16);
  EXPECT_EQ(tight["used_points"].size(), 16u);
  EXPECT_EQ(tight["used_points"][15], 15);
  ASSERT_EQ(tight["outcome"], "transition");
  ASSERT_EQ(loose["outcome"], "transition");
  EXPECT_NEAR(tight["omega_c"].get<double>(), 4.5, 0.1);
  const double width_tight =
      tight["interval"]["high"].get<double>() - tight["interval"]["low"].get<double>();
  const double width_loose =
      loose["interval"]["high"].get<double>() - loose["interval"]["low"].get<double>();
  EXPECT_GT(width_loose, 3 * width_tight);
}

// Preset "study": the paper's lists and the study's protocol on the base scene,
// whatever the request's scene said about those keys; the drum stays the request's.
TEST(SweepSpecTest, StudyPresetSetsTheStudysProtocol) {
  drum::v1::CreateSweepRequest r;
  r.set_scene_json(R"({"drum": {"diameter": 0.0347}, "time": {"dt": 2.5e-5, "duration": 3},
                       "filling": {"pre_rotation_deg": 34},
                       "analysis": {"steady_window_start": 0.333}})");
  r.set_preset("study");
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  EXPECT_EQ(spec->forcings.size(), 11u);
  EXPECT_EQ(spec->omega_rpm, PaperOmegasRpm());
  const nlohmann::json& b = spec->base_scene;
  EXPECT_DOUBLE_EQ(b["time"]["dt"].get<double>(), 5e-4 / 50);
  EXPECT_DOUBLE_EQ(b["time"]["turns"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(b["time"]["duration"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(b["filling"]["pre_rotation_deg"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(b["analysis"]["steady_window_start"].get<double>(), 0.5);
  EXPECT_DOUBLE_EQ(b["analysis"]["steady_window_end"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(b["drum"]["diameter"].get<double>(), 0.0347);
}

TEST(SweepSpecTest, PaperPresetIsTable2OverTheDefaultSpeedsAndEveryListIsOverridable) {
  drum::v1::CreateSweepRequest r;
  r.set_preset("paper");
  r.set_scene_json(R"({"time": {"duration": 0.05}})");
  std::vector<std::string> scenes;
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok()) << spec.status().ToString();
  ASSERT_EQ(spec->forcings.size(), 11u);
  EXPECT_EQ(spec->omega_rpm, (std::vector<double>{1, 2, 3, 4, 5, 6, 8, 10}));
  EXPECT_EQ(scenes.size(), 88u);
  EXPECT_EQ(spec->forcings[0].label, "a");
  EXPECT_EQ(spec->forcings[1].frequency, 240);
  EXPECT_NEAR(spec->forcings[7].amplitude, 0.833e-6, 1e-15);  // set h, A in m
  EXPECT_EQ(spec->forcings[10].label, "k");
  EXPECT_EQ(nlohmann::json::parse(scenes[0])["time"]["duration"], 0.05) << "base keys kept";

  r.add_omega_rpm(3);
  r.add_omega_rpm(7);
  spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok());
  EXPECT_EQ(spec->forcings.size(), 11u);
  EXPECT_EQ(spec->omega_rpm, (std::vector<double>{3, 7}));
  drum::v1::Forcing* f = r.add_forcings();
  f->set_amplitude(1e-6);
  f->set_frequency(240);
  f->set_label("mine");
  spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok());
  ASSERT_EQ(spec->forcings.size(), 1u);
  EXPECT_EQ(spec->forcings[0].label, "mine");
  EXPECT_EQ(scenes.size(), 2u);
}

TEST(SweepSpecTest, ValidationErrorsNameTheField) {
  drum::v1::CreateSweepRequest r = TinyRequest();
  r.add_forcings()->set_amplitude(-1);
  EXPECT_EQ(ErrorOf(r), "forcings[2].amplitude: value -1 is out of range; allowed [0, 0.001] m");
  r = TinyRequest();
  r.mutable_forcings(1)->set_frequency(2e4);
  EXPECT_EQ(ErrorOf(r),
            "forcings[1].frequency: value 20000 is out of range; allowed [0, 10000] Hz");
  r = TinyRequest();
  r.set_omega_rpm(0, 500);
  EXPECT_EQ(ErrorOf(r), "omega_rpm[0]: value 500 is out of range; allowed [0, 120] rpm");
  r = TinyRequest();
  r.set_omega_rpm(0, std::nan(""));
  EXPECT_EQ(ErrorOf(r).rfind("omega_rpm[0]: value nan is out of range", 0), 0u) << ErrorOf(r);
  r = TinyRequest();
  r.add_omega_rpm(5);
  EXPECT_EQ(ErrorOf(r), "omega_rpm[3]: value 5 is given twice");
  r = TinyRequest();
  *r.add_forcings() = r.forcings(0);
  EXPECT_EQ(ErrorOf(r).rfind("forcings[2]: the same (amplitude, frequency) as forcings[0]", 0), 0u);
  r = TinyRequest();
  r.clear_forcings();
  EXPECT_EQ(ErrorOf(r).rfind("forcings: at least one forcing is required", 0), 0u);
  r = TinyRequest();
  r.clear_omega_rpm();
  EXPECT_EQ(ErrorOf(r).rfind("omega_rpm: at least one drum speed is required", 0), 0u);
  r = TinyRequest();
  r.set_preset("lab");
  EXPECT_EQ(ErrorOf(r).rfind("preset: unknown value \"lab\"", 0), 0u);
  r = TinyRequest();
  r.set_model_eps(0);
  EXPECT_EQ(ErrorOf(r).rfind("model_eps: value 0 is out of range", 0), 0u);
  r = TinyRequest();
  r.set_scene_json(R"({"drum": {"omega_rpm": "fast"}})");
  EXPECT_EQ(ErrorOf(r).rfind("scene: drum.omega_rpm", 0), 0u) << ErrorOf(r);
  r = TinyRequest();
  r.set_scene_json("{nope");
  EXPECT_EQ(ErrorOf(r), "scene_json: not a JSON object");
  // In range for the request, refused by the engine for this scene (A > d/2).
  r = TinyRequest();
  r.mutable_forcings(1)->set_amplitude(0.8e-3);
  EXPECT_EQ(ErrorOf(r).rfind("point 3 (forcings[1] x omega_rpm[0]): vibration.amplitude: value "
                             "0.0008 is out of range",
                             0),
            0u)
      << ErrorOf(r);
  // Omega 0 needs time.duration (the engine's rule), reported for the point.
  r = TinyRequest();
  r.set_scene_json("{}");
  r.set_omega_rpm(1, 0);
  EXPECT_EQ(ErrorOf(r).rfind("point 1 (forcings[0] x omega_rpm[1]): time.duration", 0), 0u)
      << ErrorOf(r);
}

// The store with one sweep whose point runs the tests finish by hand.
class SweepCoordinatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto store = storage::RunStore::Open(dir_.File("store.db"));
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    store_ = std::move(*store);
    coordinator_ =
        std::make_unique<SweepCoordinator>(store_.get(), SweepCoordinator::Options(), nullptr);
  }

  // A sweep over `amplitudes_um` (f = 120 Hz) x `omegas`.
  std::string CreateSweep(const std::vector<double>& amplitudes_um,
                          const std::vector<double>& omegas) {
    drum::v1::CreateSweepRequest r;
    r.set_scene_json(server_test::TinyScene(0.1, 0.01).dump());
    for (double a : amplitudes_um) {
      drum::v1::Forcing* f = r.add_forcings();
      f->set_amplitude(a * 1e-6);
      f->set_frequency(120);
    }
    for (double w : omegas) r.add_omega_rpm(w);
    std::vector<std::string> scenes;
    StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
    EXPECT_TRUE(spec.ok()) << spec.status().ToString();
    spec_ = *spec;
    StatusOr<storage::SweepRecord> sweep =
        store_->CreateSweep(SweepSpecToJson(*spec).dump(), "", scenes, nullptr);
    EXPECT_TRUE(sweep.ok());
    runs_ = *store_->ListSweepRuns(sweep->id);
    return sweep->id;
  }

  // Finishes point `p` (QUEUED -> terminal, as FinishRun allows).
  void Finish(size_t p, RunState state, double delta_k_min, const std::string& reason = "",
              const std::string& regime = "") {
    const std::string& id = runs_[p].id;
    nlohmann::json summary = {{"delta_k_min", delta_k_min}};
    if (!regime.empty()) summary["regime"] = regime;
    ASSERT_TRUE(store_->FinishRun(id, state, reason, summary.dump()).ok());
  }

  // Delta K_min of a hinge with break `omega_c`, plus a small deterministic
  // wobble so the fit has residuals (and so intervals).
  static double Hinge(double omega, double omega_c, size_t salt) {
    const double c = 1e-9, a = 5e-9;
    const double wobble = 2e-11 * std::sin(1.7 * omega + 0.9 * static_cast<double>(salt));
    return std::max(c, c + a * (omega - omega_c)) + wobble;
  }

  drum::v1::Sweep Load(const std::string& id) {
    StatusOr<drum::v1::Sweep> s = LoadSweep(store_.get(), id);
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? *s : drum::v1::Sweep();
  }

  server_test::TempDir dir_;
  std::unique_ptr<storage::RunStore> store_;
  std::unique_ptr<SweepCoordinator> coordinator_;
  SweepSpec spec_;
  std::vector<storage::RunRecord> runs_;
};

TEST_F(SweepCoordinatorTest, FitsEachForcingWhenDoneAndTheModelOnceThreeHaveATransition) {
  const std::vector<double> amps = {0.6, 0.8, 1.0, 0.3};
  const std::vector<double> omegas = {1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5, 6, 7, 8};
  const std::string id = CreateSweep(amps, omegas);
  analysis::SelkovParams study;
  auto finish_forcing = [&](size_t f) {
    const double omega_c = *analysis::FindHopfCrossings(amps[f], study)->omega_c_upper_rpm;
    for (size_t k = 0; k < omegas.size(); ++k) {
      const size_t p = f * omegas.size() + k;
      if (storage::IsTerminal(store_->GetRun(runs_[p].id)->state)) continue;  // point 0
      Finish(p, RunState::kSucceeded, Hinge(omegas[k], omega_c, f));
    }
    return omega_c;
  };

  bool changed = true;
  ASSERT_TRUE(coordinator_->Update(id, &changed).ok());
  EXPECT_FALSE(changed) << "nothing finished yet";
  // A point that finished marks the sweep RUNNING; a half-done forcing is not fitted.
  Finish(0, RunState::kSucceeded,
         Hinge(omegas[0], *analysis::FindHopfCrossings(amps[0], study)->omega_c_upper_rpm, 0));
  ASSERT_TRUE(coordinator_->Update(id, &changed).ok());
  EXPECT_TRUE(changed);
  EXPECT_EQ(store_->GetSweep(id)->state, RunState::kRunning);
  EXPECT_TRUE(store_->ListFits(id)->empty());

  std::vector<double> truth;
  for (size_t f = 0; f < 2; ++f) truth.push_back(finish_forcing(f));
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 2);
  for (int f = 0; f < 2; ++f) {
    const drum::v1::OmegaCFit& fit = s.omega_c_fits(f);
    EXPECT_EQ(fit.forcing_index(), f);
    EXPECT_EQ(fit.outcome(), drum::v1::HINGE_OUTCOME_TRANSITION);
    EXPECT_NEAR(fit.omega_c(), truth[f], 0.05);
    EXPECT_EQ(fit.n_points(), static_cast<int>(omegas.size()));
    EXPECT_EQ(fit.used_points_size(), static_cast<int>(omegas.size()));
    EXPECT_EQ(fit.excluded_points_size(), 0);
    EXPECT_LT(fit.interval_low(), fit.omega_c());
    EXPECT_GT(fit.interval_high(), fit.omega_c());
  }
  EXPECT_FALSE(s.has_model_fit()) << "two transitions are not enough";
  // A repeated update with nothing new writes nothing.
  ASSERT_TRUE(coordinator_->Update(id, &changed).ok());
  EXPECT_FALSE(changed);

  truth.push_back(finish_forcing(2));
  ASSERT_TRUE(coordinator_->Update(id).ok());
  s = Load(id);
  ASSERT_TRUE(s.has_model_fit());
  EXPECT_EQ(s.model_fit().points_size(), 3);
  EXPECT_TRUE(s.model_fit().error().empty()) << s.model_fit().error();
  EXPECT_DOUBLE_EQ(s.model_fit().eps(), 0.01);
  EXPECT_LT(s.model_fit().rms_residual_rpm(), 0.1);
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_RUNNING);

  // The fourth forcing's transition refits the model; then the sweep SUCCEEDED.
  truth.push_back(finish_forcing(3));
  ASSERT_TRUE(coordinator_->Update(id).ok());
  s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 4);
  ASSERT_EQ(s.model_fit().points_size(), 4);
  EXPECT_NEAR(s.model_fit().points(3).amplitude_um(), 0.3, 1e-12);
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_TRUE(s.has_finish_time());
  // The fitted curve passes through the points (they came from the study's model).
  analysis::SelkovParams fitted{s.model_fit().eps(), s.model_fit().r1(), s.model_fit().r2(),
                                s.model_fit().k()};
  for (size_t f = 0; f < amps.size(); ++f) {
    EXPECT_NEAR(*analysis::UpperCriticalOmegaExtended(amps[f], fitted), truth[f], 0.1) << f;
  }
  // A terminal sweep is left alone.
  ASSERT_TRUE(coordinator_->Update(id, &changed).ok());
  EXPECT_FALSE(changed);
}

TEST_F(SweepCoordinatorTest, FailedAndCancelledPointsAreListedInTheFitNotDropped) {
  const std::string id = CreateSweep({0.0}, {1, 2, 3, 4, 5, 6});
  for (size_t p = 0; p < 6; ++p) {
    if (p == 2) {
      Finish(p, RunState::kFailed, 0, "DIVERGED: particle 1 escaped the drum");
    } else if (p == 4) {
      ASSERT_TRUE(store_->RequestCancel(runs_[p].id).ok());
    } else {
      Finish(p, RunState::kSucceeded, Hinge(1.0 + static_cast<double>(p), 3.5, 0));
    }
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 1);
  const drum::v1::OmegaCFit& fit = s.omega_c_fits(0);
  EXPECT_EQ(fit.n_points(), 4);
  EXPECT_EQ(fit.used_points_size(), 4);
  ASSERT_EQ(fit.excluded_points_size(), 2);
  EXPECT_EQ(fit.excluded_points(0).point_index(), 2);
  EXPECT_DOUBLE_EQ(fit.excluded_points(0).omega_rpm(), 3);
  EXPECT_EQ(fit.excluded_points(0).run_state(), drum::v1::RUN_STATE_FAILED);
  EXPECT_EQ(fit.excluded_points(0).reason(), "FAILED: DIVERGED: particle 1 escaped the drum");
  EXPECT_EQ(fit.excluded_points(1).point_index(), 4);
  EXPECT_EQ(fit.excluded_points(1).run_state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_SUCCEEDED) << "some points succeeded";
  EXPECT_FALSE(s.points(2).has_delta_k_min()) << "a failed run has no Delta K_min";
}

TEST_F(SweepCoordinatorTest, NoTransitionInRangeAndTooFewPointsAreStoredAnswers) {
  const std::string id = CreateSweep({0.0, 1.2, 0.5}, {2, 4, 6, 8});
  for (size_t k = 0; k < 4; ++k) {
    Finish(k, RunState::kSucceeded, 1e-9 + 1e-12 * static_cast<double>(k % 2));          // flat
    Finish(4 + k, RunState::kSucceeded, 1e-9 + 4e-9 * (2.0 * k + 2) + 1e-11 * (k % 2));  // line
    if (k < 2) {
      Finish(8 + k, RunState::kSucceeded, 1e-9);
    } else {
      Finish(8 + k, RunState::kFailed, 0, "DIVERGED: runaway kinetic energy");
    }
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 3);
  EXPECT_EQ(s.omega_c_fits(0).outcome(), drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE);
  EXPECT_DOUBLE_EQ(s.omega_c_fits(0).omega_c(), 8) << "Omega_c >= the largest Omega";
  EXPECT_EQ(s.omega_c_fits(1).outcome(), drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE);
  EXPECT_DOUBLE_EQ(s.omega_c_fits(1).omega_c(), 2) << "Omega_c <= the smallest Omega";
  EXPECT_EQ(s.omega_c_fits(2).outcome(), drum::v1::HINGE_OUTCOME_INSUFFICIENT_DATA);
  EXPECT_EQ(s.omega_c_fits(2).excluded_points_size(), 2);
  EXPECT_FALSE(s.has_model_fit());
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_SUCCEEDED);
}

// A forcing that is continuous at every speed enters the model fit as an upper bound
// (Omega_c <= the smallest Omega), weighted by the median sigma of the measured points;
// the study's model (A_max = 1.107 um) respects it at 1.6 um.
TEST_F(SweepCoordinatorTest, NoTransitionForcingsEnterTheModelFitAsBounds) {
  const std::vector<double> amps = {0.6, 1.6, 0.8, 1.0};
  const std::vector<double> omegas = {1, 1.5, 2, 2.5, 3, 3.5, 4, 4.5, 5, 6, 7, 8};
  const std::string id = CreateSweep(amps, omegas);
  analysis::SelkovParams study;
  for (size_t f = 0; f < amps.size(); ++f) {
    for (size_t k = 0; k < omegas.size(); ++k) {
      const size_t p = f * omegas.size() + k;
      const double dk =
          f == 1 ? 1e-9 + 4e-9 * omegas[k] + 2e-11 * std::sin(1.3 * omegas[k])  // a line
                 : Hinge(omegas[k], *analysis::FindHopfCrossings(amps[f], study)->omega_c_upper_rpm,
                         f);
      Finish(p, RunState::kSucceeded, dk);
    }
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 4);
  EXPECT_EQ(s.omega_c_fits(1).outcome(), drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE);
  ASSERT_TRUE(s.has_model_fit());
  const drum::v1::ModelFit& m = s.model_fit();
  ASSERT_EQ(m.points_size(), 4);
  EXPECT_EQ(m.points(0).bound(), "measured");
  EXPECT_EQ(m.points(1).bound(), "upper");
  EXPECT_EQ(m.points(1).forcing_index(), 1);
  EXPECT_DOUBLE_EQ(m.points(1).omega_c_rpm(), 1.0);
  EXPECT_DOUBLE_EQ(m.points(1).residual_rpm(), 0.0);
  EXPECT_EQ(m.bounds_violated(), 0);
  EXPECT_TRUE(m.weighted());
  std::vector<double> sig = {m.points(0).sigma_rpm(), m.points(2).sigma_rpm(),
                             m.points(3).sigma_rpm()};
  std::sort(sig.begin(), sig.end());
  EXPECT_DOUBLE_EQ(m.points(1).sigma_rpm(), sig[1]) << "the median of the measured sigmas";
  EXPECT_TRUE(m.error().empty()) << m.error();
  EXPECT_LT(m.rms_residual_rpm(), 0.1);
}

// Noisy data where a line is not significantly worse than the hinge: without regimes
// the answer is "continuous everywhere"; when the slowest run is itself discrete
// (stick-slip), that answer is ruled out and the hinge's transition stands.
TEST_F(SweepCoordinatorTest, RunRegimesRuleOutAContradictingNoTransitionAnswer) {
  const std::vector<double> omegas = {1.5, 3, 4, 4.5, 5, 5.5, 6, 7};
  const std::vector<double> mgd = {-0.1, -1.0, -1.0, 2.5, 13.7, 0.6, 76.7, 74.1};  // sweep data
  const std::string id = CreateSweep({0.0, 0.5}, omegas);
  for (size_t k = 0; k < omegas.size(); ++k) {
    const double dk = mgd[k] * 1.2841e-8;
    Finish(k, RunState::kSucceeded, dk);  // forcing 0: no regimes
    Finish(omegas.size() + k, RunState::kSucceeded, dk, "",
           omegas[k] < 5.8 ? "discrete" : "continuous");
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  ASSERT_EQ(s.omega_c_fits_size(), 2);
  EXPECT_EQ(s.omega_c_fits(0).outcome(), drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE);
  EXPECT_EQ(s.omega_c_fits(1).outcome(), drum::v1::HINGE_OUTCOME_TRANSITION);
  EXPECT_GT(s.omega_c_fits(1).omega_c(), 4.5);
  EXPECT_LT(s.omega_c_fits(1).omega_c(), 6.0);
}

// RefitAll (the daemon's start-up pass) recomputes the fits of finished sweeps with
// the running code and rewrites only those that differ; the state stays.
TEST_F(SweepCoordinatorTest, StartUpRefitsFinishedSweepsWithTheCurrentAnalysis) {
  const std::vector<double> omegas = {1, 2, 3, 4, 5, 6};
  const std::string id = CreateSweep({0.0}, omegas);
  for (size_t k = 0; k < omegas.size(); ++k) {
    Finish(k, RunState::kSucceeded, Hinge(omegas[k], 3.5, 0));
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  ASSERT_EQ(store_->GetSweep(id)->state, RunState::kSucceeded);
  const std::string good = store_->ListFits(id)->at(0).result_json;
  // A fit as an older daemon might have stored it.
  ASSERT_TRUE(store_
                  ->UpsertFit(id, "omega_c", store_->ListFits(id)->at(0).forcing_key,
                              R"({"outcome":"discrete_everywhere"})")
                  .ok());
  bool changed = true;
  ASSERT_TRUE(coordinator_->Update(id, &changed).ok());
  EXPECT_FALSE(changed) << "a plain update leaves a finished sweep alone";
  ASSERT_TRUE(coordinator_->RefitAll().ok());
  EXPECT_EQ(store_->ListFits(id)->at(0).result_json, good);
  EXPECT_EQ(store_->GetSweep(id)->state, RunState::kSucceeded);
  ASSERT_TRUE(coordinator_->Update(id, &changed, /*refit_finished=*/true).ok());
  EXPECT_FALSE(changed) << "nothing differs any more";
}

// A model fit whose inputs no longer hold three transitions (a refit under the
// current analysis changed a forcing's outcome) is removed, not left stale;
// forcings with no Omega_c and no bound are listed as not in the fit.
TEST_F(SweepCoordinatorTest, StaleModelFitIsRemovedAndUnusableForcingsAreListed) {
  const std::vector<double> omegas = {1, 2, 3, 4, 5, 6};
  const std::string id = CreateSweep({0.0, 0.5, 0.8}, omegas);
  for (size_t k = 0; k < omegas.size(); ++k)
    Finish(k, RunState::kSucceeded, Hinge(omegas[k], 3.5, 0));
  for (size_t k = 0; k < omegas.size(); ++k)
    Finish(6 + k, RunState::kSucceeded, Hinge(omegas[k], 3.4, 1));
  // The third forcing: only two points succeed, too few for a hinge.
  for (size_t k = 0; k < omegas.size(); ++k) {
    Finish(12 + k, k < 2 ? RunState::kSucceeded : RunState::kFailed, Hinge(omegas[k], 3.0, 2),
           "boom");
  }
  ASSERT_TRUE(coordinator_->Update(id).ok());
  drum::v1::Sweep s = Load(id);
  EXPECT_FALSE(s.has_model_fit()) << "two transitions";
  // A model fit as an older daemon might have stored it from other outcomes.
  ASSERT_TRUE(
      store_->UpsertFit(id, "model", "", R"({"eps":0.01,"r1":1,"r2":1,"k":1,"points":[]})").ok());
  ASSERT_TRUE(Load(id).has_model_fit());
  bool changed = false;
  ASSERT_TRUE(coordinator_->Update(id, &changed, /*refit_finished=*/true).ok());
  EXPECT_TRUE(changed);
  EXPECT_FALSE(Load(id).has_model_fit()) << "the stale model fit must go";
  EXPECT_EQ(store_->DeleteFit(id, "model", "").code(), StatusCode::kNotFound);

  // With a third transition the model fit lists the unusable forcing.
  const std::string id2 = CreateSweep({0.0, 0.5, 0.8, 1.0}, omegas);
  for (size_t f = 0; f < 3; ++f) {
    for (size_t k = 0; k < omegas.size(); ++k) {
      Finish(f * 6 + k, RunState::kSucceeded,
             Hinge(omegas[k], 4.2 - 0.2 * static_cast<double>(f), f));
    }
  }
  for (size_t k = 0; k < omegas.size(); ++k) Finish(18 + k, RunState::kFailed, 0, "boom");
  ASSERT_TRUE(coordinator_->Update(id2).ok());
  drum::v1::Sweep s2 = Load(id2);
  ASSERT_TRUE(s2.has_model_fit());
  EXPECT_EQ(s2.model_fit().points_size(), 3);
  ASSERT_EQ(s2.model_fit().excluded_forcings_size(), 1);
  EXPECT_NE(s2.model_fit().excluded_forcings(0).find("insufficient_data"), std::string::npos)
      << s2.model_fit().excluded_forcings(0);
}

// The onset refinement through the coordinator and a real store, on a planted
// regime map (seed 0 flows from 3.3 rpm, seed 1 from 5.6 rpm and also at 2 rpm):
// each chain gets ceil(log2(1 / 0.125)) = 3 midpoints at the indices its chain and
// step give, the onset fit brackets each planted onset within the tolerance and
// reports the intermittent speed, and the sweep ends only when no chain asks for
// more. Finishing the points in another order, one at a time with a new
// coordinator each time (a restart), gives the same points.
TEST_F(SweepCoordinatorTest, OnsetRefinementBisectsEachSeedToTheTolerance) {
  auto regime = [](size_t seed_index, double w) {
    const double onset = seed_index == 0 ? 3.3 : 5.6;
    // Speeds come back from the resolved scenes (rpm -> rad/s -> rpm): compare loosely.
    return w >= onset || (seed_index == 1 && std::fabs(w - 2) < 1e-9) ? "continuous" : "discrete";
  };
  auto run_sweep = [&](bool one_at_a_time) {
    drum::v1::CreateSweepRequest r;
    r.set_scene_json(server_test::TinyScene(0.1, 0.01).dump());
    drum::v1::Forcing* f = r.add_forcings();
    f->set_amplitude(0.8e-6);
    f->set_frequency(120);
    for (double w : {1, 2, 3, 4, 5, 6, 8, 10}) r.add_omega_rpm(w);
    r.set_seeds(2);
    r.set_refine("onset");
    std::vector<std::string> scenes;
    StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
    EXPECT_TRUE(spec.ok()) << spec.status().ToString();
    EXPECT_DOUBLE_EQ(spec->refine_tolerance_rpm, 0.125);
    StatusOr<storage::SweepRecord> sweep =
        store_->CreateSweep(SweepSpecToJson(*spec).dump(), "", scenes, nullptr);
    EXPECT_TRUE(sweep.ok());
    for (int round = 0; round < 100; ++round) {
      if (one_at_a_time) {
        // A new coordinator each step, as after a daemon restart: the next speeds
        // come from the store alone.
        SweepCoordinator fresh(store_.get(), SweepCoordinator::Options(), nullptr);
        EXPECT_TRUE(fresh.Update(sweep->id).ok());
      } else {
        EXPECT_TRUE(coordinator_->Update(sweep->id).ok());
      }
      std::vector<storage::RunRecord> runs = *store_->ListSweepRuns(sweep->id);
      if (one_at_a_time) std::reverse(runs.begin(), runs.end());
      int finished = 0;
      for (const storage::RunRecord& run : runs) {
        if (run.state != RunState::kQueued) continue;
        const double w = nlohmann::json::parse(run.scene_json)["drum"]["omega_rpm"].get<double>();
        const size_t k = static_cast<size_t>(run.sweep_point) % 2;
        nlohmann::json summary = {{"delta_k_min", 1e-9 * w}, {"regime_strict", regime(k, w)}};
        EXPECT_TRUE(store_->FinishRun(run.id, RunState::kSucceeded, "", summary.dump()).ok());
        ++finished;
        if (one_at_a_time) break;
      }
      if (finished == 0) break;
    }
    return sweep->id;
  };
  const std::string id = run_sweep(false);
  const drum::v1::Sweep s = Load(id);
  EXPECT_EQ(s.state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(s.refine(), "onset");
  ASSERT_EQ(s.points_size(), 16 + 6);
  std::vector<std::pair<int, double>> added;
  for (const auto& p : s.points()) {
    EXPECT_EQ(p.refinement(), p.index() >= 16) << p.index();
    if (p.refinement()) added.push_back({p.index(), p.omega_rpm()});
  }
  // Step r of seed index k (one forcing, two seeds) is point 16 + 2 r + k.
  const std::vector<std::pair<int, double>> expected = {{16, 3.5},  {17, 5.5},   {18, 3.25},
                                                        {19, 5.75}, {20, 3.375}, {21, 5.625}};
  ASSERT_EQ(added.size(), expected.size());
  for (size_t i = 0; i < added.size(); ++i) {
    EXPECT_EQ(added[i].first, expected[i].first);
    EXPECT_NEAR(added[i].second, expected[i].second, 1e-12) << i;
  }
  ASSERT_EQ(s.onset_fits_size(), 1);
  const drum::v1::OnsetFit& fit = s.onset_fits(0);
  ASSERT_EQ(fit.seeds_size(), 2);
  EXPECT_EQ(fit.seeds(0).onset().outcome(), "between");
  EXPECT_NEAR(fit.seeds(0).onset().low_rpm(), 3.25, 1e-12);
  EXPECT_NEAR(fit.seeds(0).onset().high_rpm(), 3.375, 1e-12);
  EXPECT_TRUE(fit.seeds(0).converged());
  EXPECT_EQ(fit.seeds(0).refinement_points(), 3);
  EXPECT_NEAR(fit.seeds(1).onset().low_rpm(), 5.5, 1e-12);
  EXPECT_NEAR(fit.seeds(1).onset().high_rpm(), 5.625, 1e-12);
  ASSERT_EQ(fit.seeds(1).intermittent_rpm_size(), 1);
  EXPECT_NEAR(fit.seeds(1).intermittent_rpm(0), 2, 1e-12);
  // Two seeds combined: the lower ends.
  EXPECT_NEAR(fit.combined().low_rpm(), 3.25, 1e-12);
  EXPECT_NEAR(fit.combined().high_rpm(), 3.375, 1e-12);
  EXPECT_DOUBLE_EQ(fit.tolerance_rpm(), 0.125);
  EXPECT_EQ(fit.band_size(), 3);  // no samples here: the band has no data
  EXPECT_EQ(fit.band(0).combined().outcome(), "no_data");
  // The hinge fit of the forcing uses the refinement points too.
  ASSERT_EQ(s.omega_c_fits_size(), 1);
  EXPECT_EQ(s.omega_c_fits(0).n_points(), 22);
  // Stored as kind "onset" beside the hinge.
  EXPECT_TRUE(store_->GetFit(id, "onset", fit.forcing_key()).ok());
  // Another order of results: the same points at the same indices.
  const drum::v1::Sweep other = Load(run_sweep(true));
  ASSERT_EQ(other.points_size(), s.points_size());
  for (int i = 0; i < s.points_size(); ++i) {
    EXPECT_EQ(other.points(i).index(), s.points(i).index());
    EXPECT_EQ(other.points(i).omega_rpm(), s.points(i).omega_rpm());
    EXPECT_EQ(other.points(i).regime_strict(), s.points(i).regime_strict());
  }
  // A refinement point's scene is the grid's scene at its speed.
  std::vector<std::string> scenes;
  drum::v1::CreateSweepRequest r = TinyRequest();
  StatusOr<SweepSpec> spec = ResolveSweepRequest(r, &scenes);
  ASSERT_TRUE(spec.ok());
  EXPECT_EQ(*PointSceneJson(*spec, 1, 0, 5.0), scenes[4]);
}

TEST_F(SweepCoordinatorTest, SweepStateFollowsItsPoints) {
  const std::string failed = CreateSweep({0.0}, {2, 4});
  Finish(0, RunState::kFailed, 0, "boom");
  Finish(1, RunState::kFailed, 0, "boom");
  const std::string cancelled = CreateSweep({0.0}, {2, 4});
  ASSERT_TRUE(store_->RequestCancel(runs_[0].id).ok());
  ASSERT_TRUE(store_->RequestCancel(runs_[1].id).ok());
  const std::string open = CreateSweep({0.0}, {2, 4});
  // The thread's start-up pass re-checks every unfinished sweep.
  std::vector<std::string> updated;
  std::mutex mu;
  SweepCoordinator::Options o;
  o.recheck_seconds = 0.05;
  SweepCoordinator thread(store_.get(), o, [&](const std::string& id) {
    std::lock_guard<std::mutex> lock(mu);
    updated.push_back(id);
  });
  thread.Start();
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < end &&
         (store_->GetSweep(failed)->state != RunState::kFailed ||
          store_->GetSweep(cancelled)->state != RunState::kCancelled)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(store_->GetSweep(failed)->state, RunState::kFailed);
  EXPECT_EQ(store_->GetSweep(failed)->failure_reason, "every point failed");
  EXPECT_EQ(store_->GetSweep(cancelled)->state, RunState::kCancelled);
  EXPECT_EQ(store_->GetSweep(open)->state, RunState::kQueued);
  // A notification brings the open sweep to its end too.
  Finish(0, RunState::kSucceeded, 1e-9);
  Finish(1, RunState::kFailed, 0, "boom");
  thread.NotifyRunChanged(open);
  while (std::chrono::steady_clock::now() < end &&
         store_->GetSweep(open)->state != RunState::kSucceeded) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(store_->GetSweep(open)->state, RunState::kSucceeded);
  thread.Stop();
  std::lock_guard<std::mutex> lock(mu);
  EXPECT_GE(updated.size(), 3u);
}

// A WatchSweep session with a fake transport that records what it is sent.
class FakeSweepWatch final : public SweepWatchSession {
 public:
  using SweepWatchSession::SweepWatchSession;
  std::vector<drum::v1::WatchSweepResponse> sent;
  std::optional<grpc::Status> finished;
  std::mutex mu;

 protected:
  void DoWrite(const drum::v1::WatchSweepResponse& m) override {
    {
      std::lock_guard<std::mutex> lock(mu);
      sent.push_back(m);
    }
    OnWriteDone(true);  // an instant client
  }
  void DoFinish(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mu);
    finished = status;
  }
};

TEST_F(SweepCoordinatorTest, WatchSendsEveryPointThenChangesAndFitsThenTheFinalSweep) {
  const std::string id = CreateSweep({0.0}, {1, 2, 3});
  SweepWatchHub::Options o;
  o.poll_seconds = 0.02;
  SweepWatchHub hub(store_.get(), o);
  auto watch = std::make_shared<FakeSweepWatch>(id);
  hub.Add(watch);
  auto unknown = std::make_shared<FakeSweepWatch>("sweep-000000000000");
  hub.Add(unknown);
  auto wait = [&](const std::function<bool()>& pred) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (std::chrono::steady_clock::now() < end) {
      {
        std::lock_guard<std::mutex> l1(watch->mu);
        std::lock_guard<std::mutex> l2(unknown->mu);
        if (pred()) return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return false;
  };
  ASSERT_TRUE(wait([&] { return watch->sent.size() >= 3 && unknown->finished.has_value(); }));
  EXPECT_EQ(unknown->finished->error_code(), grpc::StatusCode::NOT_FOUND);
  {
    std::lock_guard<std::mutex> lock(watch->mu);
    ASSERT_EQ(watch->sent.size(), 3u) << "one message per point, nothing repeated";
    for (int p = 0; p < 3; ++p) {
      ASSERT_TRUE(watch->sent[p].has_point());
      EXPECT_EQ(watch->sent[p].point().index(), p);
      EXPECT_EQ(watch->sent[p].point().run_state(), drum::v1::RUN_STATE_QUEUED);
    }
  }
  for (size_t p = 0; p < 3; ++p) Finish(p, RunState::kSucceeded, 1e-9 * (1.0 + p * p));
  ASSERT_TRUE(coordinator_->Update(id).ok());
  hub.Poke(id);
  ASSERT_TRUE(wait([&] { return watch->finished.has_value(); }));
  EXPECT_TRUE(watch->finished->ok());
  std::lock_guard<std::mutex> lock(watch->mu);
  ASSERT_EQ(watch->sent.size(), 3u + 3u + 1u + 1u + 1u);
  for (int p = 0; p < 3; ++p) {
    EXPECT_EQ(watch->sent[3 + p].point().run_state(), drum::v1::RUN_STATE_SUCCEEDED);
  }
  ASSERT_TRUE(watch->sent[6].has_omega_c_fit());
  ASSERT_TRUE(watch->sent[7].has_onset_fit());
  ASSERT_TRUE(watch->sent[8].has_sweep());
  EXPECT_EQ(watch->sent[8].sweep().state(), drum::v1::RUN_STATE_SUCCEEDED);
  EXPECT_EQ(watch->sent[8].sweep().omega_c_fits_size(), 1);
  hub.Shutdown();
}

}  // namespace
}  // namespace drum::server
