// The options that change how the vibration and the wall springs act, each
// against its closed form (docs/reproduction_options.md says why they exist):
//   contact.wall_sliding_spring  projected (default) | unprojected (MercuryDPM)
//   vibration.mode               together (default)  | breathing
//   contact.rolling_stiffness_ratio at 2/5 (MercuryDPM's rolling self-test) and 2/7
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <vector>

#include "engine/contact_law.h"
#include "engine/contact_params.h"
#include "engine/filling.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDeg = 180.0 / kPi;

// ---------------------------------------------------------------------------
// contact.wall_sliding_spring: the contact law alone.
//
// A loaded contact whose normal turns by theta in the y-z plane over N steps
// with no relative motion (v_rel = 0, w_rel = 0). n(phi) = (0, -sin phi, cos phi),
// e(phi) = (0, cos phi, sin phi); the spring starts as xi_0 = s0 e(0).
//   projected:   each step removes the normal part, so xi_N = s0 cos^N(theta/N) e(theta)
//                (xi . n = 0, F . e = -k_t s0 cos^N(theta/N), F . n = F_n);
//   unprojected: xi stays xi_0, so xi . n(theta) = -s0 sin theta and the spring adds
//                k_t s0 sin theta along n: F . n = F_n + k_t s0 sin theta,
//                F . e(theta) = -k_t s0 cos theta.
template <bool kProject>
ContactForces TurnLoadedContact(const ContactCoefficients& c, double theta, int steps, double delta,
                                double s0, Vec3* spring) {
  *spring = {0, s0, 0};
  Vec3 rolling{};
  ContactForces f;
  for (int k = 1; k <= steps; ++k) {
    const double phi = theta * k / steps;
    const Vec3 n{0, -std::sin(phi), std::cos(phi)};
    f = EvaluateContact<true, false, false, kProject>(c, 1e-5, n, delta, Vec3{}, Vec3{}, 5e-4, 0.0,
                                                      spring, &rolling);
  }
  return f;
}

TEST(WallSlidingSpringTest, ContactLawProjectedVersusUnprojectedClosedForm) {
  ContactCoefficients c = DeriveContactParams(PaperScene()).wall;
  c.mu_s = 10;  // no Coulomb slip: the spring is only carried
  const double theta = 30.0 / kDeg, delta = 1e-6, s0 = 1e-7;
  const int steps = 1000;
  const Vec3 n{0, -std::sin(theta), std::cos(theta)}, e{0, std::cos(theta), std::sin(theta)};
  const double f_n = c.k_n * delta;
  const double tol = 1e-12 * c.k_t * s0;

  Vec3 xi;
  ContactForces p = TurnLoadedContact<true>(c, theta, steps, delta, s0, &xi);
  const double shrink = std::pow(std::cos(theta / steps), steps);
  EXPECT_NEAR(Dot(xi, n), 0.0, 1e-12 * s0);
  EXPECT_NEAR(Dot(xi, e), s0 * shrink, 1e-12 * s0);
  EXPECT_NEAR(Dot(p.force, n), f_n, tol + 1e-12 * f_n);
  EXPECT_NEAR(Dot(p.force, e), -c.k_t * s0 * shrink, tol);

  ContactForces u = TurnLoadedContact<false>(c, theta, steps, delta, s0, &xi);
  EXPECT_EQ(xi.y, s0);  // untouched: xi += 0 each step
  EXPECT_EQ(xi.z, 0.0);
  EXPECT_NEAR(Dot(xi, n), -s0 * std::sin(theta), 1e-12 * s0);
  EXPECT_NEAR(Dot(u.force, n), f_n + c.k_t * s0 * std::sin(theta), tol + 1e-12 * f_n);
  EXPECT_NEAR(Dot(u.force, e), -c.k_t * s0 * std::cos(theta), tol);
  // The torque sees only the tangential part of the spring force: -lever n x F.
  EXPECT_NEAR(u.torque_p.x, -5e-4 * Cross(n, u.force).x, 1e-12 * 5e-4 * c.k_t * s0);
}

