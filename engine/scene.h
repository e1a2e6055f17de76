// Scene: everything that defines one drum simulation, in SI units.
//
// The JSON form (docs/scene.md) is the contract shared by the CLI, the service
// and users; its key paths ("drum.omega_rpm", "contact.restitution", ...) name
// the fields below. A missing key takes the paper's default (docs/science.md section 1).
// The only non-SI key is drum.omega_rpm; Scene stores rad/s.
#ifndef DRUM_ENGINE_SCENE_H_
#define DRUM_ENGINE_SCENE_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"
#include "engine/bounded_json.h"
#include "engine/vec3.h"

namespace drum::engine {

struct ExplicitParticle {
  Vec3 position;          // m
  Vec3 velocity;          // m/s
  Vec3 angular_velocity;  // rad/s
};

// How particle-wall contacts are calibrated from (t_c, e).
enum class WallCalibration {
  kPerContact,       // wall contacts get their own k_n, eta_n (m_eff = m): t_c, e exact
  kSingleStiffness,  // MercuryDPM habit: pair k_n, eta_n for walls too (t_c 7.05e-4, e 0.778)
};

// How the Cundall-Strack sliding spring of a particle-WALL contact is carried
// from step to step (particle pairs are always projected).
enum class WallSlidingSpring {
  kProjected,    // xi -= (xi . n) n before xi += v_t dt: the spring stays tangent (default)
  kUnprojected,  // MercuryDPM: xi += v_t dt only, so xi keeps a normal component
                 // once the contact normal turns (e.g. carried round the cylinder)
};

// What the axial vibration A sin(2 pi f t) moves.
enum class VibrationMode {
  kTogether,   // cylinder and both caps move along x by +A sin(2 pi f t) (default)
  kBreathing,  // left cap +A sin, right cap -A sin (the length breathes by 2A);
               // the cylinder does not move axially
};

// The arithmetic of the particle-pair contact law (numerics.precision).
enum class Precision {
  kDouble,  // everything in double (default)
  kMixed,   // the pair law's arithmetic on relative quantities in float; positions,
            // velocities, spins, springs and the sums onto particles stay double;
            // wall contacts stay double (docs/validation.md, "Mixed precision")
};

// When a run's rotating phase ends (time.stop).
enum class StopRule {
  kLength,   // at its length, time.turns or time.duration (default)
  kDecided,  // as soon as its regime is decided (engine/analysis/stop_rule.h), at most
             // at its length
};

// Explicit particles may overlap by at most this fraction of d at the start
// (accepted as pre-loaded contacts, so a particles.csv restart works); more is
// refused with the pair named.
inline constexpr double kMaxExplicitOverlapFraction = 0.05;

// The numeric scene keys with their unit and allowed range (docs/scene.md):
// [min, max] or (min, max] when min_exclusive; `range` is the text the
// validation messages quote. For tests and documentation.
struct NumericSceneKey {
  std::string path, unit;
  double min, max;
  bool min_exclusive;
  std::string range;
};
std::vector<NumericSceneKey> NumericSceneKeys();

// v as text for messages: up to 12 significant digits, exponent form when
// small or large (1.2e-08, not 0.000000).
std::string FormatNumber(double v);

// FNV-1a 64 of `text`, and the same as 16 hex digits: the stable key of bed
// cache files, checkpoint fingerprints and checksums (not a cryptographic hash).
uint64_t Fnv1a64(const std::string& text);
std::string HashHex(const std::string& text);

struct Scene {
  // particles.*
  int64_t particle_count = 4500;
  double particle_diameter = 1e-3;  // m
  double particle_density = 2500;   // kg/m^3
  uint64_t seed = 1;
  std::vector<ExplicitParticle> explicit_particles;  // non-empty: replaces the filling

  // drum.* (axis = x, centred at the origin)
  double drum_diameter = 50e-3;  // m
  double drum_length = 10e-3;    // m
  double omega = 0;              // rad/s (JSON: drum.omega_rpm); default 10 rpm set in ctor

  // vibration.* : the walls move along x as A sin(2 pi f t) (see VibrationMode)
  double vibration_amplitude = 0.8e-6;  // m
  double vibration_frequency = 120;     // Hz
  VibrationMode vibration_mode = VibrationMode::kTogether;

  // contact.*
  double collision_time = 5e-4;  // s
  double restitution = 0.7;      // 1
  double sliding_friction_particle = 0.74;
  double sliding_friction_wall = 0.40;
  double rolling_friction_particle = 0.15;
  double rolling_friction_wall = 0.01;
  double tangential_stiffness_ratio = 2.0 / 7.0;  // k_t/k_n = eta_t/eta_n
  double rolling_stiffness_ratio = 2.0 / 7.0;     // k_r/k_n = eta_r/eta_n
  WallCalibration wall_calibration = WallCalibration::kPerContact;
  bool clip_normal_force = false;  // false: MercuryDPM's unclipped F_n (default)
  WallSlidingSpring wall_sliding_spring = WallSlidingSpring::kProjected;

  Vec3 gravity{0, 0, -9.81};  // m/s^2

  // time.*
  double dt = 1e-5;               // s
  double turns = 2;               // drum turns after settling
  double duration = 0;            // s; > 0 replaces turns
  double sample_interval = 0.01;  // s
  StopRule stop = StopRule::kLength;
  double decided_gaps = 6;           // time.decided_gaps: gaps that decide a stick-slip bed
  double decided_flow_turns = 0.25;  // time.decided_flow_turns: turns of the steady window
                                     // without a return that decide flow (or slipping)

