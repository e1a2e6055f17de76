// ContactParams: the linear spring-dashpot coefficients derived from a Scene
// (docs/science.md section 2) and the explicit integrator's stability limit (s.3).
#ifndef DRUM_ENGINE_CONTACT_PARAMS_H_
#define DRUM_ENGINE_CONTACT_PARAMS_H_

#include <string>

#include "engine/scene.h"

namespace drum::engine {

// Coefficients of one kind of contact (particle-particle or particle-wall).
struct ContactCoefficients {
  double m_eff = 0;        // kg, effective mass the calibration assumed
  double k_n = 0;          // N/m
  double eta_n = 0;        // N s/m
  double k_t = 0;          // N/m, Cundall-Strack sliding spring
  double eta_t = 0;        // N s/m
  double k_r = 0;          // N/m, rolling spring
  double eta_r = 0;        // N s/m
  double mu_s = 0;         // sliding friction coefficient
  double mu_r = 0;         // rolling friction coefficient
  double rolling_arm = 0;  // m, a = 2 r_eff (r for equal particles, d on a wall)
};

// Contacts per particle the bed stability limit allows for.
inline constexpr double kMaxContacts = 12.0;

struct ContactParams {
  ContactCoefficients pair;
  ContactCoefficients wall;
  // s: the smallest two-body stability limit over the active spring modes
  // (normal, sliding, rolling; pair and wall), each a damped one-degree-of-
  // freedom oscillator: omega_0 dt < 2 (sqrt(1+zeta^2) - zeta) (docs/science.md section 3).
  double dt_two_body = 0;
  // s: the limit time.dt is checked against: dt_two_body / sqrt(kMaxContacts).
  // A particle in a bed has up to 12 contacts (the kissing number); by
  // Gershgorin's theorem the stiffness matrix's largest eigenvalue is then at
  // most 12 times a single contact's, so every mode of a dense bed is stable
  // below this dt (tests/engine/bed_test.cc checks a bed just under it).
  double dt_critical = 0;
  std::string limiting_mode;  // e.g. "particle-wall rolling"
};

// k_n = m_eff (pi^2 + ln^2 e)/t_c^2, eta_n = -2 m_eff ln e / t_c.
void CalibrateNormal(double m_eff, double collision_time, double restitution, double* k_n,
                     double* eta_n);

ContactParams DeriveContactParams(const Scene& scene);

// The stability limit of one damped oscillator of stiffness k, damping c, mass m.
double OscillatorCriticalDt(double k, double c, double m);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_CONTACT_PARAMS_H_