// ---------------------------------------------------------------------------
// contact.wall_sliding_spring in a Simulation: one grain carried up the cylinder.
//
// A grain co-rotating with the cylinder (gravity -z, drum at 1 rpm, wall sliding
// friction mu = 0.4, wall rolling friction 1 so that it cannot roll) is carried up
// until friction gives way at angle theta_s from the bottom. Quasi-statically the
// sliding spring's tangential part must hold m g sin(theta) up the slope:
// xi . e = -(m g/k_t) sin theta.
//   projected:   xi stays tangent, F_n = m g cos theta; slip at tan(theta_s) = mu,
//                theta_s = 21.801 deg.
//   unprojected: dxi/dtheta has no n part (xi += v_t dt) while n turns (dn/dtheta
//                = -e, de/dtheta = n), so xi . n = b with db/dtheta = -(xi . e):
//                b = (m g/k_t)(1 - cos theta). The spring then pulls the grain into
//                the wall with m g (1 - cos theta), the normal spring carries
//                F_n = m g cos theta + m g (1 - cos theta) = m g, and the trial force
//                has |F_t| = m g sqrt(sin^2 + (1 - cos)^2) = 2 m g sin(theta/2):
//                slip at 2 sin(theta_s/2) = mu, theta_s = 23.074 deg. MercuryDPM's
//                wall spring carries a loaded grain higher, it does not lose grip.
// Centrifugal terms (Omega^2 R/g = 3e-5) and the elastic lag are negligible; slip is
// detected when the grain's speed relative to the co-rotating wall exceeds 1% of
// the wall speed, about 0.04 deg after the onset at 1 rpm. Tolerance 0.12 deg
// (the two closed forms are 1.27 deg apart).
double SlipAngleDegrees(WallSlidingSpring option) {
  Scene s = testing::EmptyLab();
  s.gravity = {0, 0, -9.81};
  s.sliding_friction_wall = 0.4;
  s.rolling_friction_wall = 1.0;
  s.omega = 2 * kPi * 1.0 / 60.0;
  s.wall_sliding_spring = option;
  const double r = s.ParticleRadius(), R = 0.5 * s.drum_diameter, m = s.ParticleMass();
  const double k = DeriveContactParams(s).wall.k_n;
  const double rho = R - r + m * 9.81 / k;
  Simulation sim(s);
  // Start co-rotating at the bottom: v = Omega x p, w = Omega x_hat.
  sim.SetState({{{0, 0, -rho}, {0, s.omega * rho, 0}, {s.omega, 0, 0}}});
  const double wall_speed = s.omega * rho;
  const int max_steps = static_cast<int>(40.0 / 360.0 * 60.0 / s.dt);  // 40 deg of drum
  for (int n = 0; n < max_steps; ++n) {
    EXPECT_TRUE(sim.Step().ok());
    const ParticleState p = sim.State()[0];
    const Vec3 rigid{0, -s.omega * p.position.z, s.omega * p.position.y};
    if (sim.time() > 0.1 && Norm(p.velocity - rigid) > 0.01 * wall_speed) {
      return std::atan2(p.position.y, -p.position.z) * kDeg;
    }
  }
  ADD_FAILURE() << "no slip within 40 degrees";
  return 0;
}

TEST(WallSlidingSpringTest, GrainCarriedUpTheCylinderSlipsAtTheClosedFormAngle) {
  const double mu = 0.4;
  const double projected = SlipAngleDegrees(WallSlidingSpring::kProjected);
  const double unprojected = SlipAngleDegrees(WallSlidingSpring::kUnprojected);
  std::printf(
      "slip angle: projected %.4f deg (closed form %.4f), unprojected %.4f deg (closed form "
      "%.4f)\n",
      projected, std::atan(mu) * kDeg, unprojected, 2 * std::asin(0.5 * mu) * kDeg);
  EXPECT_NEAR(projected, std::atan(mu) * kDeg, 0.12);
  EXPECT_NEAR(unprojected, 2 * std::asin(0.5 * mu) * kDeg, 0.12);
}

// The option does not touch the caps (their normal never turns): a grain resting
// on a rotating, vibrating cap follows the same trajectory bit for bit.
TEST(WallSlidingSpringTest, CapContactsAreIdenticalUnderBothOptions) {
  auto run = [](WallSlidingSpring option) {
    Scene s = testing::EmptyLab();
    s.gravity = {-9.81, 0, 0};
    s.sliding_friction_wall = 0.4;
    s.omega = 2 * kPi * 5.0 / 60.0;
    s.vibration_amplitude = 1e-6;
    s.wall_sliding_spring = option;
    const double r = s.ParticleRadius(), m = s.ParticleMass(), k = DeriveContactParams(s).wall.k_n;
    Simulation sim(s);
    sim.SetState({{{-0.5 * s.drum_length + r - m * 9.81 / k, 0.01, 0}, {}, {}}});
    for (int n = 0; n < 20000; ++n) EXPECT_TRUE(sim.Step().ok());
    return sim.State()[0];
  };
  const ParticleState a = run(WallSlidingSpring::kProjected),
                      b = run(WallSlidingSpring::kUnprojected);
  EXPECT_EQ(a.position.x, b.position.x);
  EXPECT_EQ(a.position.y, b.position.y);
  EXPECT_EQ(a.velocity.z, b.velocity.z);
  EXPECT_EQ(a.angular_velocity.x, b.angular_velocity.x);
  EXPECT_GT(std::abs(a.velocity.z), 1e-4);  // the cap did drag it round (the test can fail)
}

