// Contact probes: one head-on collision of two free spheres run through the
// engine's own Simulation, measured the way a lab measures restitution
// (rebound over approach speed once the spheres have separated). Used by the
// speed-against-error study (`drumsim bench accuracy`) and by the closed-form
// tests, so both measure the same thing.
//
// The contact phase matters at coarse dt: a contact that starts just before a
// step boundary (phase -> 1) loses most to the dashpot's half-step lag
// (-0.130 dt/t_c at e = 0.7); one that starts just after it gains from the
// discrete start. The phase-averaged error and how it scales with dt:
// docs/validation.md sections 1 and 3. Reentrant; no shared state.
#ifndef DRUM_ENGINE_CONTACT_PROBE_H_
#define DRUM_ENGINE_CONTACT_PROBE_H_

#include "engine/scene.h"

namespace drum::engine {

struct PairImpact {
  bool completed = false;  // false: no separation within the step budget
  double restitution = 0;  // rebound / approach relative speed
  double duration = 0;     // s, steps whose positions overlapped x dt
};

// Two spheres of the scene's particles approach head-on along y at `speed`
// (m/s) each, in the scene's contact law at scene.dt, without gravity,
// rotation, vibration or friction. The contact starts `phase` (fraction of a
// step, in [0, 1)) after a step boundary.
PairImpact MeasureHeadOnPairImpact(const Scene& scene, double speed, double phase);

struct PhaseAveragedRestitution {
  double mean = 0, min = 0, max = 0;  // over the phases (k + 0.5) / phases
  int phases = 0;
};
PhaseAveragedRestitution MeasurePhaseAveragedRestitution(const Scene& scene, double speed,
                                                         int phases);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_CONTACT_PROBE_H_
