#include "client/scene_input.h"

#include <fstream>
#include <sstream>

#include "engine/scene.h"

namespace drum::client {

StatusOr<nlohmann::json> LoadSceneJson(const std::string& scene_file,
                                       const std::vector<std::string>& overrides) {
  nlohmann::json j = nlohmann::json::object();
  if (!scene_file.empty()) {
    std::ifstream in(scene_file);
    if (!in) return Status::InvalidArgument("--scene " + scene_file + ": cannot open the file");
    std::stringstream ss;
    ss << in.rdbuf();
    j = nlohmann::json::parse(ss.str(), nullptr, false);
    if (j.is_discarded() || !j.is_object()) {
      return Status::InvalidArgument("--scene " + scene_file + ": not a JSON object");
    }
  }
  for (const std::string& o : overrides) {
    DRUM_RETURN_IF_ERROR(engine::ApplySceneOverride(o, &j));
  }
  return j;
}

}  // namespace drum::client
