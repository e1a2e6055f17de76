#include "engine/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <numbers>
#include <set>
#include <sstream>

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
      {"particles.diameter", "m", 1e-6, 1.0, false, [](Scene& s) -> double& { return s.particle_diameter; }},
      {"particles.density", "kg/m^3", 1.0, 1e5, false, [](Scene& s) -> double& { return s.particle_density; }},
      {"drum.diameter", "m", 0.0, 100.0, true, [](Scene& s) -> double& { return s.drum_diameter; }},
      {"drum.length", "m", 0.0, 100.0, true, [](Scene& s) -> double& { return s.drum_length; }},
      {"vibration.amplitude", "m", 0.0, 1e-3, false, [](Scene& s) -> double& { return s.vibration_amplitude; }},
      {"vibration.frequency", "Hz", 0.0, 1e4, false, [](Scene& s) -> double& { return s.vibration_frequency; }},
      {"contact.collision_time", "s", 0.0, 1.0, true, [](Scene& s) -> double& { return s.collision_time; }},
      {"contact.restitution", "1", 0.0, 1.0, true, [](Scene& s) -> double& { return s.restitution; }},
      {"contact.sliding_friction_particle", "1", 0.0, 10.0, false, [](Scene& s) -> double& { return s.sliding_friction_particle; }},
      {"contact.sliding_friction_wall", "1", 0.0, 10.0, false, [](Scene& s) -> double& { return s.sliding_friction_wall; }},
      {"contact.rolling_friction_particle", "1", 0.0, 10.0, false, [](Scene& s) -> double& { return s.rolling_friction_particle; }},
      {"contact.rolling_friction_wall", "1", 0.0, 10.0, false, [](Scene& s) -> double& { return s.rolling_friction_wall; }},
      {"contact.tangential_stiffness_ratio", "1", 0.0, 10.0, true, [](Scene& s) -> double& { return s.tangential_stiffness_ratio; }},
      {"contact.rolling_stiffness_ratio", "1", 0.0, 10.0, true, [](Scene& s) -> double& { return s.rolling_stiffness_ratio; }},
      {"time.dt", "s", 0.0, 1e-2, true, [](Scene& s) -> double& { return s.dt; }},
      {"time.turns", "turns", 0.0, 1e4, true, [](Scene& s) -> double& { return s.turns; }},
      {"time.duration", "s", 0.0, 1e6, false, [](Scene& s) -> double& { return s.duration; }},
      {"time.sample_interval", "s", 0.0, 1e4, true, [](Scene& s) -> double& { return s.sample_interval; }},
      {"filling.settle_max_time", "s", 0.0, 1e3, false, [](Scene& s) -> double& { return s.settle_max_time; }},
      {"filling.settle_kinetic_per_particle", "m g d", 0.0, 1.0, true, [](Scene& s) -> double& { return s.settle_kinetic_per_particle; }},
      {"filling.pre_rotation_deg", "deg", 0.0, 90.0, false, [](Scene& s) -> double& { return s.pre_rotation_deg; }},
      {"analysis.steady_window_start", "fraction of the run", 0.0, 1.0, false, [](Scene& s) -> double& { return s.steady_window_start; }},
      {"analysis.steady_window_end", "fraction of the run", 0.0, 1.0, true, [](Scene& s) -> double& { return s.steady_window_end; }},
      {"numerics.skin_fraction", "d", 0.01, 1.0, false, [](Scene& s) -> double& { return s.skin_fraction; }},
      {"numerics.max_energy_factor", "1", 1.0, 1e12, false, [](Scene& s) -> double& { return s.max_energy_factor; }},
      {"output.snapshot_interval", "s", 0.0, 1e6, false, [](Scene& s) -> double& { return s.snapshot_interval; }},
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
    return Status::InvalidArgument(path + ": expected a number, got " + v.dump());
  }
  *out = v.get<double>();
  if (!std::isfinite(*out)) return Status::InvalidArgument(path + ": value is not finite");
  return Status::Ok();
}

