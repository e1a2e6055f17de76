// Beds of many particles through RunScene: co-rotation (K = K_rigid), a bed at
// rest for seconds (no creep), dense beds at the stability limit, the fastest
// drum, divergence reporting, determinism and the settled-bed cache.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <thread>

#include "convert/summary_conversion.h"
#include "engine/contact_params.h"
#include "engine/filling.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

using testing::SmallDrum;

std::string TempDir(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() /
           ("drumsim-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  return p.string();
}

TEST(BedTest, SettledBedCoRotatesWithDrum) {
  Scene s = SmallDrum();
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.samples.size(), 30u);
  // After 0.1 s of spin-up the bed turns as a solid body: K within 5% of K_rigid.
  for (const Sample& smp : out.samples) {
    if (smp.time < 0.1) continue;
    EXPECT_NEAR(smp.kinetic_translational / smp.kinetic_rigid, 1.0, 0.05) << "t = " << smp.time;
  }
  // The stored summary carries the analysis: Delta K_min near zero on the
  // m g d scale (the bed co-rotates), no avalanche, so no period or angles.
  nlohmann::json j = drum::SummaryToJson(drum::SummaryToProto(s, out.summary));
  const double mgd = s.ParticleMass() * 9.81 * s.particle_diameter;
  ASSERT_TRUE(j["delta_k_min"].is_number());
  EXPECT_LT(std::abs(j["delta_k_min"].get<double>()), mgd);
  EXPECT_EQ(j["avalanche_count"], 0);
  EXPECT_TRUE(j["mean_avalanche_period"].is_null());
  EXPECT_TRUE(j["surface_angle_before"].is_null());
  EXPECT_TRUE(j["regime"].is_string());
}

// In both numerics.precision modes (the mixed kernel's float law must not
// pump energy into a bed at rest either).
class BedAtRestTest : public ::testing::TestWithParam<Precision> {};

TEST_P(BedAtRestTest, BedAtRestForSecondsHasNoEnergyCreep) {
  Scene s = SmallDrum();
  s.precision = GetParam();
  s.omega = 0;
  s.duration = 2.0;
  s.sample_interval = 0.1;
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  const double mgd = s.ParticleMass() * 9.81 * s.particle_diameter;
  const double u0 = out.samples.front().potential;
  // The bed restarts with its contact springs unloaded and re-settles within
  // 0.3 s; after that K only decays (no creep) and stays below 1e-6 m g d per
  // particle, and the potential energy stays put to 1e-4 m g d per particle.
  double k_settled = 0;
  for (const Sample& smp : out.samples) {
    const double k = smp.kinetic_translational + smp.kinetic_rotational;
    EXPECT_NEAR(smp.potential, u0, 1e-4 * mgd * s.particle_count) << smp.time;
    if (smp.time < 0.3 - 1e-9) continue;
    if (k_settled == 0) k_settled = k;
    EXPECT_LT(k, 1e-6 * mgd * s.particle_count) << smp.time;
    EXPECT_LE(k, k_settled * 1.01) << "energy creep at t = " << smp.time;
  }
  const auto& last = out.samples.back();
  EXPECT_LT(last.kinetic_translational + last.kinetic_rotational, 0.5 * k_settled);
}

INSTANTIATE_TEST_SUITE_P(Precision, BedAtRestTest,
                         ::testing::Values(Precision::kDouble, Precision::kMixed),
                         [](const ::testing::TestParamInfo<Precision>& info) {
                           return info.param == Precision::kDouble ? "Double" : "Mixed";
                         });

