#include "engine/contact_params.h"

#include <cmath>
#include <limits>
#include <numbers>

namespace drum::engine {

void CalibrateNormal(double m_eff, double collision_time, double restitution, double* k_n,
                     double* eta_n) {
  const double ln_e = std::log(restitution);
  const double pi2 = std::numbers::pi * std::numbers::pi;
  *k_n = m_eff * (pi2 + ln_e * ln_e) / (collision_time * collision_time);
  *eta_n = -2.0 * m_eff * ln_e / collision_time;
}

double OscillatorCriticalDt(double k, double c, double m) {
  if (k <= 0 || m <= 0) return std::numeric_limits<double>::infinity();
  const double omega0 = std::sqrt(k / m);
  const double zeta = c / (2.0 * std::sqrt(k * m));
  return 2.0 * (std::sqrt(1.0 + zeta * zeta) - zeta) / omega0;
}

namespace {

ContactCoefficients MakeCoefficients(const Scene& s, double m_eff_calibration, double mu_s,
                                     double mu_r, double rolling_arm) {
  ContactCoefficients c;
  c.m_eff = m_eff_calibration;
  CalibrateNormal(m_eff_calibration, s.collision_time, s.restitution, &c.k_n, &c.eta_n);
  c.k_t = s.tangential_stiffness_ratio * c.k_n;
  c.eta_t = s.tangential_stiffness_ratio * c.eta_n;
  c.k_r = s.rolling_stiffness_ratio * c.k_n;
  c.eta_r = s.rolling_stiffness_ratio * c.eta_n;
  c.mu_s = mu_s;
  c.mu_r = mu_r;
  c.rolling_arm = rolling_arm;
  return c;
}

}  // namespace

ContactParams DeriveContactParams(const Scene& s) {
  const double m = s.ParticleMass();
  const double r = s.ParticleRadius();
  const double inertia = s.ParticleInertia();
  ContactParams p;
  // Equal spheres: r_eff = r/2, a = 2 r_eff = r. Walls are flat: r_eff = r, a = d.
  p.pair =
      MakeCoefficients(s, 0.5 * m, s.sliding_friction_particle, s.rolling_friction_particle, r);
  const double wall_m_eff = s.wall_calibration == WallCalibration::kPerContact ? m : 0.5 * m;
  p.wall =
      MakeCoefficients(s, wall_m_eff, s.sliding_friction_wall, s.rolling_friction_wall, 2.0 * r);

  // Stability: each spring as a 1-DOF oscillator with the mass it really moves.
  p.dt_two_body = std::numeric_limits<double>::infinity();
  auto consider = [&](double dt, const char* mode) {
    if (dt < p.dt_two_body) {
      p.dt_two_body = dt;
      p.limiting_mode = mode;
    }
  };
  consider(OscillatorCriticalDt(p.pair.k_n, p.pair.eta_n, 0.5 * m), "particle-particle normal");
  consider(OscillatorCriticalDt(p.wall.k_n, p.wall.eta_n, m), "particle-wall normal");
  // Sliding: the contact point's tangential effective mass is 2/7 of m_eff.
  if (s.sliding_friction_particle > 0) {
    consider(OscillatorCriticalDt(p.pair.k_t, p.pair.eta_t, (2.0 / 7.0) * 0.5 * m),
             "particle-particle sliding");
  }
  if (s.sliding_friction_wall > 0) {
    consider(OscillatorCriticalDt(p.wall.k_t, p.wall.eta_t, (2.0 / 7.0) * m),
             "particle-wall sliding");
  }
  // Rolling: torque a n x F_r on inertia I; the relative rotation of two
  // spheres has inertia I/2. Angular stiffness k_r a^2, damping eta_r a^2.
  if (s.rolling_friction_particle > 0) {
    const double a = p.pair.rolling_arm;
    consider(OscillatorCriticalDt(p.pair.k_r * a * a, p.pair.eta_r * a * a, 0.5 * inertia),
             "particle-particle rolling");
  }
  if (s.rolling_friction_wall > 0) {
    const double a = p.wall.rolling_arm;
    consider(OscillatorCriticalDt(p.wall.k_r * a * a, p.wall.eta_r * a * a, inertia),
             "particle-wall rolling");
  }
  p.dt_critical = p.dt_two_body / std::sqrt(kMaxContacts);
  return p;
}

}  // namespace drum::engine
