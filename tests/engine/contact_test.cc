// Normal contact: restitution and duration against the spring-dashpot's closed
// form, for particle pairs and particle-wall contacts, both calibrations, both
// normal-force conventions, several impact speeds, and the integrator's
// known restitution error at coarse dt.
#include <gtest/gtest.h>

#include <cmath>

#include "engine/contact_params.h"
#include "engine/contact_probe.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

using testing::ClosedForm;
using testing::EmptyLab;
using testing::FollowCollision;
using testing::SpringDashpot;

// Two particles approaching head-on along y (the engine's own probe); the
// contact starts `phase` (fraction of a step) after a step boundary.
PairImpact PairCollision(const Scene& s, double speed, double phase) {
  return MeasureHeadOnPairImpact(s, speed, phase);
}

// The same pair contact in the 1-D reference model of the scheme.
testing::ReferenceContact PairReference(const Scene& s, double speed, double phase) {
  const ContactParams p = DeriveContactParams(s);
  return testing::VerletContactReference(p.pair.k_n, p.pair.eta_n, 0.5 * s.ParticleMass(),
                                         2 * speed, 2 * speed * s.dt * (3 + phase), s.dt,
                                         s.clip_normal_force);
}

// One particle moving radially (+y) into the cylinder wall.
testing::Collision WallCollision(const Scene& base, double speed, double phase) {
  Scene s = base;
  const double r = s.ParticleRadius(), R = 0.5 * s.drum_diameter;
  const double gap = speed * s.dt * (3 + phase);
  Simulation sim(s);
  sim.SetState({{{0, R - r - gap, 0}, {0, speed, 0}, {}}});
  return FollowCollision(&sim, -1, {0, -1, 0}, [r, R](const std::vector<ParticleState>& st) {
    return st[0].position.y + r - R;
  });
}

testing::ReferenceContact WallReference(const Scene& s, double speed, double phase) {
  const ContactParams p = DeriveContactParams(s);
  return testing::VerletContactReference(p.wall.k_n, p.wall.eta_n, s.ParticleMass(), speed,
                                         speed * s.dt * (3 + phase), s.dt, s.clip_normal_force);
}

// Tolerances of the restitution checks (t_c/50, the paper's dt):
//  - against the 1-D reference scheme, per contact phase: 1e-9 (round-off);
//  - against the closed form: 1e-2, above the scheme's per-phase scatter at
//    t_c/50 (docs/validation.md section 5); the phase-averaged bias is tested below.
constexpr double kSchemeTolerance = 1e-9;
constexpr double kClosedFormTolerance = 1e-2;

TEST(NormalContactTest, CalibrationMatchesScience) {
  ContactParams p = DeriveContactParams(EmptyLab());
  EXPECT_NEAR(p.pair.k_n, 26.1716, 1e-3);
  EXPECT_NEAR(p.pair.eta_n, 9.33773e-4, 1e-8);
  EXPECT_NEAR(p.wall.k_n, 52.3432, 1e-3);
  EXPECT_NEAR(p.wall.eta_n, 1.867546e-3, 1e-8);
  EXPECT_NEAR(p.pair.k_t / p.pair.k_n, 2.0 / 7.0, 1e-12);
  EXPECT_NEAR(p.pair.eta_t / p.pair.eta_n, 2.0 / 7.0, 1e-12);
}

TEST(NormalContactTest, PairRestitutionAndDurationUnclipped) {
  Scene s = EmptyLab();
  ClosedForm exact =
      SpringDashpot(DeriveContactParams(s).pair.k_n, DeriveContactParams(s).pair.eta_n,
                    0.5 * s.ParticleMass(), false);
  EXPECT_NEAR(exact.duration, 5e-4, 1e-12);
  EXPECT_NEAR(exact.restitution, 0.7, 1e-12);
  for (double speed : {0.01, 0.1, 0.5, 2.0}) {
    for (double phase : {0.13, 0.37, 0.91}) {
      PairImpact c = PairCollision(s, speed, phase);
      ASSERT_TRUE(c.completed) << speed;
      EXPECT_NEAR(c.restitution, PairReference(s, speed, phase).restitution, kSchemeTolerance)
          << "speed " << speed << " phase " << phase;
      EXPECT_NEAR(c.restitution, exact.restitution, kClosedFormTolerance) << "speed " << speed;
      EXPECT_NEAR(c.duration, 5e-4, 2 * s.dt) << "speed " << speed;
    }
  }
}

TEST(NormalContactTest, PairRestitutionClipped) {
  Scene s = EmptyLab();
  s.clip_normal_force = true;
  ContactParams p = DeriveContactParams(s);
  ClosedForm exact = SpringDashpot(p.pair.k_n, p.pair.eta_n, 0.5 * s.ParticleMass(), true);
  EXPECT_NEAR(exact.restitution, 0.718, 1e-3);  // docs/science.md section 2
  for (double speed : {0.05, 0.5}) {
    for (double phase : {0.23, 0.61}) {
      PairImpact c = PairCollision(s, speed, phase);
      ASSERT_TRUE(c.completed);
      EXPECT_NEAR(c.restitution, PairReference(s, speed, phase).restitution, kSchemeTolerance);
      EXPECT_NEAR(c.restitution, exact.restitution, kClosedFormTolerance) << "speed " << speed;
      EXPECT_NEAR(c.duration, exact.duration, 2 * s.dt) << "speed " << speed;
    }
  }
}