TEST(WallSlidingSpringTest, OnlyTheNonDefaultChangesTheBedCacheKey) {
  Scene s = PaperScene();
  const std::string key = BedCacheKey(s);
  s.vibration_mode = VibrationMode::kBreathing;  // settling does not vibrate
  EXPECT_EQ(BedCacheKey(s), key);
  s.wall_sliding_spring = WallSlidingSpring::kUnprojected;  // settling uses the wall springs
  EXPECT_NE(BedCacheKey(s), key);
}

// ---------------------------------------------------------------------------
// vibration.mode: a grain resting on each wall under gravity into that wall.
//
// Base excitation of a damped oscillator (contact frequency w_n = sqrt(k/m_eff),
// damping ratio zeta) at w: the grain's displacement has amplitude T A, T =
// sqrt(1 + (2 zeta q)^2) / sqrt((1 - q^2)^2 + (2 zeta q)^2), q = w/w_n, and lags by
// atan(2 zeta q^3 / (1 - q^2 + (2 zeta q)^2)) (4e-4 rad here). Its projection on
// sin(w t) over whole periods is therefore +-T A: + when the wall moves by +A sin,
// - when by -A sin. On the cylinder, friction drags the contact point: with rolling
// free the contact coordinate is the same oscillator (k_t = 2/7 k_n on the
// tangential effective mass 2/7 m) and the centre moves 2/7 of it, (2/7) T A; with
// the cylinder axially still (breathing) nothing moves the grain along x at all.
struct AxialResponse {
  double sin_part;       // m: (2/T) int (x - mean) sin(w t) dt over whole periods
  double cos_part;       // m
  double max_excursion;  // m: max |x - x_0|
};

AxialResponse RestingGrain(VibrationMode mode, Vec3 gravity, Vec3 start) {
  Scene s = testing::EmptyLab();
  s.gravity = gravity;
  s.sliding_friction_wall = 0.4;
  s.vibration_amplitude = 1e-6;
  s.vibration_frequency = 120;
  s.vibration_mode = mode;
  Simulation sim(s);
  sim.SetState({{start, {}, {}}});
  const double w = 2 * kPi * s.vibration_frequency;
  for (int n = 0; n < 5000; ++n)
    EXPECT_TRUE(sim.Step().ok());  // 50 ms: the transient decays on t_c
  const int steps = static_cast<int>(std::lround(20 / s.vibration_frequency / s.dt));
  std::vector<double> x, t;
  double mean = 0, excursion = 0;
  for (int n = 0; n < steps; ++n) {
    EXPECT_TRUE(sim.Step().ok());
    x.push_back(sim.State()[0].position.x);
    t.push_back(sim.time());
    mean += x.back() / steps;
    excursion = std::max(excursion, std::abs(x.back() - start.x));
  }
  AxialResponse out{0, 0, excursion};
  for (int n = 0; n < steps; ++n) {
    out.sin_part += 2.0 / steps * (x[n] - mean) * std::sin(w * t[n]);
    out.cos_part += 2.0 / steps * (x[n] - mean) * std::cos(w * t[n]);
  }
  return out;
}

double Transmissibility(double k, double eta, double m_eff, double w) {
  const double wn = std::sqrt(k / m_eff), zeta = eta / (2 * std::sqrt(k * m_eff)), q = w / wn;
  const double two_zq = 2 * zeta * q;
  return std::sqrt(1 + two_zq * two_zq) / std::sqrt((1 - q * q) * (1 - q * q) + two_zq * two_zq);
}

