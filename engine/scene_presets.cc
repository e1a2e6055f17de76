#include <string>

#include "engine/bounded_json.h"
#include "engine/scene.h"
#include "engine/scene_keys.h"

namespace drum::engine {

using scene_keys::Find;
using scene_keys::ReadNumber;

Scene PaperScene() { return Scene(); }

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

}  // namespace drum::engine
