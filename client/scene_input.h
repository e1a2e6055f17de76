// Shared by `drumsim run` and `drumsim submit`: builds a scene JSON object
// from an optional --scene FILE and --set key.path=value overrides.
#ifndef DRUM_CLIENT_SCENE_INPUT_H_
#define DRUM_CLIENT_SCENE_INPUT_H_

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.h"

namespace drum::client {

// Reads FILE (if non-empty) as a JSON object and applies each override in
// order. INVALID_ARGUMENT naming the file or the assignment on failure.
StatusOr<nlohmann::json> LoadSceneJson(const std::string& scene_file,
                                       const std::vector<std::string>& overrides);

}  // namespace drum::client

#endif  // DRUM_CLIENT_SCENE_INPUT_H_
