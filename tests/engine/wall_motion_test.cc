// Moving walls: a particle resting on a vibrating end cap follows it, and the
// vibration's share of K scales as A^2 down to A = 1 nm.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

// One particle resting on the left cap (gravity -x) with the walls vibrating.
using testing::CapFloor;

struct Follow {
  double mean_kinetic;        // J, over the measuring window
  double velocity_amplitude;  // m/s, max |v_x|
  double max_gap_change;      // m, max |(x_p - x_wall) - mean|
};

Follow RestOnVibratingCap(double amplitude) {
  Scene s = CapFloor(amplitude);
  const double r = s.ParticleRadius(), half_l = 0.5 * s.drum_length, m = s.ParticleMass();
  const double k = DeriveContactParams(s).wall.k_n;
  Simulation sim(s);
  sim.SetState({{{-half_l + r - m * 9.81 / k, 0, 0}, {}, {}}});
  const double omega_f = 2 * std::numbers::pi * s.vibration_frequency;
  // 50 ms transient (the contact is damped on t_c = 0.5 ms), then 10 periods.
  for (int n = 0; n < 5000; ++n) EXPECT_TRUE(sim.Step().ok());
  const int steps = static_cast<int>(std::lround(10 / s.vibration_frequency / s.dt));
  double ksum = 0, vmax = 0, gap_sum = 0;
  std::vector<double> gaps;
  for (int n = 0; n < steps; ++n) {
    EXPECT_TRUE(sim.Step().ok());
    const auto p = sim.State()[0];
    ksum += 0.5 * m * Norm2(p.velocity);
    vmax = std::max(vmax, std::abs(p.velocity.x));
    const double wall_x = -half_l + amplitude * std::sin(omega_f * sim.time());
    gaps.push_back(p.position.x - wall_x);
    gap_sum += gaps.back();
  }
  const double mean_gap = gap_sum / steps;
  double worst = 0;
  for (double g : gaps) worst = std::max(worst, std::abs(g - mean_gap));
  return {ksum / steps, vmax, worst};
}

// Gamma = A (2 pi f)^2 / g = 0.058 << 1: the particle never leaves the cap.
TEST(WallMotionTest, ParticleFollowsVibratingCap) {
  const double amplitude = 1e-6;
  Follow f = RestOnVibratingCap(amplitude);
  const double v_wall = 2 * std::numbers::pi * 120 * amplitude;
  EXPECT_NEAR(f.velocity_amplitude, v_wall, 0.03 * v_wall);
  // The gap to the wall stays put to within 5% of A (the contact barely flexes:
  // the forcing is far below the contact frequency).
  EXPECT_LT(f.max_gap_change, 0.05 * amplitude);
  const double m = CapFloor(amplitude).ParticleMass();
  EXPECT_NEAR(f.mean_kinetic, 0.25 * m * v_wall * v_wall, 0.05 * 0.25 * m * v_wall * v_wall);
}

// 1 nm is still resolved in double precision: K scales as A^2 (ratio 100 for
// 10 nm / 1 nm within 2%), and matches 1/4 m (2 pi f A)^2 within 5%.
TEST(WallMotionTest, NanometreAmplitudeScalesAsSquare) {
  Follow small = RestOnVibratingCap(1e-9);
  Follow large = RestOnVibratingCap(1e-8);
  EXPECT_NEAR(large.mean_kinetic / small.mean_kinetic, 100.0, 2.0);
  const double m = CapFloor(1e-9).ParticleMass();
  const double v = 2 * std::numbers::pi * 120 * 1e-9;
  EXPECT_NEAR(small.mean_kinetic, 0.25 * m * v * v, 0.05 * 0.25 * m * v * v);
}

// The rotating cylinder drags a resting particle along with its wall: with
// friction and the drum turning, the contact point's relative velocity
// relaxes to zero and the particle co-moves (rolls with the wall).
TEST(WallMotionTest, RotatingWallVelocityEntersFriction) {
  Scene s = testing::EmptyLab();
  s.gravity = {0, 0, -9.81};
  s.sliding_friction_wall = 0.4;
  s.omega = 2 * std::numbers::pi * 1.0 / 60.0;  // 1 rpm
  const double r = s.ParticleRadius(), R = 0.5 * s.drum_diameter, m = s.ParticleMass();
  const double k = DeriveContactParams(s).wall.k_n;
  Simulation sim(s);
  sim.SetState({{{0, 0, -(R - r + m * 9.81 / k)}, {}, {}}});
  for (int n = 0; n < 20000; ++n) ASSERT_TRUE(sim.Step().ok());
  const auto p = sim.State()[0];
  // Wall speed at the bottom: Omega R along +y (x_hat x (-z_hat) = +y_hat).
  // The contact point moves with the wall: v_y + (w x (-r n))_y, n = +z.
  const double contact_vy = p.velocity.y + Cross(p.angular_velocity, {0, 0, -r}).y;
  EXPECT_NEAR(contact_vy, s.omega * R, 0.02 * s.omega * R);
}

}  // namespace
}  // namespace drum::engine
