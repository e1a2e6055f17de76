// Filling: the initial bed of a run. Seeded random insertion without
// overlaps, settling under gravity in a still drum, and the cache of settled
// beds (runs that share a filling settle once).
#ifndef DRUM_ENGINE_FILLING_H_
#define DRUM_ENGINE_FILLING_H_

#include <string>
#include <vector>

#include "base/status.h"
#include "engine/particle_state.h"
#include "engine/scene.h"

namespace drum::engine {

struct RunOptions;    // engine/run_scene.h
struct RunCallbacks;  // engine/run_scene.h

// particles.count spheres placed uniformly at random (seed particles.seed) in
// the lower part of the drum (packing about 0.2 there), none overlapping.
StatusOr<std::vector<ParticleState>> RandomFilling(const Scene& scene);

struct SettleResult {
  std::vector<ParticleState> bed;  // in cell order
  int64_t steps = 0;
  double wall_seconds = 0;
  double simulated_seconds = 0;
  bool at_rest = false;      // false: filling.settle_max_time ran out first
  double final_kinetic = 0;  // J, translational + rotational at the end
};

// Runs the filling with the drum still (Omega = 0, A = 0) until the kinetic
// energy per particle falls below filling.settle_kinetic_per_particle x m g d
// (checked every 10 ms after 50 ms), or filling.settle_max_time.
StatusOr<SettleResult> Settle(const Scene& scene, const std::vector<ParticleState>& initial,
                              const RunOptions& options, const RunCallbacks& callbacks);

// Turns every particle's position, velocity and angular velocity rigidly by
// angle_rad about the drum axis (+x, right-handed: the sense of a positive Omega).
// Distances to the axis are kept, so a bed inside the drum stays inside.
void RotateBedAboutAxis(double angle_rad, std::vector<ParticleState>* bed);

// A hex key of every scene key that determines the settled bed (particles, drum
// size, contact law, gravity, dt, settling criteria; not Omega or vibration).
// The build that settled a bed is recorded inside its file, not in the key, so
// a bed of another build is found, refused by LoadBed and replaced in place.
std::string BedCacheKey(const Scene& scene);

// Binary bed files, stamped with the build (BuildVersion(): version, commit and
// instruction-set level) that settled them: written to a temporary name and
// renamed (atomic), so concurrent workers never read a partial file.
Status SaveBed(const std::string& path, const std::vector<ParticleState>& bed,
               const std::string& build);
// The bed in `path` if it holds expected_count particles and was settled by
// `build`. NotFound: no file; FailedPrecondition: settled by another build (or
// by a format without one), the message names both; DataLoss: not a bed.
StatusOr<std::vector<ParticleState>> LoadBed(const std::string& path, int64_t expected_count,
                                             const std::string& build);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_FILLING_H_
