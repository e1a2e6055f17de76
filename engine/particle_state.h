// ParticleState: one grain's dynamic state, the engine's lowest type (the step
// pipeline, the filling, the VTK writer, checkpoints and the run driver all
// pass beds as std::vector<ParticleState>). Trivially copyable: beds are
// cached and hashed as raw bytes.
#ifndef DRUM_ENGINE_PARTICLE_STATE_H_
#define DRUM_ENGINE_PARTICLE_STATE_H_

#include "engine/vec3.h"

namespace drum::engine {

struct ParticleState {
  Vec3 position, velocity, angular_velocity;  // m, m/s, rad/s
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_PARTICLE_STATE_H_
