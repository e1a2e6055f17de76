// The Scene's derived quantities and the number and hash helpers. The rest of the
// scene lives by concept: the key table (scene_keys.h), parsing and the JSON form
// (scene_json.cc), presets (scene_presets.cc), --set overrides (scene_override.cc),
// validation (scene_validation.cc) and the explicit particles' overlap hash
// (scene_overlaps.cc).
#include "engine/scene.h"

#include <cmath>
#include <cstdio>
#include <numbers>
#include <sstream>

#include "engine/scene_keys.h"

namespace drum::engine {

using scene_keys::kRpmToRadPerSecond;

std::string FormatNumber(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

uint64_t Fnv1a64(const std::string& text) {
  uint64_t h = 1469598103934665603ULL;
  for (unsigned char c : text) {
    h ^= c;
    h *= 1099511628211ULL;
  }
  return h;
}

std::string HashHex(const std::string& text) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(Fnv1a64(text)));
  return buf;
}

Scene::Scene() { omega = 10.0 * kRpmToRadPerSecond; }

double Scene::ParticleMass() const {
  return particle_density * std::numbers::pi * particle_diameter * particle_diameter *
         particle_diameter / 6.0;
}
double Scene::ParticleInertia() const {
  const double r = ParticleRadius();
  return 0.4 * ParticleMass() * r * r;
}
int64_t Scene::ParticleCount() const {
  return explicit_particles.empty() ? particle_count
                                    : static_cast<int64_t>(explicit_particles.size());
}
double Scene::RunDuration() const {
  if (duration > 0) return duration;
  if (omega <= 0) return 0;
  return turns * 2.0 * std::numbers::pi / omega;
}
double Scene::OmegaRpm() const { return omega / kRpmToRadPerSecond; }
int64_t Scene::VibrationProbeSteps() const {
  if (!(vibration_amplitude > 0) || !(vibration_frequency > 0) || !(vibration_floor_time > 0) ||
      !(dt > 0)) {
    return 0;
  }
  const double steps = std::ceil((vibration_floor_transient + vibration_floor_time) / dt);
  return steps < kMaxStepCount ? static_cast<int64_t>(steps) : static_cast<int64_t>(kMaxStepCount);
}

}  // namespace drum::engine