// The dense-bed bound dt_two_body/sqrt(12) (0.089 t_c for the paper's law,
// set by the wall rolling spring) is conservative, and the margin is measured
// here on a settled 300-grain bed in a turning drum: at 0.95 of the bound K
// stays within 2 x K_rigid for 0.5 s; just over it the scene is refused; and
// the refused region holds real instability: stepped without validation at
// 4 x the bound (0.36 t_c), the same bed runs away (K above 100 x K_rigid
// within 0.5 s), while 3 x the bound still stays within 2.5 x K_rigid. The
// margins the engine shows: docs/validation.md section 5.
TEST(BedTest, DenseBedStabilityLimitIsRealAndRespected) {
  Scene s = SmallDrum();
  s.duration = 0.2;
  const double limit = DeriveContactParams(s).dt_critical;
  RunOutcome settled = RunScene(s, {}, {});
  ASSERT_TRUE(settled.status.ok());
  const double k_rigid = settled.samples.back().kinetic_rigid;
  Scene fast = s;
  fast.dt = 0.95 * limit;
  fast.duration = 0.5;
  fast.sample_interval = 100 * fast.dt;
  fast.explicit_particles.clear();
  for (const auto& p : settled.final_state)
    fast.explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
  RunOutcome out = RunScene(fast, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  for (const Sample& smp : out.samples)
    EXPECT_LT(smp.kinetic_translational, 2 * k_rigid) << smp.time;
  Scene over = fast;
  over.dt = 1.05 * limit;
  Status st = ValidateScene(over);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("time.dt"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("stability"), std::string::npos) << st.message();

  auto max_kinetic = [&](double factor) {
    Scene q = s;
    q.dt = factor * limit;
    Simulation sim(q);
    sim.SetState(settled.final_state);
    double k_max = 0;
    for (int i = 0; i < static_cast<int>(0.5 / q.dt); ++i) {
      if (!sim.Step().ok()) return std::numeric_limits<double>::infinity();
      if (i % 50 == 0) k_max = std::max(k_max, sim.ComputeEnergies().kinetic_translational);
    }
    return k_max;
  };
  EXPECT_LT(max_kinetic(3.0), 2.5 * k_rigid);
  EXPECT_GT(max_kinetic(4.0), 100 * k_rigid);
}

TEST(BedTest, DtNearLimitWarns) {
  Scene s = SmallDrum();
  s.particle_count = 20;
  s.duration = 0.01;
  s.dt = 0.6 * DeriveContactParams(s).dt_critical;
  s.sample_interval = s.dt * 10;
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_FALSE(out.summary.warnings.empty());
  EXPECT_NE(out.summary.warnings.front().find("stability"), std::string::npos);
}

TEST(BedTest, FastestDrumStaysInside) {
  Scene s = SmallDrum();
  s.omega = 2 * std::numbers::pi * 120.0 / 60.0;  // the scene format's maximum
  s.vibration_amplitude = 1.7e-6;
  s.duration = 0.3;
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  const double R = 0.5 * s.drum_diameter;
  for (const auto& p : out.final_state) {
    EXPECT_LT(std::hypot(p.position.y, p.position.z), R);
    EXPECT_LT(std::abs(p.position.x), 0.5 * s.drum_length + 2e-6);
  }
  for (const Sample& smp : out.samples) EXPECT_TRUE(std::isfinite(smp.kinetic_translational));
}

TEST(BedTest, BlowUpEndsWithReasonNotNumbers) {
  // A particle launched at 1000 m/s into the wall with a soft contact passes
  // through it: the run must fail with a reason and keep no samples.
  Scene s = testing::EmptyLab();
  s.collision_time = 5e-3;
  s.dt = 1e-4;
  s.duration = 0.01;
  s.sample_interval = 1e-3;
  s.explicit_particles = {{{0, 0.02, 0}, {0, 1000, 0}, {}}};
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_EQ(out.status.code(), StatusCode::kDiverged) << out.status.ToString();
  EXPECT_NE(out.status.message().find("escaped"), std::string::npos) << out.status.message();
  EXPECT_TRUE(out.samples.empty());
}

// The accepted branch of the start-up overlap rule: a pair overlapping by 4%
// of d (under kMaxExplicitOverlapFraction) in a still, gravity-free drum is a
// pre-loaded contact. It pushes apart without tripping the runaway-energy
// check, and the kinetic energy it ends with is at most the spring's stored
// 1/2 k delta^2 (the dashpot takes the rest: at e = 0.7 between e^2 and 1 of it).
TEST(BedTest, AcceptedStartupOverlapSeparatesCleanly) {
  Scene s = testing::EmptyLab();
  const double d = s.particle_diameter, overlap = 0.04 * d;
  s.duration = 0.01;
  s.sample_interval = 1e-3;
  s.explicit_particles = {{{0, 0.5 * (d - overlap), 0}, {}, {}},
                          {{0, -0.5 * (d - overlap), 0}, {}, {}}};
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.final_state.size(), 2u);
  const double gap = Norm(out.final_state[0].position - out.final_state[1].position) - d;
  EXPECT_GT(gap, 0) << "the pair must have separated";
  const double m = s.ParticleMass();
  const double k_final = 0.5 * m *
                         (Dot(out.final_state[0].velocity, out.final_state[0].velocity) +
                          Dot(out.final_state[1].velocity, out.final_state[1].velocity));
  const double stored = 0.5 * DeriveContactParams(s).pair.k_n * overlap * overlap;
  EXPECT_LT(k_final, stored);
  EXPECT_GT(k_final, 0.3 * stored);
}

