#include <cmath>
#include <string>

#include "engine/bounded_json.h"
#include "engine/scene.h"
#include "engine/scene_keys.h"

namespace drum::engine {

using scene_keys::CheckUnknownKeys;
using scene_keys::Find;
using scene_keys::kMaxOmegaRpm;
using scene_keys::kMaxParticles;
using scene_keys::kRpmToRadPerSecond;
using scene_keys::NumberKeys;
using scene_keys::RangeError;
using scene_keys::RangeText;
using scene_keys::ReadNumber;
using scene_keys::ReadVec3;

namespace {

nlohmann::json Vec3Json(Vec3 v) { return nlohmann::json::array({v.x, v.y, v.z}); }

// The numeric keys of the table, each checked to be a finite number (its range
// is ValidateScene's).
Status ReadNumberKeys(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

// particles.count and particles.seed: integers.
Status ReadCountAndSeed(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

// drum.omega_rpm (stored in rad/s) and gravity.
Status ReadMotion(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

// contact.wall_calibration, time.stop and analysis.delta_k_min: named choices.
Status ReadCalibrationAndStop(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

// The switches: contact.clip_normal_force, contact.wall_sliding_spring,
// numerics.precision, vibration.mode, filling.reuse.
Status ReadSwitches(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

// particles.explicit: objects with a position and optional velocities.
Status ReadExplicitParticles(const nlohmann::json& j, Scene* scene) {
  Scene& s = *scene;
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
  return Status::Ok();
}

}  // namespace

StatusOr<Scene> SceneFromJson(const nlohmann::json& j) {
  DRUM_RETURN_IF_ERROR(CheckUnknownKeys(j, ""));
  Scene s;
  for (Status (*read)(const nlohmann::json&, Scene*) :
       {ReadNumberKeys, ReadCountAndSeed, ReadMotion, ReadCalibrationAndStop, ReadSwitches,
        ReadExplicitParticles}) {
    DRUM_RETURN_IF_ERROR(read(j, &s));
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

}  // namespace drum::engine
