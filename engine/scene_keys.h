// The scene's key table and the helpers that read a key (internal to the scene
// files: scene_json.cc parses with them, scene_validation.cc checks the ranges,
// scene_presets.cc reads the collision time). The table has one row per
// documented numeric key (docs/scene.md): name, unit, range, member; the other
// keys are listed by KnownLeafPaths. Thread-safe (the tables are built once).
#ifndef DRUM_ENGINE_SCENE_KEYS_H_
#define DRUM_ENGINE_SCENE_KEYS_H_

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <numbers>
#include <set>
#include <string>
#include <vector>

#include "base/status.h"
#include "engine/scene.h"
#include "engine/vec3.h"

namespace drum::engine::scene_keys {

inline constexpr double kRpmToRadPerSecond = 2.0 * std::numbers::pi / 60.0;
inline constexpr double kMaxOmegaRpm = 120.0;
inline constexpr int64_t kMaxParticles = 2'000'000;
// Random sequential insertion stalls near 38% packing; refuse fills it cannot make.
inline constexpr double kMaxFillFraction = 0.30;

// One numeric scene key: where it lives, its unit and its allowed range.
struct NumberKey {
  const char* path;
  const char* unit;
  double min;
  double max;
  bool min_exclusive;
  std::function<double&(Scene&)> ref;
};

// One row per documented numeric key.
const std::vector<NumberKey>& NumberKeys();

// Every key path a scene may contain (for unknown-key detection).
const std::set<std::string>& KnownLeafPaths();

// INVALID_ARGUMENT naming the first key of `node` (below `prefix`) that no scene
// has, with the nearest known key or section.
Status CheckUnknownKeys(const nlohmann::json& node, const std::string& prefix);

// INVALID_ARGUMENT "<path>: value <value> is out of range; allowed <range>".
Status RangeError(const std::string& path, const std::string& value, const std::string& range);

// "[min, max] unit" ("(" when the minimum is excluded; no unit for "1").
std::string RangeText(double min, double max, bool min_exclusive, const char* unit);

// A finite JSON number, else INVALID_ARGUMENT naming `path`.
Status ReadNumber(const nlohmann::json& v, const std::string& path, double* out);

// An array of 3 finite numbers, else INVALID_ARGUMENT naming `path`.
Status ReadVec3(const nlohmann::json& v, const std::string& path, Vec3* out);

// Looks up a dotted path in a JSON object; nullptr when absent.
const nlohmann::json* Find(const nlohmann::json& root, const std::string& path);

}  // namespace drum::engine::scene_keys

#endif  // DRUM_ENGINE_SCENE_KEYS_H_
