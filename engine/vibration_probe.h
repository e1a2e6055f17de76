// The vibration probe: how strongly a scene's wall vibration shakes its settled
// bed when the bed does not flow. It gives each run its vibration floor (the
// mean K - K_rigid of the co-rotating bed under the run's forcing, the level a
// re-stuck bed returns to; analysis::AnalyzeRun's strict return test) and the
// frequency-response scan (`drumsim vibration-response`, docs/analysis.md).
//
// The probe runs its own Simulation of a copy of the bed in a resting drum
// (Omega = 0: the bed co-rotates trivially and K_rigid = 0, so no avalanche
// can start from the rotation) with the scene's walls vibrating, for
// analysis.vibration_floor_transient seconds (the walls start at full speed;
// the transient decays in a few periods of the bed's own mode) and then
// analysis.vibration_floor_time seconds over which it averages K (every step).
// The run's own trajectory is untouched: the probe only reads the bed.
//
// Reentrant; each call owns its Simulation.
#ifndef DRUM_ENGINE_VIBRATION_PROBE_H_
#define DRUM_ENGINE_VIBRATION_PROBE_H_

#include <atomic>
#include <cstdint>
#include <vector>

#include "base/status.h"
#include "engine/particle_state.h"
#include "engine/scene.h"

namespace drum::engine {

struct VibrationResponse {
  double frequency = 0;    // Hz, vibration.frequency
  double amplitude = 0;    // m, vibration.amplitude
  double wall_speed = 0;   // m/s, 2 pi f A: the walls' peak axial speed
  double mean_excess = 0;  // J, mean of K_translational - K_rigid over the measuring time
  // J, M (2 pi f A)^2 / 4: the mean kinetic energy of a bed of mass M that
  // follows the walls' axial motion rigidly.
  double rigid_following = 0;
  double ratio = 0;   // mean_excess / rigid_following; NaN when A or f is 0
  int64_t steps = 0;  // steps simulated (transient included)
  double wall_seconds = 0;
};

// Probes `bed` (positions and velocities as the rotating phase would start,
// before any pre-rotation: a level bed) under `scene`'s vibration as described
// above. With scene.vibration_floor_time = 0 the measuring time is one step.
// DIVERGED (with the reason) when the probe's bed blows up, CANCELLED when
// *cancel becomes true (polled every step), INVALID_ARGUMENT for a bed of the
// wrong size.
StatusOr<VibrationResponse> MeasureVibrationResponse(const Scene& scene,
                                                     const std::vector<ParticleState>& bed,
                                                     const std::atomic<bool>* cancel = nullptr);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_VIBRATION_PROBE_H_
