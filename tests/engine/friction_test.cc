// Tangential and rolling friction against the closed forms of the 2/7 model.
//
// A sphere (radius r, I = 2/5 m r^2) hits the left end cap (normal +x) with
// normal speed v_n and contact-point tangential speed u_t. With the Coulomb
// limit mu F_n reached throughout (gross slip), the tangential impulse is mu
// times the normal one, J_t = mu m (1 + e) v_n, so v_t drops by mu (1+e) v_n
// and w changes by (5/2) J_t/(m r); the contact point's speed drops by
// (7/2) mu (1+e) v_n. Gross slip therefore needs u_t > (7/2) mu (1+e) v_n.
// Well below that threshold the contact sticks: with k_t/k_n = eta_t/eta_n =
// 2/7 the tangential oscillator of effective mass (2/7) m has the normal
// one's period and damping, so the contact point's tangential velocity comes
// back reversed and scaled by e: u_t' = -e u_t.
#include <gtest/gtest.h>

#include <cmath>

#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

struct Impact {
  Vec3 v, w;  // after
  double e;
};

Impact CapImpact(Scene s, double v_n, double v_t, Vec3 spin) {
  const double r = s.ParticleRadius(), half_l = 0.5 * s.drum_length;
  Simulation sim(s);
  sim.SetState({{{-half_l + r + 3.3 * v_n * s.dt, 0, 0}, {-v_n, v_t, 0}, spin}});
  auto c = testing::FollowCollision(&sim, -1, {1, 0, 0},
                                    [r, half_l](const std::vector<ParticleState>& st) {
                                      return r - (st[0].position.x + half_l);
                                    });
  EXPECT_TRUE(c.completed);
  return {c.velocity_after, c.angular_velocity_after, c.restitution};
}

Scene FrictionLab() {
  Scene s = testing::EmptyLab();
  s.sliding_friction_wall = 0.4;
  s.clip_normal_force = true;  // F_n >= 0: the Coulomb impulse is exactly mu J_n
  return s;
}

TEST(FrictionTest, ObliqueImpactGrossSlip) {
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.1, r = s.ParticleRadius();
  const double v_t = 2.0 * 3.5 * mu * 1.7 * v_n;  // twice the slip threshold
  Impact out = CapImpact(s, v_n, v_t, {});
  const double jn = (1 + out.e) * v_n;  // normal impulse / m, as measured
  EXPECT_NEAR(out.v.y, v_t - mu * jn, 0.01 * mu * jn);
  // Spin from the friction torque -(r - delta/2) n x F_t: w_z = +(5/2) mu jn / r,
  // within 2% (the lever arm r - delta/2 is up to 3% short of r at this speed).
  EXPECT_NEAR(out.w.z, 2.5 * mu * jn / r, 0.02 * 2.5 * mu * jn / r);
}

TEST(FrictionTest, ObliqueImpactSticks) {
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.1, r = s.ParticleRadius();
  const double v_t = 0.15 * 3.5 * mu * 1.7 * v_n;  // far below the slip threshold
  Impact out = CapImpact(s, v_n, v_t, {});
  // Contact point tangential velocity (y): v_y + (w x (-r n))_y = v_y - r w_z.
  const double u_after = out.v.y - r * out.w.z;
  EXPECT_NEAR(u_after / v_t, -out.e, 0.05);
  // Angular momentum about the contact point, m r v_y + I w_z, is conserved.
  // (1%: the torque's lever arm is r - delta/2, not r.)
  EXPECT_NEAR(out.v.y + 0.4 * r * out.w.z, v_t, 1e-2 * v_t);
}

TEST(FrictionTest, ThresholdSeparatesStickAndSlip) {
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.1, r = s.ParticleRadius();
  const double threshold = 3.5 * mu * 1.7 * v_n;
  // Above the threshold the contact point keeps sliding forward; below it
  // comes back reversed.
  Impact above = CapImpact(s, v_n, 1.2 * threshold, {});
  Impact below = CapImpact(s, v_n, 0.5 * threshold, {});
  EXPECT_GT(above.v.y - r * above.w.z, 0);
  EXPECT_LT(below.v.y - r * below.w.z, 0);
}