TEST(NormalContactTest, WallRestitutionPerContactCalibration) {
  Scene s = EmptyLab();
  for (double speed : {0.01, 0.2, 1.0}) {
    for (double phase : {0.2, 0.7}) {
      auto c = WallCollision(s, speed, phase);
      ASSERT_TRUE(c.completed);
      EXPECT_NEAR(c.restitution, WallReference(s, speed, phase).restitution, kSchemeTolerance);
      EXPECT_NEAR(c.restitution, 0.7, kClosedFormTolerance) << "speed " << speed;
      EXPECT_NEAR(c.duration, 5e-4, 2 * s.dt) << "speed " << speed;
    }
  }
}

TEST(NormalContactTest, WallRestitutionSingleStiffness) {
  Scene s = EmptyLab();
  s.wall_calibration = WallCalibration::kSingleStiffness;
  ContactParams p = DeriveContactParams(s);
  ClosedForm exact = SpringDashpot(p.wall.k_n, p.wall.eta_n, s.ParticleMass(), false);
  EXPECT_NEAR(exact.duration, 7.05e-4, 0.01e-4);  // docs/science.md section 2
  EXPECT_NEAR(exact.restitution, 0.778, 1e-3);
  for (int k = 0; k < 8; ++k) {
    const double phase = (k + 0.5) / 8;
    auto c = WallCollision(s, 0.3, phase);
    ASSERT_TRUE(c.completed);
    EXPECT_NEAR(c.restitution, WallReference(s, 0.3, phase).restitution, kSchemeTolerance);
    EXPECT_NEAR(c.restitution, exact.restitution, kClosedFormTolerance);
    EXPECT_NEAR(c.duration, exact.duration, 2 * s.dt);
  }
}

// The integrator's known behaviour (docs/science.md section 3): the restitution error
// averaged over 32 uniform contact phases is first order in dt (the
// coefficient at t_c/50 and t_c/100 agree within 10%), negative, and matches
// the reference scheme; it vanishes at fine dt (within 1e-4 of e at t_c/1000);
// a contact that starts on a step boundary loses the full dashpot lag
// (OnStepDashpotLagBias, within 5% at t_c/50 and t_c/100).
TEST(NormalContactTest, RestitutionErrorScalesWithDt) {
  double previous = 1;
  double coefficient[2] = {0, 0};
  int c_index = 0;
  for (double ratio : {10.0, 20.0, 50.0, 100.0, 1000.0}) {
    Scene s = EmptyLab();
    s.dt = s.collision_time / ratio;
    const int phases = 32;
    double sum = 0, reference_sum = 0;
    for (int k = 0; k < phases; ++k) {
      const double phase = (k + 0.5) / phases;
      PairImpact c = PairCollision(s, 0.1, phase);
      ASSERT_TRUE(c.completed);
      sum += c.restitution - 0.7;
      reference_sum += PairReference(s, 0.1, phase).restitution - 0.7;
    }
    const double mean_error = sum / phases;
    EXPECT_NEAR(mean_error, reference_sum / phases, kSchemeTolerance) << "dt = t_c/" << ratio;
    EXPECT_LT(mean_error, 0) << "dt = t_c/" << ratio;
    EXPECT_LT(std::abs(mean_error), previous) << "dt = t_c/" << ratio;
    previous = std::abs(mean_error);
    if (ratio == 50.0 || ratio == 100.0) {
      coefficient[c_index++] = mean_error * ratio;
      const double on_step = PairCollision(s, 0.1, 0.999).restitution - 0.7;
      EXPECT_NEAR(on_step, testing::OnStepDashpotLagBias(0.7, 1.0 / ratio),
                  0.05 * std::abs(testing::OnStepDashpotLagBias(0.7, 1.0 / ratio)))
          << "dt = t_c/" << ratio;
    }
    if (ratio == 1000.0) {
      EXPECT_LT(std::abs(mean_error), 1e-4);
    }
  }
  EXPECT_NEAR(coefficient[0], coefficient[1], 0.1 * std::abs(coefficient[1]));
}

// A restitution of 1 without friction: energy bounded over many collisions.
TEST(NormalContactTest, ElasticGasConservesEnergy) {
  Scene s = EmptyLab();
  s.restitution = 1.0;
  s.drum_diameter = 10e-3;
  s.drum_length = 4e-3;
  // 3 x 3 x 5 lattice with pseudo-random velocities.
  std::vector<ParticleState> st;
  uint64_t x = 12345;
  auto rnd = [&x] {
    x = x * 6364136223846793005ULL + 1442695040888963407ULL;
    return ((x >> 11) * 0x1.0p-53) - 0.5;
  };
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) {
        Vec3 p{(i - 1) * 1.2e-3, (j - 1) * 2.2e-3, (k - 1) * 2.2e-3};
        st.push_back({p, {0.2 * rnd(), 0.2 * rnd(), 0.2 * rnd()}, {}});
      }
  Simulation sim(s);
  sim.SetState(st);
  const double k0 = sim.ComputeEnergies().kinetic_translational;
  double early = 0, late = 0, worst = 0;
  const int steps = 200000;  // 2 s, thousands of collisions
  for (int n = 1; n <= steps; ++n) {
    ASSERT_TRUE(sim.Step().ok());
    if (n % 100 == 0) {
      const double k = sim.ComputeEnergies().kinetic_translational;
      worst = std::max(worst, std::abs(k - k0) / k0);
      if (n <= steps / 10) early += k;
      if (n > steps * 9 / 10) late += k;
    }
  }
  // Instantaneous K dips while springs are loaded; bounded, and no drift.
  EXPECT_LT(worst, 0.25);
  EXPECT_NEAR(late / early, 1.0, 0.02);
}

}  // namespace
}  // namespace drum::engine
