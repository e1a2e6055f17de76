#include "engine/cost_limits.h"

#include <algorithm>
#include <cmath>

#include "engine/simulation.h"

namespace drum::engine {

namespace {

// The engine's step count for an interval (engine/run_scene.cc):
// max(1, round(interval / dt)), in double (ValidateScene bounds it by 1e15).
double StepsOf(double interval, double dt) { return std::max(1.0, std::round(interval / dt)); }

std::string Count(double v) { return FormatNumber(v); }

Status Exceeded(const std::string& what, double value, const std::string& detail, int64_t limit,
                const std::string& setting, const char* flag) {
  return Status::ResourceExhausted(
      what + " " + Count(value) + (detail.empty() ? "" : " (" + detail + ")") +
      " exceed the limit " + Count(static_cast<double>(limit)) + " (" + setting + " " + flag + ")");
}

}  // namespace

SceneCost EstimateSceneCost(const Scene& s) {
  SceneCost c;
  c.particles = static_cast<double>(s.ParticleCount());
  c.explicit_particles = static_cast<int64_t>(s.explicit_particles.size());
  c.run_steps = StepsOf(s.RunDuration(), s.dt);
  const bool settles = s.explicit_particles.empty() && Norm(s.gravity) > 0;
  c.settle_steps = settles ? std::round(s.settle_max_time / s.dt) : 0;
  c.probe_steps = static_cast<double>(s.VibrationProbeSteps());
  c.particle_steps = c.particles * (c.run_steps + c.settle_steps + c.probe_steps);
  c.samples = std::floor(c.run_steps / StepsOf(s.sample_interval, s.dt));
  c.snapshots = s.snapshot_interval > 0
                    ? 1 + std::floor(c.run_steps / StepsOf(s.snapshot_interval, s.dt))
                    : 0;
  c.grid_bytes = NeighborGridBytes(s);
  return c;
}

Status CheckSceneCost(const Scene& s, const CostLimits& limits, const std::string& setting) {
  const SceneCost c = EstimateSceneCost(s);
  if (c.explicit_particles > limits.max_explicit_particles) {
    return Exceeded("particles.explicit: explicit particles",
                    static_cast<double>(c.explicit_particles), "", limits.max_explicit_particles,
                    setting, "--max-explicit-particles");
  }
  if (c.grid_bytes > limits.max_grid_bytes) {
    return Exceeded("neighbour-grid bytes", static_cast<double>(c.grid_bytes),
                    "drum.diameter " + FormatNumber(s.drum_diameter) + " m x drum.length " +
                        FormatNumber(s.drum_length) +
                        " m in cells of particles.diameter + skin = " +
                        FormatNumber(s.particle_diameter * (1 + s.skin_fraction)) + " m",
                    limits.max_grid_bytes, setting, "--max-grid-bytes");
  }
  if (!(c.particle_steps <= static_cast<double>(limits.max_particle_steps))) {
    return Exceeded("particle-steps", c.particle_steps,
                    Count(c.particles) + " particles x " +
                        Count(c.run_steps + c.settle_steps + c.probe_steps) +
                        " steps, settling and the vibration floor probe included",
                    limits.max_particle_steps, setting, "--max-particle-steps");
  }
  if (!(c.samples <= static_cast<double>(limits.max_samples))) {
    return Exceeded("samples", c.samples,
                    "the rotating phase of " + FormatNumber(s.RunDuration()) +
                        " s / time.sample_interval " + FormatNumber(s.sample_interval) + " s",
                    limits.max_samples, setting, "--max-samples");
  }
  if (!(c.snapshots <= static_cast<double>(limits.max_snapshots))) {
    return Exceeded("snapshots", c.snapshots,
                    "the rotating phase of " + FormatNumber(s.RunDuration()) +
                        " s / output.snapshot_interval " + FormatNumber(s.snapshot_interval) + " s",
                    limits.max_snapshots, setting, "--max-snapshots");
  }
  return Status::Ok();
}

Status CheckExplicitCountJson(const nlohmann::json& j, const CostLimits& limits,
                              const std::string& setting) {
  if (!j.is_object()) return Status::Ok();
  auto p = j.find("particles");
  if (p == j.end() || !p->is_object()) return Status::Ok();
  auto e = p->find("explicit");
  if (e == p->end() || !e->is_array()) return Status::Ok();
  const auto n = static_cast<int64_t>(e->size());
  if (n > limits.max_explicit_particles) {
    return Exceeded("particles.explicit: explicit particles", static_cast<double>(n), "",
                    limits.max_explicit_particles, setting, "--max-explicit-particles");
  }
  return Status::Ok();
}

}  // namespace drum::engine
