// Small hand-built scenes and probes for the engine's closed-form tests.
#ifndef DRUM_TESTS_ENGINE_TEST_SCENES_H_
#define DRUM_TESTS_ENGINE_TEST_SCENES_H_

#include <functional>
#include <vector>

#include "engine/run_scene.h"
#include "engine/scene.h"
#include "engine/simulation.h"

namespace drum::engine::testing {

// A still, gravity-free, vibration-free, frictionless drum of the paper's
// size; the test adds explicit particles.
Scene EmptyLab();

// 300 paper grains in a 20 x 5 mm drum (about 12% fill, like the paper) at
// 2 rpm, without vibration, 0.3 s of rotation: the beds of bed_test.cc.
Scene SmallDrum();

// EmptyLab with gravity along -x (onto the left cap), wall friction 0.4 and the
// walls vibrating along x by `amplitude` (m) at 120 Hz: the scene of a grain
// resting on a vibrating cap (the test places the grain).
Scene CapFloor(double amplitude);

// The overlap (m) of the contact under test, from the current state.
using OverlapFn = std::function<double(const std::vector<ParticleState>&)>;

struct Collision {
  bool completed = false;
  double restitution = 0;       // rebound / approach speed along `normal`
  double duration = 0;          // s: steps whose positions overlapped x dt
  Vec3 velocity_after;          // m/s, particle 0
  Vec3 angular_velocity_after;  // rad/s, particle 0
};

// Steps `sim` through one collision of particle 0 with `partner` (-1: a wall)
// and measures it. `normal` points from the partner to particle 0.
Collision FollowCollision(Simulation* sim, int partner, Vec3 normal, const OverlapFn& overlap,
                          int max_steps = 200000);

// Closed form of the linear spring-dashpot: contact duration and restitution
// of mass m_eff on (k, eta); clipped = F_n clipped at zero (contact ends when
// F_n reaches zero). Solved from the damped oscillator's exact solution.
struct ClosedForm {
  double duration;
  double restitution;
};
ClosedForm SpringDashpot(double k, double eta, double m_eff, bool clipped);

// The velocity-Verlet dashpot lag for a contact that starts on a step
// boundary: the dashpot sees the half-step velocity, lagging v by dt/2, which
// adds eta dt/4 (v_0^2 - v_e^2) of dissipation per contact; to first order
//   e_measured - e = ln(e) (1 - e^2) / (2 e) * dt / t_c  (= -0.130 dt/t_c at e = 0.7).
// Contacts that start later in a step lose less; averaged over uniform phases
// the error is about a third of this (VerletContactReference measures it).
double OnStepDashpotLagBias(double e, double dt_over_tc);

// An independent 1-D model of the engine's scheme for one normal contact:
// mass m_eff closing at `speed` from `gap` (m) on the spring-dashpot (k, eta),
// half kick / drift / force (dashpot on the half-step velocity) / half kick,
// F clipped at zero when `clipped`. Restitution and duration as
// FollowCollision measures them; the engine must agree per contact phase.
struct ReferenceContact {
  double restitution;
  double duration;  // s
};
ReferenceContact VerletContactReference(double k, double eta, double m_eff, double speed,
                                        double gap, double dt, bool clipped);

}  // namespace drum::engine::testing

#endif  // DRUM_TESTS_ENGINE_TEST_SCENES_H_