TEST(BedTest, SameSceneAndSeedGiveIdenticalSamples) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.vibration_amplitude = 0.8e-6;
  s.duration = 0.1;
  RunOutcome a = RunScene(s, {}, {});
  RunOutcome b = RunScene(s, {}, {});
  ASSERT_TRUE(a.status.ok() && b.status.ok());
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (size_t i = 0; i < a.samples.size(); ++i) {
    EXPECT_EQ(a.samples[i].kinetic_translational, b.samples[i].kinetic_translational);
    EXPECT_EQ(a.samples[i].potential, b.samples[i].potential);
  }
  s.seed = 2;
  RunOutcome c = RunScene(s, {}, {});
  ASSERT_TRUE(c.status.ok());
  EXPECT_NE(a.samples.back().potential, c.samples.back().potential);
}

TEST(BedTest, CachedBedGivesTheSameRun) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.duration = 0.05;
  RunOptions opts;
  opts.bed_cache_dir = TempDir("cache");
  RunOutcome first = RunScene(s, opts, {});
  ASSERT_TRUE(first.status.ok());
  EXPECT_FALSE(first.summary.bed_from_cache);
  EXPECT_GT(first.summary.settle_steps, 0);
  s.omega *= 2;  // Omega is not part of the filling: the bed is shared
  RunOutcome second = RunScene(s, opts, {});
  ASSERT_TRUE(second.status.ok());
  EXPECT_TRUE(second.summary.bed_from_cache);
  EXPECT_EQ(second.summary.settle_steps, 0);
  s.omega /= 2;
  RunOutcome third = RunScene(s, opts, {});
  ASSERT_EQ(first.samples.size(), third.samples.size());
  for (size_t i = 0; i < first.samples.size(); ++i) {
    EXPECT_EQ(first.samples[i].kinetic_translational, third.samples[i].kinetic_translational);
  }
  std::filesystem::remove_all(opts.bed_cache_dir);
}

void ExpectSameSamples(const RunOutcome& a, const RunOutcome& b) {
  ASSERT_EQ(a.samples.size(), b.samples.size());
  ASSERT_FALSE(a.samples.empty());
  for (size_t i = 0; i < a.samples.size(); ++i) {
    EXPECT_TRUE(SameSample(a.samples[i], b.samples[i])) << "sample " << i;
  }
}

bool HasWarningContaining(const RunSummary& summary, const std::string& text) {
  for (const std::string& w : summary.warnings) {
    if (w.find(text) != std::string::npos) return true;
  }
  return false;
}

TEST(BedTest, CacheOnCacheOffAndCacheHitGiveTheSameSamples) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.vibration_amplitude = 0.8e-6;
  s.duration = 0.05;
  RunOutcome off = RunScene(s, {}, {});
  RunOptions opts;
  opts.bed_cache_dir = TempDir("cache-on-off");
  RunOutcome fresh = RunScene(s, opts, {});
  RunOutcome hit = RunScene(s, opts, {});
  ASSERT_TRUE(off.status.ok() && fresh.status.ok() && hit.status.ok());
  EXPECT_FALSE(fresh.summary.bed_from_cache);
  EXPECT_TRUE(hit.summary.bed_from_cache);
  ExpectSameSamples(off, fresh);
  ExpectSameSamples(fresh, hit);
  std::filesystem::remove_all(opts.bed_cache_dir);
}

