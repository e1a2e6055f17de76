#include <string>

#include "engine/bounded_json.h"
#include "engine/scene.h"

namespace drum::engine {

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

}  // namespace drum::engine
