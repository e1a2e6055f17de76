// The linear spring-dashpot contact law with Cundall-Strack sliding friction
// and rolling friction (docs/science.md section 2), as one inlined evaluator used by
// both the particle-pair and the particle-wall loops (hoomd's evaluator
// pattern: the template flags remove the terms a scene switches off, so a
// frictionless or rolling-free scene pays nothing for them).
#ifndef DRUM_ENGINE_CONTACT_LAW_H_
#define DRUM_ENGINE_CONTACT_LAW_H_

#include <cmath>

#include "engine/contact_params.h"
#include "engine/vec3.h"

namespace drum::engine {

// Forces of one contact between P and I (I may be a wall), in the law's
// arithmetic type T (double; float in the mixed-precision pair kernel).
template <class T>
struct BasicContactForces {
  BasicVec3<T> force;     // N, on P (I receives -force)
  BasicVec3<T> torque_p;  // N m, on P
  BasicVec3<T> torque_i;  // N m, on I (unused for walls)
};
using ContactForces = BasicContactForces<double>;

// The coefficients of ContactCoefficients the law reads, rounded to float for
// the mixed-precision kernel (numerics.precision = "mixed").
struct ContactCoefficientsF {
  float k_n, eta_n, k_t, eta_t, k_r, eta_r, mu_s, mu_r, rolling_arm;
  explicit ContactCoefficientsF(const ContactCoefficients& c)
      : k_n(static_cast<float>(c.k_n)),
        eta_n(static_cast<float>(c.eta_n)),
        k_t(static_cast<float>(c.k_t)),
        eta_t(static_cast<float>(c.eta_t)),
        k_r(static_cast<float>(c.k_r)),
        eta_r(static_cast<float>(c.eta_r)),
        mu_s(static_cast<float>(c.mu_s)),
        mu_r(static_cast<float>(c.mu_r)),
        rolling_arm(static_cast<float>(c.rolling_arm)) {}
};

// n: unit normal from I to P; delta > 0: overlap (m); v_rel: velocity of P
// relative to I at the contact point (m/s); w_rel = w_P - w_I (rad/s);
// lever_p, lever_i: distances from the centres to the contact point (m).
// spring_t and spring_r are the contact's springs (m), updated in place; with
// kSpringIncrements they receive instead the change of each spring this step
// (new - old), so that a caller keeping the springs in double adds a small
// float increment to them rather than storing a float-rounded spring (the
// mixed-precision kernel: a sticking contact's spring grows by dt v_t per step,
// far below its float rounding).
// kProjectSliding false (walls under contact.wall_sliding_spring = "unprojected"):
// the sliding spring is not put back into the current tangent plane before it is
// incremented, as in MercuryDPM's particle-wall contacts (its
// SlidingFrictionInteraction::computeFrictionForce sets slidingSpringVelocity_ =
// tangentialRelativeVelocity for a wall, xi += dt v_t, with the rotation
// correction only for particle pairs; read in kuwt/MercuryDPM_fork,
// Kernel/Interactions/FrictionForceInteractions/SlidingFrictionInteraction.cc).
// A spring that gains a normal component when n turns then pushes or pulls along
// n through -k_t xi, and |F_t| in the Coulomb test includes that component
// (MercuryDPM does both); the torque -lever n x F_t sees only the tangential part.
template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding = true,
          bool kSpringIncrements = false, class T = double,
          class Coefficients = ContactCoefficients>
inline BasicContactForces<T> EvaluateContact(const Coefficients& c, T dt, BasicVec3<T> n, T delta,
                                             BasicVec3<T> v_rel, BasicVec3<T> w_rel, T lever_p,
                                             T lever_i, BasicVec3<T>* spring_t,
                                             BasicVec3<T>* spring_r) {
  using V = BasicVec3<T>;
  BasicContactForces<T> out;
  const T v_n = Dot(v_rel, n);
  T f_n = c.k_n * delta - c.eta_n * v_n;
  if constexpr (kClip) f_n = f_n > 0 ? f_n : T(0);
  const T f_n_pos = f_n > 0 ? f_n : T(0);  // Coulomb limits use the positive part
  out.force = f_n * n;
  if constexpr (kSliding) {
    const V v_t = v_rel - v_n * n;
    const V xi_old = *spring_t;
    V xi = xi_old, inc{};
    if constexpr (kSpringIncrements) {
      inc = dt * v_t;
      if constexpr (kProjectSliding) inc -= Dot(xi_old, n) * n;
      xi = xi_old + inc;
    } else {
      if constexpr (kProjectSliding)
        xi -= Dot(xi, n) * n;  // keep the spring in the current tangent plane
      xi += dt * v_t;
    }
    V f_t = -c.k_t * xi - c.eta_t * v_t;
    const T limit = c.mu_s * f_n_pos;
    const T f_t2 = Norm2(f_t);
    // Branch-free Coulomb limit and spring reset (the pair loop is vectorised).
    const bool slide = f_t2 > limit * limit;
    const T scale = slide ? limit / std::sqrt(f_t2) : T(1);
    f_t *= scale;
    const V reset = (T(-1) / c.k_t) * (f_t + c.eta_t * v_t);
    if constexpr (kSpringIncrements) {
      const V reset_inc = reset - xi_old;
      *spring_t = {slide ? reset_inc.x : inc.x, slide ? reset_inc.y : inc.y,
                   slide ? reset_inc.z : inc.z};
    } else {
      *spring_t = {slide ? reset.x : xi.x, slide ? reset.y : xi.y, slide ? reset.z : xi.z};
    }
    out.force += f_t;
    const V nxf = Cross(n, f_t);
    out.torque_p = -lever_p * nxf;
    out.torque_i = -lever_i * nxf;
  }
  if constexpr (kRolling) {
    const T a = c.rolling_arm;
    const V v_r = a * Cross(w_rel, n);
    const V xr_old = *spring_r;
    V xr = xr_old, inc{};
    if constexpr (kSpringIncrements) {
      inc = dt * v_r - Dot(xr_old, n) * n;
      xr = xr_old + inc;
    } else {
      xr -= Dot(xr, n) * n;
      xr += dt * v_r;
    }
    V f_r = -c.k_r * xr - c.eta_r * v_r;
    const T limit = c.mu_r * f_n_pos;
    const T f_r2 = Norm2(f_r);
    const bool slide = f_r2 > limit * limit;
    const T scale = slide ? limit / std::sqrt(f_r2) : T(1);
    f_r *= scale;
    const V reset = (T(-1) / c.k_r) * (f_r + c.eta_r * v_r);
    if constexpr (kSpringIncrements) {
      const V reset_inc = reset - xr_old;
      *spring_r = {slide ? reset_inc.x : inc.x, slide ? reset_inc.y : inc.y,
                   slide ? reset_inc.z : inc.z};
    } else {
      *spring_r = {slide ? reset.x : xr.x, slide ? reset.y : xr.y, slide ? reset.z : xr.z};
    }
    const V t = a * Cross(n, f_r);
    out.torque_p += t;
    out.torque_i -= t;
  }
  return out;
}

}  // namespace drum::engine

#endif  // DRUM_ENGINE_CONTACT_LAW_H_