TEST(FrictionTest, SpinningSphereRebound) {
  // No translation along the wall, spin w_z: contact-point speed u_t = -r w_z
  // (along -y). Gross slip: friction pushes the sphere to +y.
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.05, r = s.ParticleRadius();
  const double w0 = 3.0 * 3.5 * mu * 1.7 * v_n / r;
  Impact out = CapImpact(s, v_n, 0, {0, 0, w0});
  const double jn = (1 + out.e) * v_n;
  EXPECT_NEAR(out.v.y, mu * jn, 0.01 * mu * jn);
  EXPECT_NEAR(out.w.z, w0 - 2.5 * mu * jn / r, 0.02 * 2.5 * mu * jn / r);
}

// Particle-particle: two equal spheres meet head-on along y (normal speed
// v_n each, relative V_n = 2 v_n) with opposite tangential speeds along x
// (relative contact-point speed u_t). Sphere 0 (at +y) receives the normal
// impulse J_n = m (1 + e) v_n and, in gross slip, J_t = mu J_n against the
// slip, in x; each sphere spins by -(5/2) J_t/(m r) about z, so the relative
// contact-point speed drops by 7 mu (1 + e) v_n = (7/2) mu (1 + e) V_n: the wall
// formula with the relative normal speed. Sticking, the relative tangential
// oscillator has mass m/7 = (2/7) m_eff and k_t = (2/7) k_n, the normal period
// again: u_t' = -e u_t. Throughout, each sphere's angular momentum about the
// contact point, -m r v_x + I w_z for sphere 0, is conserved (the force acts there).
// Unlike a flat wall, the spheres slide past each other during the contact,
// which turns the normal by about u_t t_c / d: at the paper's t_c the gross-slip
// impulse comes out 25% short of mu J_n for that reason alone. A contact 50x
// shorter (t_c = 1e-5 s, dt = t_c/50) keeps the turn near 0.5% and the head-on
// closed form holds to 1% (at t_c = 2e-5 s: 1.3%, halving as t_c does).
struct PairImpactOut {
  ParticleState a, b;  // spheres 0 (+y) and 1 (-y) after
  double e;
};

PairImpactOut ObliquePair(Scene s, double v_n, double u_t) {
  s.sliding_friction_particle = 0.4;
  s.collision_time = 1e-5;
  s.dt = s.collision_time / 50;
  const double d = s.particle_diameter, gap = 2 * v_n * s.dt * 3.3;
  Simulation sim(s);
  sim.SetState({{{0, 0.5 * (d + gap), 0}, {0.5 * u_t, -v_n, 0}, {}},
                {{0, -0.5 * (d + gap), 0}, {-0.5 * u_t, v_n, 0}, {}}});
  auto c = testing::FollowCollision(&sim, 1, {0, 1, 0}, [d](const std::vector<ParticleState>& st) {
    return d - Norm(st[0].position - st[1].position);
  });
  EXPECT_TRUE(c.completed);
  std::vector<ParticleState> st = sim.State();
  return {st[0], st[1], c.restitution};
}

// Relative contact-point velocity along x: (v0 + w0 x (-r y)) - (v1 + w1 x (r y)).
double RelativeContactSpeed(const PairImpactOut& o, double r) {
  return o.a.velocity.x + r * o.a.angular_velocity.z - o.b.velocity.x + r * o.b.angular_velocity.z;
}

