// Normal contact: restitution and duration against the spring-dashpot's closed
// form, for particle pairs and particle-wall contacts, both calibrations, both
// normal-force conventions, several impact speeds, and the integrator's
// known restitution error at coarse dt.
#include <cmath>

#include <gtest/gtest.h>

#include "engine/contact_params.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

using testing::ClosedForm;
using testing::EmptyLab;
using testing::FollowCollision;
using testing::SpringDashpot;

// Two particles approaching head-on along y; the contact starts `phase`
// (fraction of a step) after a step boundary.
testing::Collision PairCollision(const Scene& base, double speed, double phase) {
  Scene s = base;
  const double d = s.particle_diameter;
  const double gap = speed * s.dt * (3 + phase);  // both move: closing speed 2*speed
  s.explicit_particles = {{{0, 0.5 * (d + gap), 0}, {0, -speed, 0}, {}},
                          {{0, -0.5 * (d + gap), 0}, {0, speed, 0}, {}}};
  Simulation sim(s);
  sim.SetState({{s.explicit_particles[0].position, s.explicit_particles[0].velocity, {}},
                {s.explicit_particles[1].position, s.explicit_particles[1].velocity, {}}});
  return FollowCollision(&sim, 1, {0, 1, 0}, [d](const std::vector<ParticleState>& st) {
    return d - Norm(st[0].position - st[1].position);
  });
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

TEST(NormalContactTest, CalibrationMatchesScience) {
  ContactParams p = DeriveContactParams(EmptyLab());
  EXPECT_NEAR(p.pair.k_n, 26.1716, 1e-3);
  EXPECT_NEAR(p.pair.eta_n, 9.33773e-4, 1e-8);
  EXPECT_NEAR(p.wall.k_n, 52.3432, 1e-3);
  EXPECT_NEAR(p.wall.eta_n, 1.867546e-3, 1e-8);
  EXPECT_NEAR(p.pair.k_t / p.pair.k_n, 2.0 / 7.0, 1e-12);
  EXPECT_NEAR(p.pair.eta_t / p.pair.eta_n, 2.0 / 7.0, 1e-12);
}

// Expected e: the closed form plus the integrator's first-order bias
// (VerletRestitutionBias, -2.6e-3 at t_c/50); tolerance 1e-3 on e (the
// contact-phase scatter) and 2 dt on the duration.
TEST(NormalContactTest, PairRestitutionAndDurationUnclipped) {
  Scene s = EmptyLab();
  ClosedForm exact = SpringDashpot(DeriveContactParams(s).pair.k_n, DeriveContactParams(s).pair.eta_n,
                                   0.5 * s.ParticleMass(), false);
  EXPECT_NEAR(exact.duration, 5e-4, 1e-12);
  EXPECT_NEAR(exact.restitution, 0.7, 1e-12);
  for (double speed : {0.01, 0.1, 0.5, 2.0}) {
    auto c = PairCollision(s, speed, 0.37);
    ASSERT_TRUE(c.completed) << speed;
    EXPECT_NEAR(c.restitution, 0.7 + testing::VerletRestitutionBias(0.7, 0.02), 1e-3) << "speed " << speed;
    EXPECT_NEAR(c.duration, 5e-4, 2 * s.dt) << "speed " << speed;
  }
}

TEST(NormalContactTest, PairRestitutionClipped) {
  Scene s = EmptyLab();
  s.clip_normal_force = true;
  ContactParams p = DeriveContactParams(s);
  ClosedForm exact = SpringDashpot(p.pair.k_n, p.pair.eta_n, 0.5 * s.ParticleMass(), true);
  EXPECT_NEAR(exact.restitution, 0.718, 1e-3);  // SCIENCE.md s.2
  for (double speed : {0.05, 0.5}) {
    auto c = PairCollision(s, speed, 0.61);
    ASSERT_TRUE(c.completed);
    // Clipping changes the end of the contact; the dashpot lag stays: the
    // bias is the unclipped one within the 2e-3 tolerance.
    EXPECT_NEAR(c.restitution, exact.restitution + testing::VerletRestitutionBias(0.7, 0.02), 2e-3)
        << "speed " << speed;
    EXPECT_NEAR(c.duration, exact.duration, 2 * s.dt) << "speed " << speed;
  }
}

TEST(NormalContactTest, WallRestitutionPerContactCalibration) {
  Scene s = EmptyLab();
  for (double speed : {0.01, 0.2, 1.0}) {
    auto c = WallCollision(s, speed, 0.2);
    ASSERT_TRUE(c.completed);
    EXPECT_NEAR(c.restitution, 0.7 + testing::VerletRestitutionBias(0.7, 0.02), 1e-3) << "speed " << speed;
    EXPECT_NEAR(c.duration, 5e-4, 2 * s.dt) << "speed " << speed;
  }
}

TEST(NormalContactTest, WallRestitutionSingleStiffness) {
  Scene s = EmptyLab();
  s.wall_calibration = WallCalibration::kSingleStiffness;
  ContactParams p = DeriveContactParams(s);
  ClosedForm exact = SpringDashpot(p.wall.k_n, p.wall.eta_n, s.ParticleMass(), false);
  EXPECT_NEAR(exact.duration, 7.05e-4, 0.01e-4);  // SCIENCE.md s.2
  EXPECT_NEAR(exact.restitution, 0.778, 1e-3);
  // Mean over 8 contact phases (one phase alone scatters by about 2e-3).
  double e_sum = 0;
  for (int k = 0; k < 8; ++k) {
    auto c = WallCollision(s, 0.3, (k + 0.5) / 8);
    ASSERT_TRUE(c.completed);
    e_sum += c.restitution;
    EXPECT_NEAR(c.duration, exact.duration, 2 * s.dt);
  }
  EXPECT_NEAR(e_sum / 8,
              exact.restitution + testing::VerletRestitutionBias(exact.restitution, s.dt / exact.duration), 1e-3);
}

// Restitution error against dt, averaged over 16 contact phases, follows the
// derived first-order bias (VerletRestitutionBias) within 10% (plus 2e-4) at
// t_c/10, /20 and /50, and shrinks as dt does.
TEST(NormalContactTest, RestitutionErrorScalesWithDt) {
  double previous = 1;
  for (double ratio : {10.0, 20.0, 50.0}) {
    Scene s = EmptyLab();
    s.dt = s.collision_time / ratio;
    double sum = 0;
    const int phases = 16;
    for (int k = 0; k < phases; ++k) {
      auto c = PairCollision(s, 0.1, (k + 0.5) / phases);
      ASSERT_TRUE(c.completed);
      sum += c.restitution - 0.7;
    }
    const double mean_error = sum / phases;
    const double expected = testing::VerletRestitutionBias(0.7, 1.0 / ratio);
    EXPECT_NEAR(mean_error, expected, 0.10 * std::abs(expected) + 2e-4) << "dt = t_c/" << ratio;
    EXPECT_LT(std::abs(mean_error), previous);
    previous = std::abs(mean_error);
  }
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
  auto rnd = [&x] { x = x * 6364136223846793005ULL + 1442695040888963407ULL; return ((x >> 11) * 0x1.0p-53) - 0.5; };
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
