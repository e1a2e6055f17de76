// CostLimits: what one run may cost, checked before a request is accepted
// (drumsimd's CreateRun and every point of CreateSweep, drumsim run locally).
//
// A valid scene can still be too expensive for a shared machine: a huge drum
// with one grain allocates gigabytes of neighbour grid, a tiny sample or
// snapshot interval floods the store or the disk, a long run occupies a worker
// for years. Each bound below has a daemon setting (docs/service.md, "Limits")
// and a default a lab would choose; the refusal is RESOURCE_EXHAUSTED naming the
// limit, the scene's value and the setting that raises it.
//
// Pure functions of the Scene; thread-safe.
#ifndef DRUM_ENGINE_COST_LIMITS_H_
#define DRUM_ENGINE_COST_LIMITS_H_

#include <cstdint>
#include <string>

#include "base/status.h"
#include "engine/bounded_json.h"
#include "engine/scene.h"

namespace drum::engine {

struct CostLimits {
  // particles x steps of the whole run, settling included (its maximum,
  // filling.settle_max_time / dt). 1e13 is about a 300k-grain two-turn run at
  // 1 rpm (300k x 1.5e7 steps = 4.5e12, plus settling), weeks of CPU; the paper's
  // scene is 5.4e9.
  int64_t max_particle_steps = 10'000'000'000'000;
  // Samples per run (rotating steps / sample steps). Each is ~100 bytes in the
  // store and in memory while the run is watched; 1e6 is 100 MB. The paper's
  // scene has 1200.
  int64_t max_samples = 1'000'000;
  // ParaView snapshots per run (one .vtp file each, plus the initial one).
  int64_t max_snapshots = 10'000;
  // Bytes of the neighbour grid (NeighborGridBytes: 4 bytes per cell of
  // d + skin). 256 MiB is 67M cells: a 2,000,000-grain drum at 30% fill needs
  // ~14 MB, the paper's 0.13 MB; a 0.5 m x 0.5 m drum of 1 mm grains (380 MB,
  // mostly empty cells) is refused.
  int64_t max_grid_bytes = int64_t{256} << 20;
  // Explicit particles per scene (each costs its JSON parse, the overlap check
  // and ~80 bytes in every reply carrying the resolved scene).
  int64_t max_explicit_particles = 1'000'000;
  // Nesting depth of scene JSON text (engine/bounded_json.h).
  int max_json_depth = kDefaultMaxJsonDepth;
};

// What a scene will cost, as CheckSceneCost counts it. Counts are doubles so
// that even absurd scenes compare without overflow.
struct SceneCost {
  double particles = 0;       // ParticleCount()
  double run_steps = 0;       // rotating phase: max(1, round(duration / dt))
  double settle_steps = 0;    // filled beds with gravity: round(settle_max_time / dt); else 0
  double probe_steps = 0;     // the vibration floor probe (Scene::VibrationProbeSteps)
  double particle_steps = 0;  // particles x (run_steps + settle_steps + probe_steps)
  double samples = 0;         // floor(run_steps / max(1, round(sample_interval / dt)))
  double snapshots = 0;       // 0 without snapshots; else 1 + floor(run_steps / snapshot steps)
  int64_t grid_bytes = 0;     // NeighborGridBytes(scene)
  int64_t explicit_particles = 0;
};
SceneCost EstimateSceneCost(const Scene& scene);

// RESOURCE_EXHAUSTED when the scene exceeds a limit, e.g.
//   particle-steps 4.5e14 (4500 particles x 1e11 steps, settling included)
//   exceed the limit 1e13 (drumsimd --max-particle-steps)
// `setting` is the command whose flags raise the limits ("drumsimd",
// "drumsim run"). The scene must be valid (ValidateScene).
Status CheckSceneCost(const Scene& scene, const CostLimits& limits,
                      const std::string& setting = "drumsimd");

// RESOURCE_EXHAUSTED when a scene JSON's particles.explicit list is longer than
// limits.max_explicit_particles, checked before the list is parsed.
Status CheckExplicitCountJson(const nlohmann::json& scene_json, const CostLimits& limits,
                              const std::string& setting = "drumsimd");

}  // namespace drum::engine

#endif  // DRUM_ENGINE_COST_LIMITS_H_
