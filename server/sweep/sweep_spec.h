// SweepSpec: what a sweep is (a grid of forcings (A, f) x drum speeds Omega over
// one base scene), how a CreateSweepRequest becomes one (validation naming the
// request field, the "paper" preset, the point scenes validated by the engine),
// and its JSON form, stored as the sweep's spec_json (docs/service.md, "Sweeps").
//
// Point i is forcing i / (W S) at omega_rpm[(i / S) % W] with seed index i % S
// (W speeds, S seeds; forcing-major, then speed, then seed), and its run has
// sweep_point = i. With one seed (every sweep before seeds existed) point i is
// forcing i / W at omega_rpm[i % W]. Seed index k runs particles.seed = the
// base scene's particles.seed + k: an independently filled and settled bed.
//
// With refine = "onset" the coordinator adds points beyond the grid (the onset
// bisection, engine/analysis/onset_refinement.h): refinement round r of forcing
// f and seed index k is point PointCount() + (r F + f) S + k (F forcings), so a
// point's index depends only on which chain and step it is, never on the order
// in which results came in. Its Omega is its run's drum.omega_rpm.
//
// Units: amplitude in m and frequency in Hz (SI, as the scene), Omega in rpm.
// Pure functions, thread-safe.
#ifndef DRUM_SERVER_SWEEP_SWEEP_SPEC_H_
#define DRUM_SERVER_SWEEP_SWEEP_SPEC_H_

#include <cstddef>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/cost_limits.h"

namespace drum::server {

struct SweepForcing {
  double amplitude = 0;  // m
  double frequency = 0;  // Hz
  std::string label;     // e.g. "a"; "" if none
  std::string key;       // ForcingKey(amplitude, frequency): the fit's forcing_key
};

struct SweepSpec {
  nlohmann::json base_scene;  // the resolved base scene (every key present)
  std::vector<SweepForcing> forcings;
  std::vector<double> omega_rpm;    // rpm
  std::string preset;               // "", "paper" or "study"
  double model_eps = 0.01;          // eps held fixed in the model fit
  int seeds = 1;                    // independently filled beds per (forcing, Omega)
  uint64_t base_seed = 1;           // the base scene's particles.seed
  std::string name;                 // CreateSweepRequest.name; "" for none
  std::string refine;               // "" or "onset"
  double refine_tolerance_rpm = 0;  // rpm; > 0 when refine is set

  // A refinement point's place (point >= PointCount()).
  size_t RefinementIndex(size_t forcing, size_t seed_index, size_t round) const {
    return PointCount() + (round * forcings.size() + forcing) * static_cast<size_t>(seeds) +
           seed_index;
  }
  bool IsRefinement(size_t point) const { return point >= PointCount(); }
  // Forcing and seed index of any point, grid or refinement.
  size_t ForcingOfAny(size_t point) const {
    return IsRefinement(point)
               ? ((point - PointCount()) / static_cast<size_t>(seeds)) % forcings.size()
               : ForcingOf(point);
  }
  size_t SeedIndexOfAny(size_t point) const { return point % static_cast<size_t>(seeds); }

  size_t PointsPerForcing() const { return omega_rpm.size() * static_cast<size_t>(seeds); }
  size_t PointCount() const { return forcings.size() * PointsPerForcing(); }
  size_t ForcingOf(size_t point) const { return point / PointsPerForcing(); }
  size_t OmegaIndexOf(size_t point) const {
    return (point / static_cast<size_t>(seeds)) % omega_rpm.size();
  }
  double OmegaOf(size_t point) const { return omega_rpm[OmegaIndexOf(point)]; }
  size_t SeedIndexOf(size_t point) const { return point % static_cast<size_t>(seeds); }
  uint64_t SeedOf(size_t point) const { return base_seed + SeedIndexOf(point); }
  // The point's part of its run's name (Run.name = "<sweep name or id>/" + this):
  // "<forcing label, else #index>/<omega rpm, %g>", plus "/seed<k>" (k = the seed
  // index) when there are several seeds.
  std::string PointLabel(size_t point) const;
  // The same for a point of forcing `forcing` and seed index `seed_index` at `omega_rpm`.
  std::string PointLabelAt(size_t forcing, size_t seed_index, double omega_rpm) const;
};

// Seeds per point: 1 .. kMaxSweepSeeds.
inline constexpr int kMaxSweepSeeds = 64;

// Limits of a sweep request.
inline constexpr size_t kMaxSweepForcings = 100;
inline constexpr size_t kMaxSweepOmegas = 200;
inline constexpr size_t kMaxSweepPoints = 5000;

// The default Omega list of preset "paper" (rpm): 1, 2, 3, 4, 5, 6, 8, 10, the
// study's range ("typically 1 to 10 rpm"), denser where Omega_c lies (2.6-4.2 rpm
// in the model for A <= 1 um).
const std::vector<double>& PaperOmegasRpm();
// The study's Table 2 forcings, sets a-k (docs/science.md section 1), A in m.
const std::vector<SweepForcing>& PaperForcings();

// "A=<amplitude m>,f=<frequency Hz>" with up to 9 significant digits, e.g.
// "A=8e-07,f=120": the forcing's key in the store's fits table.
std::string ForcingKey(double amplitude_m, double frequency_hz);

// Validates `request`, applies its preset, and resolves the base scene and every
// point scene through the engine (SceneFromJson). On success *point_scenes holds
// the resolved JSON text of each point, in point order. INVALID_ARGUMENT naming
// the field, e.g. "forcings[2].amplitude: value -1 is out of range; allowed [0,
// 0.001] m", "omega_rpm[0]: ...", "preset: ...", "scene: <engine message>", or
// "point 5 (forcings[1] x omega_rpm[2]): <engine message>". scene_json is parsed
// with limits.max_json_depth, and the base scene and every point scene must pass
// engine::CheckSceneCost (RESOURCE_EXHAUSTED "scene: ..." / "point 5 (...): ...");
// points x explicit particles is bounded by limits.max_explicit_particles too
// (each point stores and validates its own copy of the list).
StatusOr<SweepSpec> ResolveSweepRequest(const drum::v1::CreateSweepRequest& request,
                                        std::vector<std::string>* point_scenes,
                                        const engine::CostLimits& limits = {});

// The default refinement tolerance (rpm) and its upper limit.
inline constexpr double kDefaultRefineToleranceRpm = 0.125;
inline constexpr double kMaxRefineToleranceRpm = 10;

// The resolved scene JSON text of a point of forcing `forcing`, seed index
// `seed_index` at `omega_rpm` over the spec's base scene: the grid's points are
// exactly this at their (forcing, Omega, seed). INVALID_ARGUMENT with the
// engine's message if the scene is refused (e.g. Omega out of range).
StatusOr<std::string> PointSceneJson(const SweepSpec& spec, size_t forcing, size_t seed_index,
                                     double omega_rpm);

// The stored form. SweepSpecFromJson: DATA_LOSS for a malformed stored spec.
nlohmann::json SweepSpecToJson(const SweepSpec& spec);
StatusOr<SweepSpec> SweepSpecFromJson(const std::string& text);

}  // namespace drum::server

#endif  // DRUM_SERVER_SWEEP_SWEEP_SPEC_H_
