#include "engine/vibration_probe.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <numbers>

#include "engine/simulation.h"

namespace drum::engine {

StatusOr<VibrationResponse> MeasureVibrationResponse(const Scene& scene,
                                                     const std::vector<ParticleState>& bed,
                                                     const std::atomic<bool>* cancel) {
  if (static_cast<int64_t>(bed.size()) != scene.ParticleCount()) {
    return Status::InvalidArgument("vibration probe: the bed has " + std::to_string(bed.size()) +
                                   " particles, the scene " +
                                   std::to_string(scene.ParticleCount()));
  }
  const auto start = std::chrono::steady_clock::now();
  Scene resting = scene;
  resting.omega = 0;
  Simulation sim(resting);
  sim.SetState(bed);

  VibrationResponse r;
  r.frequency = scene.vibration_frequency;
  r.amplitude = scene.vibration_amplitude;
  r.wall_speed = 2 * std::numbers::pi * r.frequency * r.amplitude;
  const double mass = scene.ParticleMass() * static_cast<double>(scene.ParticleCount());
  r.rigid_following = 0.25 * mass * r.wall_speed * r.wall_speed;
  const int64_t transient_steps = std::llround(scene.vibration_floor_transient / scene.dt);
  const int64_t measure_steps =
      std::max<int64_t>(1, std::llround(scene.vibration_floor_time / scene.dt));
  // A bed that gains more than this is not a bed under a micrometre vibration.
  const Energies initial = sim.ComputeEnergies();
  const double limit =
      scene.max_energy_factor *
      (mass * (Norm(scene.gravity) * scene.drum_diameter + r.wall_speed * r.wall_speed) +
       initial.kinetic_translational + initial.kinetic_rotational);
  double sum = 0;
  for (int64_t step = 1; step <= transient_steps + measure_steps; ++step) {
    DRUM_RETURN_IF_ERROR(sim.Step());
    if (cancel && cancel->load(std::memory_order_acquire)) {
      return Status::Cancelled("cancelled during the vibration floor probe");
    }
    const Energies e = sim.ComputeEnergies();
    const double excess = e.kinetic_translational - e.kinetic_rigid;
    if (!std::isfinite(excess) || e.kinetic_translational > limit) {
      return Status::Diverged(
          "the vibration floor probe's bed blew up at t = " + FormatNumber(sim.time()) +
          " s (kinetic energy " + FormatNumber(e.kinetic_translational) + " J)");
    }
    if (step > transient_steps) sum += excess;
  }
  r.steps = transient_steps + measure_steps;
  r.mean_excess = sum / static_cast<double>(measure_steps);
  r.ratio = r.rigid_following > 0 ? r.mean_excess / r.rigid_following
                                  : std::numeric_limits<double>::quiet_NaN();
  r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

}  // namespace drum::engine