TEST(VibrationModeTest, EachWallMovesWithItsSignAndTheCylinderStillWhenBreathing) {
  Scene s = testing::EmptyLab();
  const double r = s.ParticleRadius(), m = s.ParticleMass(), half_l = 0.5 * s.drum_length;
  const double R = 0.5 * s.drum_diameter, A = 1e-6;
  const ContactCoefficients c = DeriveContactParams(s).wall;
  const double sag = m * 9.81 / c.k_n;
  const double T = Transmissibility(c.k_n, c.eta_n, m, 2 * kPi * 120);
  ASSERT_GT(T, 1.01);  // 1.0144: the contact's own response is resolved
  const Vec3 on_left{-half_l + r - sag, 0, 0}, on_right{half_l - r + sag, 0, 0},
      on_bottom{0, 0, -(R - r + sag)};
  const Vec3 g_left{-9.81, 0, 0}, g_right{9.81, 0, 0}, g_down{0, 0, -9.81};
  for (VibrationMode mode : {VibrationMode::kTogether, VibrationMode::kBreathing}) {
    const bool breathing = mode == VibrationMode::kBreathing;
    SCOPED_TRACE(breathing ? "breathing" : "together");
    const AxialResponse left = RestingGrain(mode, g_left, on_left);
    EXPECT_NEAR(left.sin_part, T * A, 0.005 * A);
    EXPECT_NEAR(left.cos_part, 0, 0.005 * A);
    const AxialResponse right = RestingGrain(mode, g_right, on_right);
    EXPECT_NEAR(right.sin_part, (breathing ? -1 : 1) * T * A, 0.005 * A);
    EXPECT_NEAR(right.cos_part, 0, 0.005 * A);
    const AxialResponse bottom = RestingGrain(mode, g_down, on_bottom);
    std::printf(
        "%s: left %.5f A, right %.5f A (T = %.5f), cylinder %.5f A (max excursion %.3g A)\n",
        breathing ? "breathing" : "together", left.sin_part / A, right.sin_part / A, T,
        bottom.sin_part / A, bottom.max_excursion / A);
    if (breathing) {
      EXPECT_EQ(bottom.max_excursion, 0.0);  // no axial force on it at all
    } else {
      const double Tt = Transmissibility(c.k_t, c.eta_t, (2.0 / 7.0) * m, 2 * kPi * 120);
      EXPECT_NEAR(bottom.sin_part, (2.0 / 7.0) * Tt * A, 0.01 * (2.0 / 7.0) * A);
    }
  }
}

// At A = 0 no wall moves in either mode: a rotating bed's trajectory is the same bit
// for bit (so "breathing" at A = 0 is the default run, and need not be re-run).
TEST(VibrationModeTest, BreathingAtZeroAmplitudeIsTheDefaultBitForBit) {
  auto run = [](VibrationMode mode) {
    Scene s = testing::EmptyLab();
    s.gravity = {0, 0, -9.81};
    s.sliding_friction_wall = 0.4;
    s.rolling_friction_wall = 0.01;
    s.omega = 2 * kPi * 3.5 / 60.0;
    s.vibration_mode = mode;
    const double r = s.ParticleRadius(), R = 0.5 * s.drum_diameter, half_l = 0.5 * s.drum_length;
    Simulation sim(s);
    // Three grains: on the cylinder, against each cap.
    sim.SetState({{{0, 0, -(R - r)}, {}, {}},
                  {{-half_l + r, 0, -(R - 3 * r)}, {-1e-3, 0, 0}, {}},
                  {{half_l - r, 0, -(R - 5 * r)}, {1e-3, 0, 0}, {}}});
    for (int n = 0; n < 20000; ++n) EXPECT_TRUE(sim.Step().ok());
    return sim.State();
  };
  const std::vector<ParticleState> a = run(VibrationMode::kTogether),
                                   b = run(VibrationMode::kBreathing);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(std::memcmp(&a[i], &b[i], sizeof(ParticleState)), 0) << "grain " << i;
  }
}

// Breathing keeps a grain between the caps: a caps' position test at the extremes
// (the drum is shortest at sin = 1) through the escape check.
TEST(VibrationModeTest, BreathingCapsPositions) {
  Scene s = testing::EmptyLab();
  s.vibration_amplitude = 1e-6;
  s.vibration_mode = VibrationMode::kBreathing;
  const DrumWalls w = DrumWalls::FromScene(s);
  const double quarter = 0.25 / s.vibration_frequency;  // sin = 1
  const double xw = w.AxialOffset(quarter);
  EXPECT_NEAR(xw, 1e-6, 1e-15);
  EXPECT_NEAR(w.LeftCapX(xw), -0.5 * s.drum_length + 1e-6, 1e-15);
  EXPECT_NEAR(w.RightCapX(xw), 0.5 * s.drum_length - 1e-6, 1e-15);
  // A centre 0.5 um inside the rest position of the right cap is beyond it now.
  EXPECT_TRUE(w.Escaped({0.5 * s.drum_length - 0.5e-6, 0, 0}, quarter));
  EXPECT_FALSE(w.Escaped({0.5 * s.drum_length - 1.5e-6, 0, 0}, quarter));
  s.vibration_mode = VibrationMode::kTogether;
  EXPECT_FALSE(DrumWalls::FromScene(s).Escaped({0.5 * s.drum_length - 0.5e-6, 0, 0}, quarter));
}

