// The vibration probe against closed forms: a grain resting on a vibrating
// cap follows it rigidly (ratio 1: mean K = M (2 pi f A)^2 / 4), a bed without
// vibration has no floor, and RunScene reports the floor of a settled bed.
#include "engine/vibration_probe.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "engine/contact_params.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

// One grain resting on the left cap (gravity -x, along the axis), walls
// vibrating along x at 120 Hz: Gamma = A (2 pi f)^2 / g = 0.058 at 1 um, so it
// never leaves the cap, and 120 Hz is far below the contact's own frequency
// (1 / t_c = 2 kHz), so it follows rigidly.
Scene ProbedCapFloor(double amplitude) {
  Scene s = testing::CapFloor(amplitude);
  s.vibration_floor_transient = 0.05;
  s.vibration_floor_time = 10 / 120.0;  // ten periods
  return s;
}

std::vector<ParticleState> RestingOnCap(const Scene& s) {
  const double k = DeriveContactParams(s).wall.k_n;
  const double x = -0.5 * s.drum_length + s.ParticleRadius() - s.ParticleMass() * 9.81 / k;
  return {{{x, 0, 0}, {}, {}}};
}

TEST(VibrationProbeTest, AGrainOnTheCapFollowsItRigidly) {
  for (double amplitude : {1e-6, 1e-8}) {
    Scene s = ProbedCapFloor(amplitude);
    s.explicit_particles = {{RestingOnCap(s)[0].position, {}, {}}};
    StatusOr<VibrationResponse> r = MeasureVibrationResponse(s, RestingOnCap(s));
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    const double v = 2 * std::numbers::pi * 120 * amplitude;
    EXPECT_DOUBLE_EQ(r->wall_speed, v);
    EXPECT_NEAR(r->rigid_following, 0.25 * s.ParticleMass() * v * v,
                1e-12 * s.ParticleMass() * v * v);
    // Within 5%: the contact flexes by (f / f_contact)^2 ~ 1% and the
    // average over ten periods sampled every step is exact to < 1%.
    EXPECT_NEAR(r->ratio, 1.0, 0.05) << "A = " << amplitude;
    EXPECT_EQ(r->steps, std::llround(0.05 / s.dt) + std::llround(s.vibration_floor_time / s.dt));
  }
}

// Without vibration the grain stays at rest: the floor is zero (to rounding)
// and the ratio undefined.
TEST(VibrationProbeTest, NoVibrationNoFloor) {
  Scene s = ProbedCapFloor(0);
  s.explicit_particles = {{RestingOnCap(s)[0].position, {}, {}}};
  StatusOr<VibrationResponse> r = MeasureVibrationResponse(s, RestingOnCap(s));
  ASSERT_TRUE(r.ok());
  EXPECT_LT(std::abs(r->mean_excess), 1e-20);
  EXPECT_TRUE(std::isnan(r->ratio));
}

TEST(VibrationProbeTest, RefusesABedOfTheWrongSize) {
  Scene s = ProbedCapFloor(1e-6);
  EXPECT_EQ(MeasureVibrationResponse(s, {}).status().code(), StatusCode::kInvalidArgument);
}

// Through RunScene: a settled bed under vibration reports a positive floor
// (its mean K - K_rigid at rest in a resting drum); without vibration the
// floor is 0 by definition; analysis.vibration_floor_time = 0 leaves it
// unmeasured (null in the summary).
TEST(VibrationProbeTest, RunSceneReportsTheFloor) {
  Scene s;
  s.particle_count = 200;
  s.drum_diameter = 16e-3;
  s.drum_length = 4e-3;
  s.omega = 2 * std::numbers::pi * 3.0 / 60.0;
  s.duration = 0.05;
  s.dt = 2.5e-5;
  s.sample_interval = 0.01;
  s.vibration_amplitude = 1e-6;
  s.vibration_floor_time = 0.05;
  s.vibration_floor_transient = 0.02;
  RunOutcome vib = RunScene(s, {}, {});
  ASSERT_TRUE(vib.status.ok()) << vib.status.ToString();
  EXPECT_TRUE(vib.summary.vibration_floor_measured);
  EXPECT_GT(vib.summary.vibration_floor, 0);
  EXPECT_EQ(vib.summary.vibration_probe_steps, std::llround(0.07 / s.dt));
  EXPECT_GT(vib.summary.vibration_response_ratio, 0);
  EXPECT_EQ(vib.summary.delta_k_min_definition, "gap_mean");
  ASSERT_TRUE(vib.summary.delta_k_min_valid);
  EXPECT_EQ(vib.summary.delta_k_min, vib.summary.analysis.delta_k_min_gap_mean);

  s.vibration_amplitude = 0;
  RunOutcome still = RunScene(s, {}, {});
  ASSERT_TRUE(still.status.ok());
  EXPECT_TRUE(still.summary.vibration_floor_measured);
  EXPECT_EQ(still.summary.vibration_floor, 0.0);
  EXPECT_EQ(still.summary.vibration_probe_steps, 0);

  s.vibration_amplitude = 1e-6;
  s.vibration_floor_time = 0;
  RunOutcome unmeasured = RunScene(s, {}, {});
  ASSERT_TRUE(unmeasured.status.ok());
  EXPECT_FALSE(unmeasured.summary.vibration_floor_measured);
  // The probe only reads the bed: the run's samples are those of a run without it.
  EXPECT_EQ(unmeasured.samples.size(), vib.samples.size());
  for (size_t i = 0; i < vib.samples.size(); ++i) {
    EXPECT_EQ(unmeasured.samples[i].kinetic_translational, vib.samples[i].kinetic_translational)
        << i;
  }
}

}  // namespace
}  // namespace drum::engine