Status ReadVec3(const nlohmann::json& v, const std::string& path, Vec3* out) {
  if (!v.is_array() || v.size() != 3) {
    return Status::InvalidArgument(path + ": expected an array of 3 numbers, got " + v.dump());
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
    std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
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
    for (const char* s : {"particles.count", "particles.seed", "particles.explicit", "drum.omega_rpm",
                          "contact.wall_calibration", "contact.clip_normal_force", "gravity",
                          "filling.reuse"}) {
      p.insert(s);
    }
    return p;
  }();
  return paths;
}

Status CheckUnknownKeys(const nlohmann::json& node, const std::string& prefix) {
  if (!node.is_object()) {
    return Status::InvalidArgument((prefix.empty() ? std::string("scene") : prefix) +
                                   ": expected a JSON object, got " + node.dump());
  }
  const auto& known = KnownLeafPaths();
  for (auto it = node.begin(); it != node.end(); ++it) {
    std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (known.count(path)) continue;
    bool is_section = false;
    for (const auto& k : known) {
      if (k.rfind(path + ".", 0) == 0) { is_section = true; break; }
    }
    if (!is_section) return Status::InvalidArgument(path + ": unknown scene key");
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

Scene PaperScene() { return Scene(); }

StatusOr<Scene> SceneFromJson(const nlohmann::json& j) {
  DRUM_RETURN_IF_ERROR(CheckUnknownKeys(j, ""));
  Scene s;
  for (const auto& key : NumberKeys()) {
    if (const auto* v = Find(j, key.path)) {
      if (!v->is_number()) {
        return Status::InvalidArgument(std::string(key.path) + ": expected a number in " +
                                       RangeText(key.min, key.max, key.min_exclusive, key.unit) + ", got " +
                                       v->dump());
      }
      DRUM_RETURN_IF_ERROR(ReadNumber(*v, key.path, &key.ref(s)));
    }
  }
  if (const auto* v = Find(j, "particles.count")) {
    if (!v->is_number_integer() && !(v->is_number() && std::floor(v->get<double>()) == v->get<double>())) {
      return Status::InvalidArgument("particles.count: expected an integer, got " + v->dump());
    }
    double c = v->get<double>();
    if (c < 1 || c > kMaxParticles) {
      return RangeError("particles.count", v->dump(), "[1, " + std::to_string(kMaxParticles) + "]");
    }
    s.particle_count = static_cast<int64_t>(c);
  }
  if (const auto* v = Find(j, "particles.seed")) {
    if (!v->is_number_integer() || (v->is_number_integer() && !v->is_number_unsigned() && v->get<int64_t>() < 0)) {
      return Status::InvalidArgument("particles.seed: expected a non-negative integer, got " + v->dump());
    }
    s.seed = v->get<uint64_t>();
  }
  if (const auto* v = Find(j, "drum.omega_rpm")) {
    double rpm;
    DRUM_RETURN_IF_ERROR(ReadNumber(*v, "drum.omega_rpm", &rpm));
    if (rpm < 0 || rpm > kMaxOmegaRpm) {
      return RangeError("drum.omega_rpm", FormatNumber(rpm), "[0, " + FormatNumber(kMaxOmegaRpm) + "] rpm");
    }
    s.omega = rpm * kRpmToRadPerSecond;
  }
  if (const auto* v = Find(j, "gravity")) DRUM_RETURN_IF_ERROR(ReadVec3(*v, "gravity", &s.gravity));
  if (const auto* v = Find(j, "contact.wall_calibration")) {
    if (*v == "per_contact") s.wall_calibration = WallCalibration::kPerContact;
    else if (*v == "single_stiffness") s.wall_calibration = WallCalibration::kSingleStiffness;
    else return Status::InvalidArgument("contact.wall_calibration: value " + v->dump() +
                                        " is not allowed; allowed \"per_contact\" or \"single_stiffness\"");
  }
  if (const auto* v = Find(j, "contact.clip_normal_force")) {
    if (!v->is_boolean()) return Status::InvalidArgument("contact.clip_normal_force: expected true or false, got " + v->dump());
    s.clip_normal_force = v->get<bool>();
  }
  if (const auto* v = Find(j, "filling.reuse")) {
    if (!v->is_boolean()) return Status::InvalidArgument("filling.reuse: expected true or false, got " + v->dump());
    s.settle_reuse = v->get<bool>();
  }
  if (const auto* v = Find(j, "particles.explicit")) {
    if (!v->is_array()) return Status::InvalidArgument("particles.explicit: expected a list of particles");
    for (size_t i = 0; i < v->size(); ++i) {
      const auto& p = (*v)[i];
      std::string base = "particles.explicit[" + std::to_string(i) + "]";
      if (!p.is_object()) return Status::InvalidArgument(base + ": expected an object");
      ExplicitParticle ep;
      for (auto it = p.begin(); it != p.end(); ++it) {
        const std::string& k = it.key();
        if (k != "position" && k != "velocity" && k != "angular_velocity") {
          return Status::InvalidArgument(base + "." + k + ": unknown key; allowed position, velocity, angular_velocity");
        }
      }
      if (!p.contains("position")) return Status::InvalidArgument(base + ".position: missing");
      DRUM_RETURN_IF_ERROR(ReadVec3(p["position"], base + ".position", &ep.position));
      if (p.contains("velocity")) DRUM_RETURN_IF_ERROR(ReadVec3(p["velocity"], base + ".velocity", &ep.velocity));
      if (p.contains("angular_velocity")) {
        DRUM_RETURN_IF_ERROR(ReadVec3(p["angular_velocity"], base + ".angular_velocity", &ep.angular_velocity));
      }
      s.explicit_particles.push_back(ep);
    }
    if (s.explicit_particles.size() > static_cast<size_t>(kMaxParticles)) {
      return RangeError("particles.explicit", std::to_string(s.explicit_particles.size()) + " particles",
                        "at most " + std::to_string(kMaxParticles));
    }
  }
  DRUM_RETURN_IF_ERROR(ValidateScene(s));
  return s;
}

StatusOr<Scene> SceneFromJsonText(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::InvalidArgument("scene: not valid JSON");
  return SceneFromJson(j);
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
  j["filling"]["reuse"] = s.settle_reuse;
  return j;
}

Status ApplySceneOverride(const std::string& assignment, nlohmann::json* scene_json) {
  size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    return Status::InvalidArgument("--set " + assignment + ": expected key.path=value");
  }
  std::string path = assignment.substr(0, eq);
  std::string text = assignment.substr(eq + 1);
  nlohmann::json value = nlohmann::json::parse(text, nullptr, false);
  if (value.is_discarded()) value = text;  // a bare word is a string
  if (!scene_json->is_object()) *scene_json = nlohmann::json::object();
  nlohmann::json* node = scene_json;
  size_t start = 0;
  while (true) {
    size_t dot = path.find('.', start);
    std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (part.empty()) return Status::InvalidArgument("--set " + assignment + ": empty key in path");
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
      return RangeError(key.path, FormatNumber(v), RangeText(key.min, key.max, key.min_exclusive, key.unit));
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
  if (s.vibration_amplitude > 0.5 * d) {
    return RangeError("vibration.amplitude", FormatNumber(s.vibration_amplitude),
                      "[0, particles.diameter/2 = " + FormatNumber(0.5 * d) + "] m");
  }
  if (s.omega < 0 || s.OmegaRpm() > kMaxOmegaRpm + 1e-9) {
    return RangeError("drum.omega_rpm", FormatNumber(s.OmegaRpm()), "[0, 120] rpm");
  }
  for (double g : {s.gravity.x, s.gravity.y, s.gravity.z}) {
    if (!(std::abs(g) <= 1000)) {
      return RangeError("gravity", "[" + FormatNumber(s.gravity.x) + ", " + FormatNumber(s.gravity.y) +
                        ", " + FormatNumber(s.gravity.z) + "]", "components in [-1000, 1000] m/s^2");
    }
  }
  if (s.duration <= 0 && s.omega <= 0) {
    return Status::InvalidArgument(
        "time.duration: value 0 is not allowed when drum.omega_rpm is 0 (time.turns needs "
        "rotation); allowed (0, 1e6] s");
  }
  if (s.sample_interval < s.dt) {
    return RangeError("time.sample_interval", FormatNumber(s.sample_interval),
                      "[time.dt = " + FormatNumber(s.dt) + ", 1e4] s");
  }
  if (s.steady_window_end <= s.steady_window_start) {
    return RangeError("analysis.steady_window_end", FormatNumber(s.steady_window_end),
                      "(analysis.steady_window_start = " + FormatNumber(s.steady_window_start) + ", 1]");
  }
  // Stability of the explicit integrator (SCIENCE.md s.3).
  ContactParams cp = DeriveContactParams(s);
  if (s.dt > cp.dt_critical) {
    return RangeError("time.dt", FormatNumber(s.dt),
                      "(0, " + FormatNumber(cp.dt_critical) + "] s: the stability limit of a dense bed, set by the " +
                      cp.limiting_mode + " contact (dt/t_c = " + FormatNumber(s.dt / s.collision_time) +
                      ", limit " + FormatNumber(cp.dt_critical / s.collision_time) + " t_c)");
  }
  if (s.vibration_amplitude > 0 && s.vibration_frequency * s.dt > 0.05) {
    return RangeError("vibration.frequency", FormatNumber(s.vibration_frequency),
                      "[0, 0.05/time.dt = " + FormatNumber(0.05 / s.dt) +
                      "] Hz (at least 20 steps per vibration period)");
  }
  const double drum_volume = std::numbers::pi * 0.25 * s.drum_diameter * s.drum_diameter * s.drum_length;
  const double particle_volume = std::numbers::pi * d * d * d / 6.0;
  if (s.explicit_particles.empty()) {
    const double fill = s.particle_count * particle_volume / drum_volume;
    if (fill > kMaxFillFraction) {
      return RangeError("particles.count", std::to_string(s.particle_count),
                        "[1, " + std::to_string(static_cast<int64_t>(kMaxFillFraction * drum_volume / particle_volume)) +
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
    if (rho + r > R + tolerance || std::abs(p.x) + r > half_l + tolerance) {
      return Status::InvalidArgument(
          "particles.explicit[" + std::to_string(i) + "].position: [" + FormatNumber(p.x) + ", " +
          FormatNumber(p.y) + ", " + FormatNumber(p.z) + "] m puts the particle outside the drum; allowed "
          "sqrt(y^2+z^2) <= drum.diameter/2 - r and |x| <= drum.length/2 - r (to within 5% of d)");
    }
  }
  // Sort-and-sweep on x: O(N log N + overlaps).
  std::vector<size_t> order(ps.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return ps[a].position.x < ps[b].position.x; });
  for (size_t a = 0; a < order.size(); ++a) {
    for (size_t b = a + 1; b < order.size(); ++b) {
      const Vec3 pa = ps[order[a]].position, pb = ps[order[b]].position;
      if (pb.x - pa.x >= d) break;
      const double gap = Norm(pa - pb) - d;
      if (gap < -tolerance) {
        size_t i = std::min(order[a], order[b]), k = std::max(order[a], order[b]);
        return Status::InvalidArgument(
            "particles.explicit[" + std::to_string(i) + "] and particles.explicit[" + std::to_string(k) +
            "] overlap by " + FormatNumber(-gap) + " m; allowed at most " +
            FormatNumber(tolerance) + " m (5% of particles.diameter) at the start");
      }
    }
  }
  return Status::Ok();
}

}  // namespace drum::engine
