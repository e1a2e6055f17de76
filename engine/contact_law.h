// The linear spring-dashpot contact law with Cundall-Strack sliding friction
// and rolling friction (SCIENCE.md section 2), as one inlined evaluator used by
// both the particle-pair and the particle-wall loops (hoomd's evaluator
// pattern: the template flags remove the terms a scene switches off, so a
// frictionless or rolling-free scene pays nothing for them).
#ifndef DRUM_ENGINE_CONTACT_LAW_H_
#define DRUM_ENGINE_CONTACT_LAW_H_

#include <cmath>

#include "engine/contact_params.h"
#include "engine/vec3.h"

namespace drum::engine {

// Forces of one contact between P and I (I may be a wall).
struct ContactForces {
  Vec3 force;     // N, on P (I receives -force)
  Vec3 torque_p;  // N m, on P
  Vec3 torque_i;  // N m, on I (unused for walls)
};

// n: unit normal from I to P; delta > 0: overlap (m); v_rel: velocity of P
// relative to I at the contact point (m/s); w_rel = w_P - w_I (rad/s);
// lever_p, lever_i: distances from the centres to the contact point (m).
// spring_t and spring_r are the contact's springs (m), updated in place.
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
template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding = true>
inline ContactForces EvaluateContact(const ContactCoefficients& c, double dt, Vec3 n, double delta,
                                     Vec3 v_rel, Vec3 w_rel, double lever_p, double lever_i,
                                     Vec3* spring_t, Vec3* spring_r) {
  ContactForces out;
  const double v_n = Dot(v_rel, n);
  double f_n = c.k_n * delta - c.eta_n * v_n;
  if constexpr (kClip) f_n = f_n > 0 ? f_n : 0;
  const double f_n_pos = f_n > 0 ? f_n : 0;  // Coulomb limits use the positive part
  out.force = f_n * n;
  if constexpr (kSliding) {
    const Vec3 v_t = v_rel - v_n * n;
    Vec3 xi = *spring_t;
    if constexpr (kProjectSliding)
      xi -= Dot(xi, n) * n;  // keep the spring in the current tangent plane
    xi += dt * v_t;
    Vec3 f_t = -c.k_t * xi - c.eta_t * v_t;
    const double limit = c.mu_s * f_n_pos;
    const double f_t2 = Norm2(f_t);
    // Branch-free Coulomb limit and spring reset (the pair loop is vectorised).
    const bool slide = f_t2 > limit * limit;
    const double scale = slide ? limit / std::sqrt(f_t2) : 1.0;
    f_t *= scale;
    const Vec3 reset = (-1.0 / c.k_t) * (f_t + c.eta_t * v_t);
    xi = {slide ? reset.x : xi.x, slide ? reset.y : xi.y, slide ? reset.z : xi.z};
    *spring_t = xi;
    out.force += f_t;
    const Vec3 nxf = Cross(n, f_t);
    out.torque_p = -lever_p * nxf;
    out.torque_i = -lever_i * nxf;
  }
  if constexpr (kRolling) {
    const double a = c.rolling_arm;
    const Vec3 v_r = a * Cross(w_rel, n);
    Vec3 xr = *spring_r;
    xr -= Dot(xr, n) * n;
    xr += dt * v_r;
    Vec3 f_r = -c.k_r * xr - c.eta_r * v_r;
    const double limit = c.mu_r * f_n_pos;
    const double f_r2 = Norm2(f_r);
    const bool slide = f_r2 > limit * limit;
    const double scale = slide ? limit / std::sqrt(f_r2) : 1.0;
    f_r *= scale;
    const Vec3 reset = (-1.0 / c.k_r) * (f_r + c.eta_r * v_r);
    xr = {slide ? reset.x : xr.x, slide ? reset.y : xr.y, slide ? reset.z : xr.z};
    *spring_r = xr;
    const Vec3 t = a * Cross(n, f_r);
    out.torque_p += t;
    out.torque_i -= t;
  }
  return out;
}

}  // namespace drum::engine

#endif  // DRUM_ENGINE_CONTACT_LAW_H_
