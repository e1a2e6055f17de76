#include "engine/scene_keys.h"

#include <cmath>
#include <limits>

#include "base/nearest_name.h"
#include "engine/bounded_json.h"

namespace drum::engine {

namespace scene_keys {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

const std::vector<NumberKey>& NumberKeys() {
  static const std::vector<NumberKey> keys = {
      {"particles.diameter", "m", 1e-6, 1.0, false,
       [](Scene& s) -> double& { return s.particle_diameter; }},
      {"particles.density", "kg/m^3", 1.0, 1e5, false,
       [](Scene& s) -> double& { return s.particle_density; }},
      {"drum.diameter", "m", 0.0, 100.0, true, [](Scene& s) -> double& { return s.drum_diameter; }},
      {"drum.length", "m", 0.0, 100.0, true, [](Scene& s) -> double& { return s.drum_length; }},
      {"vibration.amplitude", "m", 0.0, 1e-3, false,
       [](Scene& s) -> double& { return s.vibration_amplitude; }},
      {"vibration.frequency", "Hz", 0.0, 1e4, false,
       [](Scene& s) -> double& { return s.vibration_frequency; }},
      {"contact.collision_time", "s", 0.0, 1.0, true,
       [](Scene& s) -> double& { return s.collision_time; }},
      {"contact.restitution", "1", 0.0, 1.0, true,
       [](Scene& s) -> double& { return s.restitution; }},
      {"contact.sliding_friction_particle", "1", 0.0, 10.0, false,
       [](Scene& s) -> double& { return s.sliding_friction_particle; }},
      {"contact.sliding_friction_wall", "1", 0.0, 10.0, false,
       [](Scene& s) -> double& { return s.sliding_friction_wall; }},
      {"contact.rolling_friction_particle", "1", 0.0, 10.0, false,
       [](Scene& s) -> double& { return s.rolling_friction_particle; }},
      {"contact.rolling_friction_wall", "1", 0.0, 10.0, false,
       [](Scene& s) -> double& { return s.rolling_friction_wall; }},
      {"contact.tangential_stiffness_ratio", "1", 0.0, 10.0, true,
       [](Scene& s) -> double& { return s.tangential_stiffness_ratio; }},
      {"contact.rolling_stiffness_ratio", "1", 0.0, 10.0, true,
       [](Scene& s) -> double& { return s.rolling_stiffness_ratio; }},
      {"time.dt", "s", 0.0, 1e-2, true, [](Scene& s) -> double& { return s.dt; }},
      {"time.turns", "turns", 0.0, 1e4, true, [](Scene& s) -> double& { return s.turns; }},
      {"time.duration", "s", 0.0, 1e6, false, [](Scene& s) -> double& { return s.duration; }},
      {"time.sample_interval", "s", 0.0, 1e4, true,
       [](Scene& s) -> double& { return s.sample_interval; }},
      {"time.decided_gaps", "1", 1.0, 1e4, false,
       [](Scene& s) -> double& { return s.decided_gaps; }},
      {"time.decided_flow_turns", "turns", 0.0, 1e4, true,
       [](Scene& s) -> double& { return s.decided_flow_turns; }},
      {"filling.settle_max_time", "s", 0.0, 1e3, false,
       [](Scene& s) -> double& { return s.settle_max_time; }},
      {"filling.settle_kinetic_per_particle", "m g d", 0.0, 1.0, true,
       [](Scene& s) -> double& { return s.settle_kinetic_per_particle; }},
      {"filling.pre_rotation_deg", "deg", 0.0, 90.0, false,
       [](Scene& s) -> double& { return s.pre_rotation_deg; }},
      {"analysis.steady_window_start", "fraction of the run", 0.0, 1.0, false,
       [](Scene& s) -> double& { return s.steady_window_start; }},
      {"analysis.steady_window_end", "fraction of the run", 0.0, 1.0, true,
       [](Scene& s) -> double& { return s.steady_window_end; }},
      {"analysis.strict_return_threshold", "m g d", 0.0, 1e3, false,
       [](Scene& s) -> double& { return s.strict_return_threshold; }},
      {"analysis.slipping_ratio", "1", 0.0, 1.0, false,
       [](Scene& s) -> double& { return s.slipping_ratio; }},
      {"analysis.vibration_floor_time", "s", 0.0, 100.0, false,
       [](Scene& s) -> double& { return s.vibration_floor_time; }},
      {"analysis.vibration_floor_transient", "s", 0.0, 100.0, false,
       [](Scene& s) -> double& { return s.vibration_floor_transient; }},
      {"numerics.skin_fraction", "d", 0.01, 1.0, false,
       [](Scene& s) -> double& { return s.skin_fraction; }},
      {"numerics.max_energy_factor", "1", 1.0, 1e12, false,
       [](Scene& s) -> double& { return s.max_energy_factor; }},
      {"numerics.reorder_interval", "steps", 0.0, 1e9, false,
       [](Scene& s) -> double& { return s.reorder_interval; }},
      {"output.snapshot_interval", "s", 0.0, 1e6, false,
       [](Scene& s) -> double& { return s.snapshot_interval; }},
  };
  return keys;
}

const std::set<std::string>& KnownLeafPaths() {
  static const std::set<std::string> paths = [] {
    std::set<std::string> p;
    for (const auto& k : NumberKeys()) p.insert(k.path);
    for (const char* s :
         {"particles.count", "particles.seed", "particles.explicit", "drum.omega_rpm",
          "contact.wall_calibration", "contact.clip_normal_force", "gravity", "filling.reuse",
          "analysis.delta_k_min", "contact.wall_sliding_spring", "vibration.mode",
          "numerics.precision", "time.stop"}) {
      p.insert(s);
    }
    return p;
  }();
  return paths;
}

Status CheckUnknownKeys(const nlohmann::json& node, const std::string& prefix) {
  if (!node.is_object()) {
    return Status::InvalidArgument((prefix.empty() ? std::string("scene") : prefix) +
                                   ": expected a JSON object, got " + EchoJson(node));
  }
  const auto& known = KnownLeafPaths();
  for (auto it = node.begin(); it != node.end(); ++it) {
    std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (known.count(path)) continue;
    bool is_section = false;
    for (const auto& k : known) {
      if (k.rfind(path + ".", 0) == 0) {
        is_section = true;
        break;
      }
    }
    if (!is_section) {
      // Did you mean: the nearest known key or section (base/nearest_name.h).
      std::vector<std::string> names(known.begin(), known.end());
      for (const auto& k : known) {
        for (size_t dot = k.find('.'); dot != std::string::npos; dot = k.find('.', dot + 1)) {
          names.push_back(k.substr(0, dot));
        }
      }
      const std::string nearest = NearestName(path, names);
      return Status::InvalidArgument(EchoText(path) + ": unknown scene key" +
                                     (nearest.empty() ? "" : "; did you mean " + nearest + "?"));
    }
    DRUM_RETURN_IF_ERROR(CheckUnknownKeys(it.value(), path));
  }
  return Status::Ok();
}

Status RangeError(const std::string& path, const std::string& value, const std::string& range) {
  return Status::InvalidArgument(path + ": value " + value + " is out of range; allowed " + range);
}

std::string RangeText(double min, double max, bool min_exclusive, const char* unit) {
  std::string s = min_exclusive ? "(" : "[";
  s += FormatNumber(min) + ", " + FormatNumber(max) + "]";
  if (std::string(unit) != "1") s += std::string(" ") + unit;  // dimensionless: no unit
  return s;
}

Status ReadNumber(const nlohmann::json& v, const std::string& path, double* out) {
  if (!v.is_number()) {
    return Status::InvalidArgument(path + ": expected a number, got " + EchoJson(v));
  }
  *out = v.get<double>();
  if (!std::isfinite(*out)) return Status::InvalidArgument(path + ": value is not finite");
  return Status::Ok();
}

Status ReadVec3(const nlohmann::json& v, const std::string& path, Vec3* out) {
  if (!v.is_array() || v.size() != 3) {
    return Status::InvalidArgument(path + ": expected an array of 3 numbers, got " + EchoJson(v));
  }
  double c[3];
  for (int i = 0; i < 3; ++i) {
    DRUM_RETURN_IF_ERROR(ReadNumber(v[i], path + "[" + std::to_string(i) + "]", &c[i]));
  }
  *out = {c[0], c[1], c[2]};
  return Status::Ok();
}

// Looks up a dotted path in a JSON object; nullptr when absent.
const nlohmann::json* Find(const nlohmann::json& root, const std::string& path) {
  const nlohmann::json* node = &root;
  size_t start = 0;
  while (true) {
    size_t dot = path.find('.', start);
    std::string part =
        path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (!node->is_object()) return nullptr;
    auto it = node->find(part);
    if (it == node->end()) return nullptr;
    node = &*it;
    if (dot == std::string::npos) return node;
    start = dot + 1;
  }
}

}  // namespace scene_keys

std::vector<NumericSceneKey> NumericSceneKeys() {
  std::vector<NumericSceneKey> out;
  for (const auto& k : scene_keys::NumberKeys()) {
    out.push_back({k.path, k.unit, k.min, k.max, k.min_exclusive,
                   scene_keys::RangeText(k.min, k.max, k.min_exclusive, k.unit)});
  }
  return out;
}

}  // namespace drum::engine
