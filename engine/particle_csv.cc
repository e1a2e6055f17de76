#include "engine/particle_csv.h"

#include <fstream>

namespace drum::engine {

Status WriteParticlesCsv(const std::string& path, const std::vector<ParticleState>& state) {
  std::ofstream f(path);
  if (!f) return Status::Unavailable("cannot write " + path);
  f.precision(12);
  f << "id,x,y,z,vx,vy,vz,wx,wy,wz\n";
  for (size_t i = 0; i < state.size(); ++i) {
    const ParticleState& p = state[i];
    f << i << ',' << p.position.x << ',' << p.position.y << ',' << p.position.z << ','
      << p.velocity.x << ',' << p.velocity.y << ',' << p.velocity.z << ',' << p.angular_velocity.x
      << ',' << p.angular_velocity.y << ',' << p.angular_velocity.z << '\n';
  }
  f.close();
  if (!f) return Status::Unavailable("short write to " + path);
  return Status::Ok();
}

}  // namespace drum::engine