// A bed stamped with another build's identity (or with none, format 1) is
// settled afresh, the file is replaced by this build's bed, the summary says
// so, and the run is the one a cold cache gives.
TEST(BedTest, BedOfAnotherBuildIsNotTakenAndIsReplaced) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.duration = 0.05;
  RunOptions opts;
  opts.bed_cache_dir = TempDir("cache-other-build");
  RunOutcome cold = RunScene(s, opts, {});
  ASSERT_TRUE(cold.status.ok());
  const std::string file = cold.summary.bed_cache_file;
  StatusOr<std::vector<ParticleState>> bed = LoadBed(file, s.ParticleCount(), BuildVersion());
  ASSERT_TRUE(bed.ok()) << bed.status().message();

  // The same bed with a slightly moved particle, stamped by another build: were
  // it taken, the samples would differ from the cold run's.
  std::vector<ParticleState> other = *bed;
  other[0].position.z += 1e-9;
  const std::string other_build = "0.0.1+0000000.x86-64";
  ASSERT_TRUE(SaveBed(file, other, other_build).ok());
  EXPECT_EQ(LoadBed(file, s.ParticleCount(), BuildVersion()).status().code(),
            StatusCode::kFailedPrecondition);
  RunOutcome rerun = RunScene(s, opts, {});
  ASSERT_TRUE(rerun.status.ok());
  EXPECT_FALSE(rerun.summary.bed_from_cache);
  EXPECT_GT(rerun.summary.settle_steps, 0);
  EXPECT_TRUE(HasWarningContaining(rerun.summary, "settled by build " + other_build));
  EXPECT_TRUE(HasWarningContaining(rerun.summary, "settled afresh"));
  ExpectSameSamples(cold, rerun);
  EXPECT_TRUE(LoadBed(file, s.ParticleCount(), BuildVersion()).ok());

  // A format-1 file (magic "\0DRUMDB1", no build) is refused the same way.
  {
    std::ofstream out(file, std::ios::binary | std::ios::trunc);
    const uint64_t magic_v1 = 0x3142444d55524400ULL, n = other.size();
    out.write(reinterpret_cast<const char*>(&magic_v1), sizeof magic_v1);
    out.write(reinterpret_cast<const char*>(&n), sizeof n);
    out.write(reinterpret_cast<const char*>(other.data()),
              static_cast<std::streamsize>(n * sizeof(ParticleState)));
  }
  RunOutcome from_v1 = RunScene(s, opts, {});
  ASSERT_TRUE(from_v1.status.ok());
  EXPECT_FALSE(from_v1.summary.bed_from_cache);
  EXPECT_TRUE(HasWarningContaining(from_v1.summary, "records no build"));
  ExpectSameSamples(cold, from_v1);
  std::filesystem::remove_all(opts.bed_cache_dir);
}

TEST(BedTest, RotateBedAboutAxisTurnsLikeTheDrum) {
  std::vector<ParticleState> bed(1);
  bed[0].position = {0.3, 1.0, 0.0};
  bed[0].velocity = {0.0, 0.0, -2.0};
  bed[0].angular_velocity = {5.0, 0.0, 1.0};
  RotateBedAboutAxis(std::numbers::pi / 2, &bed);  // +90 deg about +x: y -> z, z -> -y
  EXPECT_NEAR(bed[0].position.x, 0.3, 1e-15);
  EXPECT_NEAR(bed[0].position.y, 0.0, 1e-15);
  EXPECT_NEAR(bed[0].position.z, 1.0, 1e-15);
  EXPECT_NEAR(bed[0].velocity.y, 2.0, 1e-15);
  EXPECT_NEAR(bed[0].velocity.z, 0.0, 1e-15);
  EXPECT_NEAR(bed[0].angular_velocity.x, 5.0, 1e-15);
  EXPECT_NEAR(bed[0].angular_velocity.y, -1.0, 1e-15);
}

