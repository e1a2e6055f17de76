// Over 600 lines: the scene key table (one row per documented key: name, unit,
// range, member) and the validation that reads it are one concept; the table is
// the list of keys that docs/scene.md documents.
#include "engine/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <set>
#include <sstream>
#include <unordered_map>

#include "base/nearest_name.h"
#include "engine/bounded_json.h"
#include "engine/contact_params.h"

namespace drum::engine {

namespace {

constexpr double kRpmToRadPerSecond = 2.0 * std::numbers::pi / 60.0;
constexpr double kInf = std::numeric_limits<double>::infinity();

// One numeric scene key: where it lives, its unit and its allowed range.
struct NumberKey {
  const char* path;
  const char* unit;
  double min;
  double max;
  bool min_exclusive;
  std::function<double&(Scene&)> ref;
};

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

constexpr double kMaxOmegaRpm = 120.0;
constexpr int64_t kMaxParticles = 2'000'000;
// Random sequential insertion stalls near 38% packing; refuse fills it cannot make.
constexpr double kMaxFillFraction = 0.30;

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

nlohmann::json Vec3Json(Vec3 v) { return nlohmann::json::array({v.x, v.y, v.z}); }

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

// Every key path a scene may contain (for unknown-key detection).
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

}  // namespace

std::vector<NumericSceneKey> NumericSceneKeys() {
  std::vector<NumericSceneKey> out;
  for (const auto& k : NumberKeys()) {
    out.push_back({k.path, k.unit, k.min, k.max, k.min_exclusive,
                   RangeText(k.min, k.max, k.min_exclusive, k.unit)});
  }
  return out;
}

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

Scene PaperScene() { return Scene(); }

StatusOr<Scene> SceneFromJson(const nlohmann::json& j) {
  DRUM_RETURN_IF_ERROR(CheckUnknownKeys(j, ""));
  Scene s;
  for (const auto& key : NumberKeys()) {
    if (const auto* v = Find(j, key.path)) {
      if (!v->is_number()) {
        return Status::InvalidArgument(std::string(key.path) + ": expected a number in " +
                                       RangeText(key.min, key.max, key.min_exclusive, key.unit) +
                                       ", got " + EchoJson(*v));
      }
      DRUM_RETURN_IF_ERROR(ReadNumber(*v, key.path, &key.ref(s)));
    }
  }
  if (const auto* v = Find(j, "particles.count")) {
    if (!v->is_number_integer() &&
        !(v->is_number() && std::floor(v->get<double>()) == v->get<double>())) {
      return Status::InvalidArgument("particles.count: expected an integer, got " + EchoJson(*v));
    }
    double c = v->get<double>();
    if (c < 1 || c > kMaxParticles) {
      return RangeError("particles.count", EchoJson(*v),
                        "[1, " + std::to_string(kMaxParticles) + "]");
    }
    s.particle_count = static_cast<int64_t>(c);
  }
  if (const auto* v = Find(j, "particles.seed")) {
    if (!v->is_number_integer() ||
        (v->is_number_integer() && !v->is_number_unsigned() && v->get<int64_t>() < 0)) {
      return Status::InvalidArgument("particles.seed: expected a non-negative integer, got " +
                                     EchoJson(*v));
    }
    s.seed = v->get<uint64_t>();
  }
  if (const auto* v = Find(j, "drum.omega_rpm")) {
    double rpm;
    DRUM_RETURN_IF_ERROR(ReadNumber(*v, "drum.omega_rpm", &rpm));
    if (rpm < 0 || rpm > kMaxOmegaRpm) {
      return RangeError("drum.omega_rpm", FormatNumber(rpm),
                        "[0, " + FormatNumber(kMaxOmegaRpm) + "] rpm");
    }
    s.omega = rpm * kRpmToRadPerSecond;
  }
  if (const auto* v = Find(j, "gravity")) DRUM_RETURN_IF_ERROR(ReadVec3(*v, "gravity", &s.gravity));
  if (const auto* v = Find(j, "contact.wall_calibration")) {
    if (*v == "per_contact")
      s.wall_calibration = WallCalibration::kPerContact;
    else if (*v == "single_stiffness")
      s.wall_calibration = WallCalibration::kSingleStiffness;
    else
      return Status::InvalidArgument(
          "contact.wall_calibration: value " + EchoJson(*v) +
          " is not allowed; allowed \"per_contact\" or \"single_stiffness\"");
  }
  if (const auto* v = Find(j, "time.stop")) {
    if (*v == "length")
      s.stop = StopRule::kLength;
    else if (*v == "decided")
      s.stop = StopRule::kDecided;
    else
      return Status::InvalidArgument("time.stop: value " + EchoJson(*v) +
                                     " is not allowed; allowed \"length\" or \"decided\"");
  }
  if (const auto* v = Find(j, "analysis.delta_k_min")) {
    const bool known = v->is_string() && (*v == "lowest" || *v == "gap_mean" || *v == "gap_median");
    if (!known) {
      return Status::InvalidArgument(
          "analysis.delta_k_min: value " + EchoJson(*v) +
          " is not allowed; allowed \"lowest\", \"gap_mean\" or \"gap_median\"");
    }
    s.delta_k_min_definition = v->get<std::string>();
  }
  if (const auto* v = Find(j, "contact.clip_normal_force")) {
    if (!v->is_boolean())
      return Status::InvalidArgument("contact.clip_normal_force: expected true or false, got " +
                                     EchoJson(*v));
    s.clip_normal_force = v->get<bool>();
  }
  if (const auto* v = Find(j, "contact.wall_sliding_spring")) {
    if (v->is_string() && *v == "projected")
      s.wall_sliding_spring = WallSlidingSpring::kProjected;
    else if (v->is_string() && *v == "unprojected")
      s.wall_sliding_spring = WallSlidingSpring::kUnprojected;
    else
      return Status::InvalidArgument("contact.wall_sliding_spring: value " + EchoJson(*v) +
                                     " is not allowed; allowed \"projected\" or \"unprojected\"");
  }
  if (const auto* v = Find(j, "numerics.precision")) {
    if (v->is_string() && *v == "double")
      s.precision = Precision::kDouble;
    else if (v->is_string() && *v == "mixed")
      s.precision = Precision::kMixed;
    else
      return Status::InvalidArgument("numerics.precision: value " + EchoJson(*v) +
                                     " is not allowed; allowed \"double\" or \"mixed\"");
  }
  if (const auto* v = Find(j, "vibration.mode")) {
    if (v->is_string() && *v == "together")
      s.vibration_mode = VibrationMode::kTogether;
    else if (v->is_string() && *v == "breathing")
      s.vibration_mode = VibrationMode::kBreathing;
    else
      return Status::InvalidArgument("vibration.mode: value " + EchoJson(*v) +
                                     " is not allowed; allowed \"together\" or \"breathing\"");
  }
  if (const auto* v = Find(j, "filling.reuse")) {
    if (!v->is_boolean())
      return Status::InvalidArgument("filling.reuse: expected true or false, got " + EchoJson(*v));
    s.settle_reuse = v->get<bool>();
  }
  if (const auto* v = Find(j, "particles.explicit")) {
    if (!v->is_array())
      return Status::InvalidArgument("particles.explicit: expected a list of particles");
    for (size_t i = 0; i < v->size(); ++i) {
      const auto& p = (*v)[i];
      std::string base = "particles.explicit[" + std::to_string(i) + "]";
      if (!p.is_object()) return Status::InvalidArgument(base + ": expected an object");
      ExplicitParticle ep;
      for (auto it = p.begin(); it != p.end(); ++it) {
        const std::string& k = it.key();
        if (k != "position" && k != "velocity" && k != "angular_velocity") {
          return Status::InvalidArgument(
              base + "." + EchoText(k) +
              ": unknown key; allowed position, velocity, angular_velocity");
        }
      }
      if (!p.contains("position")) return Status::InvalidArgument(base + ".position: missing");
      DRUM_RETURN_IF_ERROR(ReadVec3(p["position"], base + ".position", &ep.position));
      if (p.contains("velocity"))
        DRUM_RETURN_IF_ERROR(ReadVec3(p["velocity"], base + ".velocity", &ep.velocity));
      if (p.contains("angular_velocity")) {
        DRUM_RETURN_IF_ERROR(
            ReadVec3(p["angular_velocity"], base + ".angular_velocity", &ep.angular_velocity));
      }
      s.explicit_particles.push_back(ep);
    }
    if (s.explicit_particles.size() > static_cast<size_t>(kMaxParticles)) {
      return RangeError("particles.explicit",
                        std::to_string(s.explicit_particles.size()) + " particles",
                        "at most " + std::to_string(kMaxParticles));
    }
  }
  DRUM_RETURN_IF_ERROR(ValidateScene(s));
  return s;
}

StatusOr<Scene> SceneFromJsonText(const std::string& text, int max_json_depth) {
  StatusOr<nlohmann::json> j = ParseJsonBounded(text, max_json_depth, "scene");
  if (!j.ok()) return j.status();
  return SceneFromJson(*j);
}

nlohmann::json SceneToJson(const Scene& s) {
  nlohmann::json j;
  Scene copy = s;
  for (const auto& key : NumberKeys()) {
    std::string path(key.path);
    size_t dot = path.find('.');
    j[path.substr(0, dot)][path.substr(dot + 1)] = key.ref(copy);
  }
  j["particles"]["count"] = s.ParticleCount();
  j["particles"]["seed"] = s.seed;
  nlohmann::json list = nlohmann::json::array();
  for (const auto& p : s.explicit_particles) {
    list.push_back({{"position", Vec3Json(p.position)},
                    {"velocity", Vec3Json(p.velocity)},
                    {"angular_velocity", Vec3Json(p.angular_velocity)}});
  }
  j["particles"]["explicit"] = list;
  j["drum"]["omega_rpm"] = s.OmegaRpm();
  j["gravity"] = Vec3Json(s.gravity);
  j["contact"]["wall_calibration"] =
      s.wall_calibration == WallCalibration::kPerContact ? "per_contact" : "single_stiffness";
  j["contact"]["clip_normal_force"] = s.clip_normal_force;
  j["contact"]["wall_sliding_spring"] =
      s.wall_sliding_spring == WallSlidingSpring::kProjected ? "projected" : "unprojected";
  j["vibration"]["mode"] = s.vibration_mode == VibrationMode::kTogether ? "together" : "breathing";
  j["numerics"]["precision"] = s.precision == Precision::kDouble ? "double" : "mixed";
  j["filling"]["reuse"] = s.settle_reuse;
  j["time"]["stop"] = s.stop == StopRule::kLength ? "length" : "decided";
  j["analysis"]["delta_k_min"] = s.delta_k_min_definition;
  return j;
}

Status ApplyStudyProtocol(nlohmann::json* scene_json) {
  nlohmann::json& j = *scene_json;
  if (!j.is_object())
    return Status::InvalidArgument("scene: expected a JSON object, got " + EchoJson(j));
  double t_c = Scene().collision_time;
  if (const auto* v = Find(j, "contact.collision_time")) {
    DRUM_RETURN_IF_ERROR(ReadNumber(*v, "contact.collision_time", &t_c));
  }
  for (const char* section : {"filling", "time", "analysis"}) {
    if (j.contains(section) && !j[section].is_object()) {
      return Status::InvalidArgument(std::string(section) + ": expected a JSON object, got " +
                                     EchoJson(j[section]));
    }
  }
  j["filling"]["pre_rotation_deg"] = 0.0;
  j["time"]["turns"] = 2.0;
  j["time"]["duration"] = 0.0;
  j["time"]["dt"] = t_c / 50.0;
  j["analysis"]["steady_window_start"] = 0.5;
  j["analysis"]["steady_window_end"] = 1.0;
  return Status::Ok();
}

Status ApplySceneOverride(const std::string& assignment, nlohmann::json* scene_json) {
  size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    return Status::InvalidArgument("--set " + EchoText(assignment) + ": expected key.path=value");
  }
  std::string path = assignment.substr(0, eq);
  std::string text = assignment.substr(eq + 1);
  // Depth-limited like every user JSON (engine/bounded_json.h); too deep is an
  // error, not a string.
  DRUM_RETURN_IF_ERROR(CheckJsonDepth(text, kDefaultMaxJsonDepth, "--set " + EchoText(path)));
  nlohmann::json value = nlohmann::json::parse(text, nullptr, false);
  if (value.is_discarded()) value = text;  // a bare word is a string
  if (!scene_json->is_object()) *scene_json = nlohmann::json::object();
  nlohmann::json* node = scene_json;
  size_t start = 0;
  while (true) {
    size_t dot = path.find('.', start);
    std::string part =
        path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (part.empty())
      return Status::InvalidArgument("--set " + EchoText(assignment) + ": empty key in path");
    if (dot == std::string::npos) {
      (*node)[part] = value;
      return Status::Ok();
    }
    nlohmann::json& child = (*node)[part];
    if (!child.is_object()) child = nlohmann::json::object();
    node = &child;
    start = dot + 1;
  }
}