  // filling.*
  double settle_max_time = 3.0;               // s of simulated settling before giving up
  double settle_kinetic_per_particle = 1e-4;  // settled when K/N < this * m g d
  bool settle_reuse = true;                   // reuse a cached settled bed if one exists
  // Degrees (like drum.omega_rpm, a non-SI unit named in the key): the settled bed is
  // turned rigidly by this angle about +x (the drum's sense of rotation) before the
  // rotating phase, as if the drum had carried it that far without an avalanche. It
  // skips the first build-up from a flat surface, which costs angle/Omega of run time.
  // Filled beds only (explicit particles are used as given); not part of the bed cache
  // key, so runs with different pre-rotations share one settled bed.
  double pre_rotation_deg = 0;

  // analysis.*: steady window as fractions of the rotating phase
  double steady_window_start = 0.5;
  double steady_window_end = 1.0;
  // Which statistic of K - K_rigid over the window is Delta K_min: "lowest" (the
  // single lowest sample), "gap_mean" or "gap_median" (of the minima between
  // consecutive avalanches); docs/analysis.md "Delta K_min as the study defines it"
  // (analysis::DeltaKMinDefinition).
  std::string delta_k_min_definition = "gap_mean";
  // The strict return test: a gap returns when K - K_rigid comes within this many
  // m g d of the vibration floor.
  double strict_return_threshold = 1.0;  // m g d
  // Median K / K_rigid over the steady window below which the bed slips
  // (regime "slipping"); 0: never.
  double slipping_ratio = 0.5;
  // The vibration floor probe (engine/vibration_probe.h): the settled bed in a
  // resting drum under the run's forcing, for transient + time seconds, the mean
  // K - K_rigid over the last `time` seconds. time 0 (or no vibration): no probe,
  // floor 0.
  double vibration_floor_time = 0.2;        // s
  double vibration_floor_transient = 0.05;  // s

  // numerics.*
  double skin_fraction = 0.1;      // Verlet skin / d
  double max_energy_factor = 100;  // runaway when K exceeds this x the energy scale
  Precision precision = Precision::kDouble;
  // Steps (an integer) between renumberings of the particles in the order of
  // their neighbour cells (as the filling leaves a settled bed), done at the
  // first neighbour rebuild of the rotating phase and then at the first rebuild
  // after that many steps, so that neighbours stay close in memory as the bed
  // flows and mixes; 0: never. Changes the order of the force sums, so the
  // bits. Default 10000 steps (0.1 s at the paper's dt): often enough that a
  // flowing bed's cost stays near the sorted bed's, rarely enough that the
  // renumbering itself is negligible (docs/performance.md, "Cost at large N").
  double reorder_interval = 10000;

  // output.*
  double snapshot_interval = 0;  // s; 0 = no ParaView snapshots

  Scene();

  // Derived quantities.
  double ParticleRadius() const { return 0.5 * particle_diameter; }
  double ParticleMass() const;     // kg
  double ParticleInertia() const;  // kg m^2, 2/5 m r^2
  int64_t ParticleCount() const;   // explicit list size when given
  double RunDuration() const;      // s of the rotating phase
  double OmegaRpm() const;
  // Steps of the vibration floor probe (0 when there is none).
  int64_t VibrationProbeSteps() const;
};

// The paper's scene (docs/science.md section 1).
Scene PaperScene();

// Parses a scene from JSON. Missing keys take defaults; unknown keys and bad
// values are INVALID_ARGUMENT naming the key path, value and allowed range.
// Values quoted in messages are cut to ~200 bytes (engine/bounded_json.h).
StatusOr<Scene> SceneFromJson(const nlohmann::json& j);
// Text form: parsed with a nesting-depth limit (engine/bounded_json.h) first.
StatusOr<Scene> SceneFromJsonText(const std::string& text,
                                  int max_json_depth = kDefaultMaxJsonDepth);

// The fully resolved scene as JSON (every key present).
nlohmann::json SceneToJson(const Scene& scene);

// Applies "key.path=value" to a JSON scene object (value parsed as JSON, else
// taken as a string). INVALID_ARGUMENT for malformed assignments.
Status ApplySceneOverride(const std::string& assignment, nlohmann::json* scene_json);

// The study's protocol (docs/science.md; preset "study"): sets, on a JSON scene,
// filling.pre_rotation_deg = 0 (the level settled bed), time.turns = 2 with
// time.duration = 0 (two whole turns), time.dt = contact.collision_time / 50
// (the scene's collision time, or the default), and the steady window [0.5, 1]
// (the second turn). Every other key is left as it is. INVALID_ARGUMENT when
// the scene is not an object or its collision time is not a number.
Status ApplyStudyProtocol(nlohmann::json* scene_json);

// Checks every value against its range; returns the first violation. Every
// check holds for extreme doubles (NaN fails every check; denormals, 1e308, inf)
// and for the derived quantities: k_n and eta_n finite, dt <= dt_critical,
// every step count (rotating phase, samples, snapshots, settling) at most
// kMaxStepCount, the rotating phase from time.turns at most 1e6 s.
Status ValidateScene(const Scene& scene);

// The largest step count of any phase or interval a scene may derive
// (duration/dt, sample_interval/dt, ...): 1e15 keeps step numbers and
// step x dt exact in doubles (< 2^53) and llround defined.
inline constexpr double kMaxStepCount = 1e15;

// The explicit-particle overlap rule alone (part of ValidateScene): an O(N)
// expected cell hash (cells of one diameter) over particles already checked to
// be inside the drum. *comparisons, when given, receives the number of pair
// distance tests made (for tests: it stays O(N) for any placement).
Status CheckExplicitOverlaps(const Scene& scene, int64_t* comparisons = nullptr);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_SCENE_H_