// filling.pre_rotation_deg turns the settled bed before the rotating phase: the free
// surface starts at that angle (measured by the sampled surface angle, within 3 deg at
// 30 deg, below the angle of repose so the bed holds), and the turned run reuses the
// untilted run's cached bed.
TEST(BedTest, PreRotationTiltsTheSurfaceAndSharesTheBed) {
  Scene s = SmallDrum();
  s.duration = 0.03;
  RunOptions opts;
  opts.bed_cache_dir = TempDir("prerot");
  RunOutcome flat = RunScene(s, opts, {});
  ASSERT_TRUE(flat.status.ok()) << flat.status.ToString();
  s.pre_rotation_deg = 30;
  RunOutcome tilted = RunScene(s, opts, {});
  ASSERT_TRUE(tilted.status.ok()) << tilted.status.ToString();
  EXPECT_TRUE(tilted.summary.bed_from_cache);
  ASSERT_FALSE(flat.samples.empty());
  ASSERT_FALSE(tilted.samples.empty());
  EXPECT_NEAR(flat.samples.front().surface_angle, 0.0, 3.0);
  EXPECT_NEAR(tilted.samples.front().surface_angle - flat.samples.front().surface_angle, 30.0, 3.0);
  EXPECT_NEAR(tilted.samples.back().surface_angle - flat.samples.back().surface_angle, 30.0, 3.0);
  std::filesystem::remove_all(opts.bed_cache_dir);
}

// time.stop = "decided" ends the run at the first check whose analysis settles
// the regime; its samples are the first samples of the same run at full
// length, bit for bit, and its summary says why and when it stopped.
TEST(BedTest, DecidedStopEndsEarlyOnAPrefixOfTheFullRun) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.omega = 30 * 2 * std::numbers::pi / 60;
  s.duration = 1.0;
  RunOutcome full = RunScene(s, {}, {});
  ASSERT_TRUE(full.status.ok()) << full.status.message();
  EXPECT_EQ(full.summary.stop_reason, "length");
  s.stop = StopRule::kDecided;
  s.decided_flow_turns = 0.05;
  s.decided_gaps = 2;
  RunOutcome decided = RunScene(s, {}, {});
  ASSERT_TRUE(decided.status.ok()) << decided.status.message();
  ASSERT_EQ(decided.summary.stop_reason, "decided");
  EXPECT_FALSE(decided.summary.stop_verdict.empty());
  EXPECT_LT(decided.summary.stop_time, 0.9 * s.duration);
  EXPECT_NEAR(decided.summary.stop_time, decided.samples.back().time, 1e-12);
  ASSERT_LT(decided.samples.size(), full.samples.size());
  for (size_t i = 0; i < decided.samples.size(); ++i) {
    EXPECT_TRUE(SameSample(decided.samples[i], full.samples[i])) << "sample " << i;
  }
  EXPECT_EQ(decided.summary.stop_verdict, analysis::RegimeName(decided.summary.analysis.regime));
}

// The stop rule replayed over the full run's samples (ReplayDecidedStop, what
// `drumsim analyze --stop decided` prints) stops where the decided run stopped,
// with its verdict and, bit for bit, its analysis.
TEST(BedTest, DecidedStopReplayedOverTheFullRunEqualsTheDecidedRun) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.omega = 30 * 2 * std::numbers::pi / 60;
  s.duration = 1.0;
  s.decided_flow_turns = 0.05;
  s.decided_gaps = 2;
  RunOutcome full = RunScene(s, {}, {});
  ASSERT_TRUE(full.status.ok()) << full.status.message();
  Scene decided_scene = s;
  decided_scene.stop = StopRule::kDecided;
  RunOutcome decided = RunScene(decided_scene, {}, {});
  ASSERT_TRUE(decided.status.ok()) << decided.status.message();
  ASSERT_EQ(decided.summary.stop_reason, "decided");

  StatusOr<DecidedStop> replay = ReplayDecidedStop(s, full.samples, full.summary);
  ASSERT_TRUE(replay.ok()) << replay.status().message();
  EXPECT_TRUE(replay->decided);
  EXPECT_EQ(replay->samples, decided.samples.size());
  EXPECT_EQ(replay->step, decided.summary.steps);
  EXPECT_EQ(replay->time, decided.summary.stop_time);
  EXPECT_EQ(analysis::StopVerdictName(replay->verdict), decided.summary.stop_verdict);
  const analysis::RunAnalysis& want = decided.summary.analysis;
  EXPECT_EQ(replay->analysis.regime, want.regime);
  EXPECT_EQ(replay->analysis.regime_strict, want.regime_strict);
  EXPECT_EQ(replay->analysis.gaps, want.gaps);
  EXPECT_EQ(replay->analysis.delta_k_min, want.delta_k_min);
  EXPECT_EQ(replay->analysis.window_samples, want.window_samples);

  // A run too short for any verdict replays as undecided, over all its samples.
  Scene brief = s;
  brief.duration = 0.05;
  RunOutcome short_run = RunScene(brief, {}, {});
  ASSERT_TRUE(short_run.status.ok());
  StatusOr<DecidedStop> none = ReplayDecidedStop(brief, short_run.samples, short_run.summary);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->decided);
  EXPECT_EQ(none->verdict, analysis::StopVerdict::kUndecided);
  EXPECT_EQ(none->samples, short_run.samples.size());
  EXPECT_EQ(ReplayDecidedStop(s, {}, full.summary).status().code(), StatusCode::kInvalidArgument);
}