Status ValidateScene(const Scene& s) {
  Scene copy = s;
  for (const auto& key : NumberKeys()) {
    double v = key.ref(copy);
    bool below = key.min_exclusive ? !(v > key.min) : !(v >= key.min);
    if (below || !(v <= key.max)) {
      return RangeError(key.path, FormatNumber(v),
                        RangeText(key.min, key.max, key.min_exclusive, key.unit));
    }
  }
  const double d = s.particle_diameter;
  if (!(s.drum_diameter > 2 * d)) {
    return RangeError("drum.diameter", FormatNumber(s.drum_diameter),
                      "> 2 particles.diameter = " + FormatNumber(2 * d) + " m");
  }
  if (!(s.drum_length > d)) {
    return RangeError("drum.length", FormatNumber(s.drum_length),
                      "> particles.diameter = " + FormatNumber(d) + " m");
  }
  if (!(s.vibration_amplitude <= 0.5 * d)) {
    return RangeError("vibration.amplitude", FormatNumber(s.vibration_amplitude),
                      "[0, particles.diameter/2 = " + FormatNumber(0.5 * d) + "] m");
  }
  if (!(s.omega >= 0 && s.OmegaRpm() <= kMaxOmegaRpm + 1e-9)) {
    return RangeError("drum.omega_rpm", FormatNumber(s.OmegaRpm()), "[0, 120] rpm");
  }
  for (double g : {s.gravity.x, s.gravity.y, s.gravity.z}) {
    if (!(std::abs(g) <= 1000)) {
      return RangeError("gravity",
                        "[" + FormatNumber(s.gravity.x) + ", " + FormatNumber(s.gravity.y) + ", " +
                            FormatNumber(s.gravity.z) + "]",
                        "components in [-1000, 1000] m/s^2");
    }
  }
  if (!(s.duration > 0) && !(s.omega > 0)) {
    return Status::InvalidArgument(
        "time.duration: value 0 is not allowed when drum.omega_rpm is 0 (time.turns needs "
        "rotation); allowed (0, 1e6] s");
  }
  // The rotating phase derived from time.turns must be as bounded as time.duration
  // (a tiny Omega would otherwise give a run of thousands of years).
  constexpr double kMaxRunDuration = 1e6;  // s, the top of time.duration's range
  if (!(s.duration > 0) && !(s.RunDuration() <= kMaxRunDuration)) {
    return RangeError(
        "drum.omega_rpm", FormatNumber(s.OmegaRpm()),
        "0 or [60 time.turns / 1e6 s = " + FormatNumber(s.turns * 60.0 / kMaxRunDuration) +
            ", 120] rpm for time.turns = " + FormatNumber(s.turns) +
            ": the rotating phase would last " + FormatNumber(s.RunDuration()) +
            " s, allowed at most 1e6 s (or set time.duration)");
  }
  if (!(s.sample_interval >= s.dt)) {
    return RangeError("time.sample_interval", FormatNumber(s.sample_interval),
                      "[time.dt = " + FormatNumber(s.dt) + ", 1e4] s");
  }
  if (!(s.steady_window_end > s.steady_window_start)) {
    return RangeError(
        "analysis.steady_window_end", FormatNumber(s.steady_window_end),
        "(analysis.steady_window_start = " + FormatNumber(s.steady_window_start) + ", 1]");
  }
  // Stability of the explicit integrator (docs/science.md section 3). The coefficients are
  // derived quantities: a tiny t_c overflows k_n = m_eff (pi^2 + ln^2 e)/t_c^2, and
  // an infinite k_n would make dt_critical NaN, which must not pass.
  ContactParams cp = DeriveContactParams(s);
  for (const ContactCoefficients* c : {&cp.pair, &cp.wall}) {
    const char* kind = c == &cp.pair ? "particle-particle" : "particle-wall";
    for (double v : {c->k_n, c->eta_n, c->k_t, c->eta_t, c->k_r, c->eta_r}) {
      if (!std::isfinite(v)) {
        return RangeError("contact.collision_time", FormatNumber(s.collision_time),
                          "(0, 1] s with finite contact coefficients; it gives the " +
                              std::string(kind) + " k_n = " + FormatNumber(c->k_n) +
                              " N/m, eta_n = " + FormatNumber(c->eta_n) +
                              " N s/m (k_n = m_eff (pi^2 + ln^2 e)/t_c^2)");
      }
    }
  }
  if (!(cp.dt_critical > 0 && std::isfinite(cp.dt_critical))) {
    return RangeError("contact.collision_time", FormatNumber(s.collision_time),
                      "(0, 1] s with a finite positive stability limit; it gives dt_critical = " +
                          FormatNumber(cp.dt_critical) + " s");
  }
  if (!(s.dt <= cp.dt_critical)) {
    return RangeError("time.dt", FormatNumber(s.dt),
                      "(0, " + FormatNumber(cp.dt_critical) +
                          "] s: the stability limit of a dense bed, set by the " +
                          cp.limiting_mode +
                          " contact (dt/t_c = " + FormatNumber(s.dt / s.collision_time) +
                          ", limit " + FormatNumber(cp.dt_critical / s.collision_time) + " t_c)");
  }
  // Step counts: each interval / dt must be a finite count the engine can hold
  // (a denormal dt made duration/dt infinite and llround gave 1 step).
  const double run_steps = s.RunDuration() / s.dt;
  if (!(run_steps <= kMaxStepCount)) {
    return RangeError("time.dt", FormatNumber(s.dt),
                      "[rotating phase / 1e15 = " + FormatNumber(s.RunDuration() / kMaxStepCount) +
                          ", " + FormatNumber(std::min(cp.dt_critical, 1e-2)) +
                          "] s: the rotating phase of " + FormatNumber(s.RunDuration()) +
                          " s would take " + FormatNumber(run_steps) + " steps (at most 1e15)");
  }
  if (!(s.sample_interval / s.dt <= kMaxStepCount)) {
    return RangeError("time.sample_interval", FormatNumber(s.sample_interval),
                      "[time.dt = " + FormatNumber(s.dt) + ", min(1e4, 1e15 time.dt = " +
                          FormatNumber(kMaxStepCount * s.dt) + ")] s");
  }
  if (s.snapshot_interval != 0 &&
      !(s.snapshot_interval >= s.dt && s.snapshot_interval / s.dt <= kMaxStepCount)) {
    return RangeError("output.snapshot_interval", FormatNumber(s.snapshot_interval),
                      "0 or [time.dt = " + FormatNumber(s.dt) + ", min(1e6, 1e15 time.dt = " +
                          FormatNumber(kMaxStepCount * s.dt) + ")] s");
  }
  if (s.explicit_particles.empty()) {
    // Settling steps, its energy checks every 0.01 s and from 0.05 s (engine/filling.cc).
    const double settle_steps = std::max(s.settle_max_time, 0.05) / s.dt;
    if (!(settle_steps <= kMaxStepCount)) {
      return RangeError("time.dt", FormatNumber(s.dt),
                        "[max(filling.settle_max_time, 0.05 s) / 1e15 = " +
                            FormatNumber(std::max(s.settle_max_time, 0.05) / kMaxStepCount) +
                            ", 0.01] s for a filled bed: settling would take " +
                            FormatNumber(settle_steps) + " steps (at most 1e15)");
    }
  }
  if (!((s.vibration_floor_transient + s.vibration_floor_time) / s.dt <= kMaxStepCount)) {
    return RangeError(
        "analysis.vibration_floor_time", FormatNumber(s.vibration_floor_time),
        "[0, 1e15 time.dt - analysis.vibration_floor_transient] s: the vibration floor probe would "
        "take " +
            FormatNumber((s.vibration_floor_transient + s.vibration_floor_time) / s.dt) + " steps");
  }
  if (s.vibration_amplitude > 0 && !(s.vibration_frequency * s.dt <= 0.05)) {
    return RangeError("vibration.frequency", FormatNumber(s.vibration_frequency),
                      "[0, 0.05/time.dt = " + FormatNumber(0.05 / s.dt) +
                          "] Hz (at least 20 steps per vibration period)");
  }
  const double drum_volume =
      std::numbers::pi * 0.25 * s.drum_diameter * s.drum_diameter * s.drum_length;
  const double particle_volume = std::numbers::pi * d * d * d / 6.0;
  if (s.explicit_particles.empty()) {
    const double fill = s.particle_count * particle_volume / drum_volume;
    if (!(fill <= kMaxFillFraction)) {
      return RangeError("particles.count", std::to_string(s.particle_count),
                        "[1, " +
                            std::to_string(static_cast<int64_t>(kMaxFillFraction * drum_volume /
                                                                particle_volume)) +
                            "] for this drum (fill fraction " + FormatNumber(fill) + " > " +
                            FormatNumber(kMaxFillFraction) + ")");
    }
  }
  // Explicit particles: inside the drum and not overlapping (refused, pair named).
  const double r = s.ParticleRadius();
  const double R = 0.5 * s.drum_diameter, half_l = 0.5 * s.drum_length;
  const auto& ps = s.explicit_particles;
  // Overlaps up to 5% of d are accepted as pre-loaded contacts (a settled or
  // flowing bed from particles.csv has up to about 2%); larger are refused.
  const double tolerance = kMaxExplicitOverlapFraction * d;
  for (size_t i = 0; i < ps.size(); ++i) {
    const Vec3 p = ps[i].position;
    const double rho = std::sqrt(p.y * p.y + p.z * p.z);
    if (!(rho + r <= R + tolerance && std::abs(p.x) + r <= half_l + tolerance)) {
      return Status::InvalidArgument(
          "particles.explicit[" + std::to_string(i) + "].position: [" + FormatNumber(p.x) + ", " +
          FormatNumber(p.y) + ", " + FormatNumber(p.z) +
          "] m puts the particle outside the drum; allowed "
          "sqrt(y^2+z^2) <= drum.diameter/2 - r and |x| <= drum.length/2 - r (to within 5% of d)");
    }
  }
  return CheckExplicitOverlaps(s);
}

