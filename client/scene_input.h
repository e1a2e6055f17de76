// Shared by `drumsim run` and `drumsim submit`: builds a scene JSON object
// from an optional --scene FILE and --set key.path=value overrides.
#ifndef DRUM_CLIENT_SCENE_INPUT_H_
#define DRUM_CLIENT_SCENE_INPUT_H_

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"

namespace drum::client {

// Scene files larger than this are refused without reading further (so
// --scene /dev/zero ends at once): 64 MiB holds ~700,000 explicit particles.
inline constexpr size_t kMaxSceneFileBytes = size_t{64} << 20;

// Reads FILE (if non-empty) as a JSON object, at most kMaxSceneFileBytes and
// nested at most engine::kDefaultMaxJsonDepth deep (engine/bounded_json.h), and
// applies each override in order, then the preset ("" none, "study":
// engine::ApplyStudyProtocol, whose keys win over the file and the overrides).
// INVALID_ARGUMENT naming the file (and the cap), the assignment or the preset
// on failure; a file that cannot be opened is a FileError (exit 1).
StatusOr<nlohmann::json> LoadSceneJson(const std::string& scene_file,
                                       const std::vector<std::string>& overrides,
                                       const std::string& preset = "");

// The local commands' settled-bed cache: $XDG_CACHE_HOME/drumsim/beds, else
// ~/.cache/drumsim/beds, else /tmp/drumsim-beds.
std::string DefaultBedCache();

// The --preset option's help text (run, submit, scene check, vibration-response).
inline constexpr const char* kScenePresetHelp =
    "study: the study's protocol, overriding the scene file and --set for these keys: a level "
    "settled bed without pre-rotation, two whole turns at dt = t_c/50, steady window [0.5, 1]";

}  // namespace drum::client

#endif  // DRUM_CLIENT_SCENE_INPUT_H_
