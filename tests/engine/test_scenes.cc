#include "tests/engine/test_scenes.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace drum::engine::testing {

Scene SmallDrum() {
  Scene s;
  s.particle_count = 300;
  s.drum_diameter = 20e-3;
  s.drum_length = 5e-3;
  s.omega = 2 * std::numbers::pi * 2.0 / 60.0;
  s.vibration_amplitude = 0;
  s.duration = 0.3;
  s.sample_interval = 0.01;
  s.settle_kinetic_per_particle = 1e-5;
  return s;
}

Scene EmptyLab() {
  Scene s;
  s.gravity = {0, 0, 0};
  s.omega = 0;
  s.vibration_amplitude = 0;
  s.sliding_friction_particle = s.sliding_friction_wall = 0;
  s.rolling_friction_particle = s.rolling_friction_wall = 0;
  s.duration = 0.01;
  return s;
}

Scene CapFloor(double amplitude) {
  Scene s = EmptyLab();
  s.gravity = {-9.81, 0, 0};
  s.sliding_friction_wall = 0.4;
  s.vibration_amplitude = amplitude;
  s.vibration_frequency = 120;
  return s;
}

Collision FollowCollision(Simulation* sim, int partner, Vec3 normal, const OverlapFn& overlap,
                          int max_steps) {
  Collision c;
  auto normal_speed = [&](const std::vector<ParticleState>& st) {
    Vec3 v = st[0].velocity;
    if (partner >= 0) v -= st[partner].velocity;
    return Dot(v, normal);
  };
  const double approach = normal_speed(sim->State());
  bool touched = false;
  int steps_in_contact = 0;
  for (int step = 0; step < max_steps; ++step) {
    if (!sim->Step().ok()) break;
    auto st = sim->State();
    if (overlap(st) > 0) {
      touched = true;
      ++steps_in_contact;
    } else if (touched) {
      c.completed = true;
      c.restitution = -normal_speed(st) / approach;
      c.velocity_after = st[0].velocity;
      c.angular_velocity_after = st[0].angular_velocity;
      break;
    }
  }
  c.duration = steps_in_contact * sim->time() / std::max<int64_t>(1, sim->step_count());
  return c;
}

double OnStepDashpotLagBias(double e, double dt_over_tc) {
  return std::log(e) * (1 - e * e) / (2 * e) * dt_over_tc;
}

ReferenceContact VerletContactReference(double k, double eta, double m_eff, double speed,
                                        double gap, double dt, bool clipped) {
  double closing = speed, overlap = -gap, force = 0;  // force: repulsive normal force (N)
  bool touched = false;
  int steps_in_contact = 0;
  for (int step = 0; step < 10000000; ++step) {
    closing -= force / m_eff * 0.5 * dt;
    overlap += closing * dt;
    force = overlap > 0 ? k * overlap + eta * closing : 0;
    if (clipped) force = std::max(force, 0.0);
    closing -= force / m_eff * 0.5 * dt;
    if (overlap > 0) {
      touched = true;
      ++steps_in_contact;
    } else if (touched) {
      return {-closing / speed, steps_in_contact * dt};
    }
  }
  return {0, 0};
}

ClosedForm SpringDashpot(double k, double eta, double m, bool clipped) {
  // delta(t) = (v0/wd) e^{-g t} sin(wd t), g = eta/(2m), wd = sqrt(k/m - g^2), v0 = 1.
  const double g = eta / (2 * m), wd = std::sqrt(k / m - g * g);
  auto delta = [&](double t) { return std::exp(-g * t) * std::sin(wd * t) / wd; };
  auto rate = [&](double t) {
    return std::exp(-g * t) * (std::cos(wd * t) - g / wd * std::sin(wd * t));
  };
  if (!clipped) {
    const double tc = std::numbers::pi / wd;
    return {tc, -rate(tc)};
  }
  // Clipped: F = k delta + eta rate reaches zero before delta does; the
  // particles then separate at that speed. Bisection on (pi/(2wd), pi/wd).
  auto force = [&](double t) { return k * delta(t) + eta * rate(t); };
  double lo = 0.5 * std::numbers::pi / wd, hi = std::numbers::pi / wd;
  for (int i = 0; i < 200; ++i) {
    double mid = 0.5 * (lo + hi);
    (force(mid) > 0 ? lo : hi) = mid;
  }
  const double t_release = lo;
  const double speed = -rate(t_release);
  // Free flight until the overlap closes.
  const double t_end = t_release + delta(t_release) / speed;
  return {t_end, speed};
}

}  // namespace drum::engine::testing
