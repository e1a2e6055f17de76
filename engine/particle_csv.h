// particles.csv: a run's final particle state, one row per grain:
//   id,x,y,z,vx,vy,vz,wx,wy,wz   (m, m/s, rad/s; id = the particle's index,
// the `id` of the ParaView snapshots), 12 significant digits. Written by
// `drumsim run` into its --out folder and by the daemon's worker for every run
// that succeeds (fetched with `drumsim export ID --particles FILE`).
#ifndef DRUM_ENGINE_PARTICLE_CSV_H_
#define DRUM_ENGINE_PARTICLE_CSV_H_

#include <string>
#include <vector>

#include "base/status.h"
#include "engine/particle_state.h"

namespace drum::engine {

// Writes `state` to `path` (replacing it); UNAVAILABLE naming the path on failure.
Status WriteParticlesCsv(const std::string& path, const std::vector<ParticleState>& state);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_PARTICLE_CSV_H_
