// Shared by `drumsim run` and `drumsim submit`: builds a scene JSON object
// from an optional --scene FILE and --set key.path=value overrides.
#ifndef DRUM_CLIENT_SCENE_INPUT_H_
#define DRUM_CLIENT_SCENE_INPUT_H_

#include <cstddef>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.h"

namespace drum::client {

// Scene files larger than this are refused without reading further (so
// --scene /dev/zero ends at once): 64 MiB holds ~700,000 explicit particles.
inline constexpr size_t kMaxSceneFileBytes = size_t{64} << 20;

// Reads FILE (if non-empty) as a JSON object, at most kMaxSceneFileBytes and
// nested at most engine::kDefaultMaxJsonDepth deep (engine/bounded_json.h), and
// applies each override in order. INVALID_ARGUMENT naming the file (and the cap)
// or the assignment on failure.
StatusOr<nlohmann::json> LoadSceneJson(const std::string& scene_file,
                                       const std::vector<std::string>& overrides);

}  // namespace drum::client

#endif  // DRUM_CLIENT_SCENE_INPUT_H_
