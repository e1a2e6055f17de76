// Conversion between the proto Scene (drum.v1.Scene) and the JSON form of a scene
// (docs/scene.md), which is the one place scenes are validated
// (drum::engine::SceneFromJson).
//
// The proto mirrors the JSON key for key: a field's name is its JSON key, section
// messages are JSON objects, Vector3 is [x, y, z], enums are their value names
// without the type prefix in lower case (WALL_CALIBRATION_PER_CONTACT ->
// "per_contact"). The conversion walks the descriptors, so a key added to both the
// JSON and the proto needs no code here; tests/convert/scene_conversion_test.cc
// checks that every key of the resolved JSON has its proto field.
#ifndef DRUM_CONVERT_SCENE_CONVERSION_H_
#define DRUM_CONVERT_SCENE_CONVERSION_H_

#include <nlohmann/json.hpp>
#include <string>

#include "base/status.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/cost_limits.h"

namespace drum::server {

// The JSON object holding exactly the fields set in `scene` (unset = absent, so the
// engine applies its defaults). Never fails: values are checked by SceneFromJson.
nlohmann::json SceneProtoToJson(const drum::v1::Scene& scene);

// The inverse, for a JSON scene with known keys and well-typed values (e.g. the
// output of SceneToJson). INVALID_ARGUMENT naming the key path for an unknown key
// or a value of the wrong type.
Status SceneJsonToProto(const nlohmann::json& json, drum::v1::Scene* scene);

// Resolves the scene of a CreateRun request: the structured scene, or scene_json,
// or (neither) the paper's scene. Validates it and returns the fully resolved JSON
// (engine SceneToJson, every key present). INVALID_ARGUMENT names the key path,
// the value and the allowed range. scene_json is parsed with limits.max_json_depth
// (engine/bounded_json.h); the resolved scene must pass engine::CheckSceneCost
// (RESOURCE_EXHAUSTED naming the limit and its drumsimd flag).
StatusOr<nlohmann::json> ResolveRequestScene(const drum::v1::CreateRunRequest& request,
                                             const engine::CostLimits& limits = {});

}  // namespace drum::server

#endif  // DRUM_CONVERT_SCENE_CONVERSION_H_