namespace {

// Integer coordinates of a cell of the overlap hash.
struct CellKey {
  int64_t x, y, z;
  bool operator==(const CellKey&) const = default;
};
struct CellKeyHash {
  size_t operator()(const CellKey& k) const {
    // splitmix64 finaliser over a combination of the three coordinates.
    uint64_t h = static_cast<uint64_t>(k.x) * 0x9E3779B97F4A7C15ULL ^
                 static_cast<uint64_t>(k.y) * 0xC2B2AE3D27D4EB4FULL ^
                 static_cast<uint64_t>(k.z) * 0x165667B19E3779F9ULL;
    h ^= h >> 30;
    h *= 0xBF58476D1CE4E5B9ULL;
    h ^= h >> 27;
    h *= 0x94D049BB133111EBULL;
    h ^= h >> 31;
    return static_cast<size_t>(h);
  }
};

}  // namespace

Status CheckExplicitOverlaps(const Scene& s, int64_t* comparisons) {
  // Cells of one diameter: a pair closer than d lies in the same or adjacent
  // cells. Particles are inserted in index order and each new particle k is
  // tested against those already in its 27 cells; until the first overlap all
  // inserted particles are pairwise >= 0.95 d apart, so a cell holds at most a
  // few of them and the work is O(N) expected for any placement (the former
  // sort-and-sweep on x was O(N^2) for grains in one plane x = const).
  // Reports the overlapping pair with the smallest k, then the smallest i.
  const auto& ps = s.explicit_particles;
  const double d = s.particle_diameter;
  const double tolerance = kMaxExplicitOverlapFraction * d;
  int64_t tests = 0;
  std::unordered_map<CellKey, int32_t, CellKeyHash> head;  // cell -> last particle inserted
  head.reserve(ps.size());
  std::vector<int32_t> next(ps.size(), -1);  // particle -> previous particle in its cell
  auto coord = [d](double v) {
    // Inside the drum (<= 100 m, d >= 1e-6 m) |v/d| <= ~1e8; clamp anything else
    // (and NaN) so the conversion is defined: clamped cells only cost extra tests.
    const double c = std::floor(v / d);
    if (!(c > -1e15)) return int64_t{-1'000'000'000'000'000};
    if (!(c < 1e15)) return int64_t{1'000'000'000'000'000};
    return static_cast<int64_t>(c);
  };
  auto cell_of = [&coord](const Vec3& p) { return CellKey{coord(p.x), coord(p.y), coord(p.z)}; };
  for (size_t k = 0; k < ps.size(); ++k) {
    const Vec3 pk = ps[k].position;
    const CellKey c = cell_of(pk);
    size_t worst = ps.size();
    double worst_gap = 0;
    for (int64_t dz = -1; dz <= 1; ++dz) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dx = -1; dx <= 1; ++dx) {
          auto it = head.find(CellKey{c.x + dx, c.y + dy, c.z + dz});
          if (it == head.end()) continue;
          for (int32_t i = it->second; i >= 0; i = next[i]) {
            ++tests;
            const double gap = Norm(ps[i].position - pk) - d;
            if (gap < -tolerance && static_cast<size_t>(i) < worst) {
              worst = static_cast<size_t>(i);
              worst_gap = gap;
            }
          }
        }
      }
    }
    if (worst < ps.size()) {
      if (comparisons != nullptr) *comparisons = tests;
      return Status::InvalidArgument(
          "particles.explicit[" + std::to_string(worst) + "] and particles.explicit[" +
          std::to_string(k) + "] overlap by " + FormatNumber(-worst_gap) + " m; allowed at most " +
          FormatNumber(tolerance) + " m (5% of particles.diameter) at the start");
    }
    auto [it, inserted] = head.try_emplace(c, static_cast<int32_t>(k));
    if (!inserted) {
      next[k] = it->second;
      it->second = static_cast<int32_t>(k);
    }
  }
  if (comparisons != nullptr) *comparisons = tests;
  return Status::Ok();
}

}  // namespace drum::engine