// ---------------------------------------------------------------------------
// contact.rolling_stiffness_ratio: the rolling oscillator of a grain on a cap.
//
// A grain resting on the left cap (gravity -x, no sliding friction, rolling
// friction high enough never to slip) spun about y: v_r = a w x n, the torque
// a n x F_r is -k_r a^2 phi - eta_r a^2 dphi/dt with a = d, on the inertia
// I = (2/5) m r^2 = m a^2/10. So w_y rings with w_0 = sqrt(10 ratio k_n/m) and
// zeta = sqrt(10 ratio) zeta_n: its zero crossings are pi/w_d apart,
// w_d = w_0 sqrt(1 - zeta^2), and successive extrema shrink by
// exp(-pi zeta/sqrt(1 - zeta^2)). At 2/5 (MercuryDPM's rolling self-test)
// w_0 = 2 sqrt(k_n/m) exactly; at 2/7, sqrt(20/7) sqrt(k_n/m).
struct Ringing {
  double half_period;  // s, mean spacing of the first four zero crossings of w_y
  double decay;        // |second extremum| / |first|
};

Ringing RollingRing(double ratio) {
  Scene s = testing::EmptyLab();
  s.gravity = {-9.81, 0, 0};
  s.rolling_friction_wall = 10;
  s.rolling_stiffness_ratio = ratio;
  s.dt = 1e-7;  // w_0 dt = 1.3e-3: the Verlet period error (w_0 dt)^2/24 is 1e-7
  const double r = s.ParticleRadius(), m = s.ParticleMass();
  const double k = DeriveContactParams(s).wall.k_n;
  Simulation sim(s);
  sim.SetState({{{-0.5 * s.drum_length + r - m * 9.81 / k, 0, 0}, {}, {0, 1.0, 0}}});
  std::vector<double> crossings, extrema;
  double prev = 1.0, peak = 0;
  for (int n = 0; n < 200000 && crossings.size() < 5; ++n) {
    EXPECT_TRUE(sim.Step().ok());
    const double wy = sim.State()[0].angular_velocity.y;
    if (std::abs(wy) > std::abs(peak)) peak = wy;
    if ((prev > 0) != (wy > 0)) {
      crossings.push_back(sim.time() - s.dt * wy / (wy - prev));  // linear interpolation
      extrema.push_back(peak);
      peak = 0;
    }
    prev = wy;
  }
  EXPECT_EQ(crossings.size(), 5u);
  if (crossings.size() < 5) return {0, 0};
  // extrema[1], extrema[2]: the first two whole half-waves after the start.
  return {(crossings[4] - crossings[0]) / 4, std::abs(extrema[2] / extrema[1])};
}

TEST(RollingStiffnessTest, RollingOscillatorAtTwoFifthsAndTwoSevenths) {
  const Scene s = testing::EmptyLab();
  const ContactCoefficients c = DeriveContactParams(s).wall;
  const double m = s.ParticleMass();
  const double zeta_n = c.eta_n / (2 * std::sqrt(c.k_n * m));
  for (double ratio : {2.0 / 5.0, 2.0 / 7.0}) {
    SCOPED_TRACE(ratio);
    const double w0 = std::sqrt(10 * ratio * c.k_n / m), zeta = std::sqrt(10 * ratio) * zeta_n;
    const double wd = w0 * std::sqrt(1 - zeta * zeta);
    const Ringing ring = RollingRing(ratio);
    std::printf(
        "rolling ratio %.4f: half period %.6g s (closed form %.6g), decay %.4f (closed form "
        "%.4f)\n",
        ratio, ring.half_period, kPi / wd, ring.decay,
        std::exp(-kPi * zeta / std::sqrt(1 - zeta * zeta)));
    EXPECT_NEAR(ring.half_period, kPi / wd, 2e-3 * kPi / wd);
    EXPECT_NEAR(ring.decay, std::exp(-kPi * zeta / std::sqrt(1 - zeta * zeta)), 0.01);
  }
  // 2/5 on a wall: the rolling frequency is exactly twice the normal one.
  EXPECT_NEAR(std::sqrt(10 * 0.4 * c.k_n / m), 2 * std::sqrt(c.k_n / m),
              1e-9 * std::sqrt(c.k_n / m));
}

}  // namespace
}  // namespace drum::engine