// A real bed whose walls have almost no friction does not co-rotate: the
// wall slides under the bed, which sits tilted with K far below K_rigid. The run
// ends with regime slipping (by both tests), no gap and no Delta K_min.
TEST(BedTest, ABedOnFrictionlessWallsSlipsAndHasNoDeltaKMin) {
  Scene s = SmallDrum();
  s.particle_count = 150;
  s.sliding_friction_wall = 0.01;
  s.rolling_friction_wall = 0;
  s.omega = 20 * 2 * std::numbers::pi / 60;
  s.duration = 0.6;  // 60000 steps; the window [0.3, 0.6] s spans 0.1 turn
  RunOutcome out = RunScene(s, {}, {});
  ASSERT_TRUE(out.status.ok()) << out.status.message();
  const analysis::RunAnalysis& a = out.summary.analysis;
  ASSERT_TRUE(a.valid);
  EXPECT_LT(a.median_rigid_ratio, 0.5);
  EXPECT_EQ(a.regime, analysis::Regime::kSlipping);
  EXPECT_EQ(a.regime_strict, analysis::Regime::kSlipping);
  EXPECT_EQ(a.gaps, 0);
  EXPECT_FALSE(out.summary.delta_k_min_valid);
  EXPECT_TRUE(std::isnan(a.delta_k_min));
  nlohmann::json j = drum::SummaryToJson(drum::SummaryToProto(s, out.summary));
  EXPECT_EQ(j["regime"], "slipping");
  EXPECT_TRUE(j["delta_k_min"].is_null()) << j["delta_k_min"];
  // Under time.stop = decided the same bed stops as slipping once the window is long enough.
  s.stop = StopRule::kDecided;
  s.decided_flow_turns = 0.05;
  RunOutcome decided = RunScene(s, {}, {});
  ASSERT_TRUE(decided.status.ok()) << decided.status.message();
  EXPECT_EQ(decided.summary.stop_reason, "decided");
  EXPECT_EQ(decided.summary.stop_verdict, "slipping");
}

TEST(BedTest, CancelStopsWithinAStep) {
  Scene s = SmallDrum();
  s.particle_count = 50;
  s.duration = 100;
  std::atomic<bool> cancel{false};
  RunCallbacks cb;
  cb.cancel = &cancel;
  int seen = 0;
  cb.on_sample = [&](const Sample&) {
    if (++seen == 3) cancel = true;
  };
  RunOutcome out = RunScene(s, {}, cb);
  EXPECT_EQ(out.status.code(), StatusCode::kCancelled);
  EXPECT_EQ(seen, 3);
}

}  // namespace
}  // namespace drum::engine

namespace drum::engine {
namespace {

TEST(BedTest, ConcurrentRunsSharingAFillingSettleOnce) {
  Scene s = SmallDrum();
  s.particle_count = 120;
  s.duration = 0.02;
  RunOptions opts;
  opts.bed_cache_dir = TempDir("concurrent");
  RunOutcome a, b;
  Scene s2 = s;
  s2.omega *= 3;  // a different sweep point, same filling
  std::thread ta([&] { a = RunScene(s, opts, {}); });
  std::thread tb([&] { b = RunScene(s2, opts, {}); });
  ta.join();
  tb.join();
  ASSERT_TRUE(a.status.ok() && b.status.ok());
  EXPECT_EQ(a.summary.bed_from_cache + b.summary.bed_from_cache, 1);
  EXPECT_EQ((a.summary.settle_steps > 0) + (b.summary.settle_steps > 0), 1);
  std::filesystem::remove_all(opts.bed_cache_dir);
}

}  // namespace
}  // namespace drum::engine