TEST(FrictionTest, PairObliqueImpactGrossSlip) {
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.05, r = s.ParticleRadius();
  const double threshold = 7 * mu * 1.7 * v_n;
  const double u_t = 2 * threshold;
  PairImpactOut out = ObliquePair(s, v_n, u_t);
  const double jn = (1 + out.e) * v_n;  // normal impulse on sphere 0 / m, as measured
  EXPECT_NEAR(out.a.velocity.y, jn - v_n, 1e-9);
  EXPECT_NEAR(out.a.velocity.x, 0.5 * u_t - mu * jn, 0.01 * mu * jn);
  EXPECT_NEAR(out.b.velocity.x, -0.5 * u_t + mu * jn, 0.01 * mu * jn);
  // Both spins -(5/2) mu jn / r, within 2% (lever arm r - delta/2).
  EXPECT_NEAR(out.a.angular_velocity.z, -2.5 * mu * jn / r, 0.02 * 2.5 * mu * jn / r);
  EXPECT_NEAR(out.b.angular_velocity.z, -2.5 * mu * jn / r, 0.02 * 2.5 * mu * jn / r);
  EXPECT_NEAR(RelativeContactSpeed(out, r), u_t - 7 * mu * jn, 0.02 * 7 * mu * jn);
  EXPECT_NEAR(-out.a.velocity.x + 0.4 * r * out.a.angular_velocity.z, -0.5 * u_t, 1e-2 * 0.5 * u_t);
}

TEST(FrictionTest, PairObliqueImpactSticksAndTheThresholdSeparates) {
  Scene s = FrictionLab();
  const double mu = 0.4, v_n = 0.05, r = s.ParticleRadius();
  const double threshold = 7 * mu * 1.7 * v_n;
  PairImpactOut stick = ObliquePair(s, v_n, 0.15 * threshold);
  EXPECT_NEAR(RelativeContactSpeed(stick, r) / (0.15 * threshold), -stick.e, 0.05);
  EXPECT_NEAR(-stick.a.velocity.x + 0.4 * r * stick.a.angular_velocity.z, -0.5 * 0.15 * threshold,
              1e-2 * 0.5 * 0.15 * threshold);
  // Momentum is exchanged symmetrically: the pair's total stays zero.
  EXPECT_NEAR(stick.a.velocity.x + stick.b.velocity.x, 0, 1e-12);
  EXPECT_GT(RelativeContactSpeed(ObliquePair(s, v_n, 1.2 * threshold), r), 0);
  EXPECT_LT(RelativeContactSpeed(ObliquePair(s, v_n, 0.5 * threshold), r), 0);
}

// Rolling friction: a sphere rolling on the left cap (gravity -x makes it a
// floor). At saturation the rolling torque is mu_r F_n d on a wall, so
// (m + I/r^2) a = -mu_r m g d / r: a = -(10/7) mu_r g while it rolls.
TEST(FrictionTest, RollingFrictionDeceleratesRollingSphere) {
  Scene s = testing::EmptyLab();
  s.gravity = {-9.81, 0, 0};
  s.sliding_friction_wall = 0.4;
  s.rolling_friction_wall = 0.01;
  const double r = s.ParticleRadius(), half_l = 0.5 * s.drum_length, m = s.ParticleMass();
  const double k = DeriveContactParams(s).wall.k_n;
  const double v0 = 0.02;
  // Resting overlap m g / k; rolling without slip: the contact point's
  // velocity v + w x (-r x_hat) = (0, v_y - r w_z, v_z + r w_y) is zero.
  Simulation sim(s);
  sim.SetState({{{-half_l + r - m * 9.81 / k, 0, 0}, {0, v0, 0}, {0, 0, v0 / r}}});
  const double expected_a = -(10.0 / 7.0) * 0.01 * 9.81;
  // Let the contact settle for 20 ms, then measure the mean deceleration.
  for (int n = 0; n < 2000; ++n) ASSERT_TRUE(sim.Step().ok());
  const double t1 = sim.time(), v1 = sim.State()[0].velocity.y;
  for (int n = 0; n < 5000; ++n) ASSERT_TRUE(sim.Step().ok());
  const double t2 = sim.time(), v2 = sim.State()[0].velocity.y;
  EXPECT_NEAR((v2 - v1) / (t2 - t1), expected_a, 0.03 * std::abs(expected_a));
  // And it keeps rolling without slip meanwhile.
  auto st = sim.State()[0];
  EXPECT_NEAR(st.velocity.y - r * st.angular_velocity.z, 0, 1e-3 * v0);
}

}  // namespace
}  // namespace drum::engine
