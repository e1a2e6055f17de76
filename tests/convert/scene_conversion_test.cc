#include "convert/scene_conversion.h"

#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "engine/scene.h"

namespace drum::server {
namespace {

// Every leaf key path of a JSON object ("drum.omega_rpm", "gravity", ...).
void LeafPaths(const nlohmann::json& j, const std::string& prefix, std::vector<std::string>* out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      LeafPaths(*it, path, out);
    } else {
      out->push_back(path);
    }
  }
}

TEST(SceneConversionTest, EveryResolvedSceneKeyHasItsProtoField) {
  // The resolved paper scene names every key the engine knows; each must convert
  // to the proto and back unchanged, so the proto mirrors the JSON completely.
  nlohmann::json paper = engine::SceneToJson(engine::PaperScene());
  paper["particles"]["explicit"] = nlohmann::json::array({{{"position", {0.0, 0.0, -0.02}},
                                                           {"velocity", {0.1, 0.0, 0.0}},
                                                           {"angular_velocity", {0.0, 1.0, 0.0}}}});
  drum::v1::Scene proto;
  Status s = SceneJsonToProto(paper, &proto);
  ASSERT_TRUE(s.ok()) << s.ToString();
  nlohmann::json back = SceneProtoToJson(proto);
  std::vector<std::string> paths;
  LeafPaths(paper, "", &paths);
  EXPECT_GE(paths.size(), 30u);
  for (const auto& path : paths) {
    std::string pointer = "/" + path;
    for (char& c : pointer) {
      if (c == '.') c = '/';
    }
    nlohmann::json::json_pointer ptr(pointer);
    ASSERT_TRUE(back.contains(ptr)) << path << " is missing from the proto";
  }
  EXPECT_EQ(back, paper);
}

TEST(SceneConversionTest, UnsetFieldsStayAbsent) {
  drum::v1::Scene proto;
  proto.mutable_drum()->set_omega_rpm(20);
  proto.mutable_time()->set_duration(0.0);  // set to zero: present
  nlohmann::json j = SceneProtoToJson(proto);
  EXPECT_EQ(j,
            nlohmann::json::parse(R"({"drum": {"omega_rpm": 20.0}, "time": {"duration": 0.0}})"));
  EXPECT_EQ(SceneProtoToJson(drum::v1::Scene()), nlohmann::json::object());
}

TEST(SceneConversionTest, EnumsUseTheJsonNames) {
  drum::v1::Scene proto;
  proto.mutable_contact()->set_wall_calibration(drum::v1::WALL_CALIBRATION_SINGLE_STIFFNESS);
  EXPECT_EQ(SceneProtoToJson(proto)["contact"]["wall_calibration"], "single_stiffness");
}

TEST(SceneConversionTest, ResolveValidatesWithKeyPaths) {
  const struct {
    std::function<void(drum::v1::CreateRunRequest*)> set;
    std::string path;
  } cases[] = {
      {[](auto* r) { r->mutable_scene()->mutable_drum()->set_omega_rpm(500); }, "drum.omega_rpm"},
      {[](auto* r) { r->mutable_scene()->mutable_contact()->set_restitution(1.5); },
       "contact.restitution"},
      {[](auto* r) { r->mutable_scene()->mutable_particles()->set_count(0); }, "particles.count"},
      {[](auto* r) { r->mutable_scene()->mutable_time()->set_dt(0.5); }, "time.dt"},
      {[](auto* r) {
         r->mutable_scene()->mutable_contact()->set_wall_calibration(
             drum::v1::WALL_CALIBRATION_UNSPECIFIED);
       },
       "contact.wall_calibration"},
      {[](auto* r) { r->set_scene_json(R"({"drum": {"colour": "red"}})"); }, "drum.colour"},
      {[](auto* r) { r->set_scene_json("{not json"); }, "scene_json"},
  };
  for (const auto& c : cases) {
    drum::v1::CreateRunRequest request;
    c.set(&request);
    StatusOr<nlohmann::json> resolved = ResolveRequestScene(request);
    ASSERT_FALSE(resolved.ok()) << c.path;
    EXPECT_EQ(resolved.status().code(), StatusCode::kInvalidArgument) << c.path;
    EXPECT_NE(resolved.status().message().find(c.path), std::string::npos)
        << "expected " << c.path << " in: " << resolved.status().message();
  }
}

TEST(SceneConversionTest, ResolveFillsDefaults) {
  drum::v1::CreateRunRequest request;
  request.mutable_scene()->mutable_drum()->set_omega_rpm(20);
  StatusOr<nlohmann::json> resolved = ResolveRequestScene(request);
  ASSERT_TRUE(resolved.ok()) << resolved.status().ToString();
  EXPECT_DOUBLE_EQ((*resolved)["drum"]["omega_rpm"].get<double>(), 20.0);
  EXPECT_DOUBLE_EQ((*resolved)["drum"]["diameter"].get<double>(),
                   engine::PaperScene().drum_diameter);
  // No scene at all: the paper's.
  StatusOr<nlohmann::json> paper = ResolveRequestScene(drum::v1::CreateRunRequest());
  ASSERT_TRUE(paper.ok());
  EXPECT_EQ(*paper, engine::SceneToJson(engine::PaperScene()));
}

}  // namespace
}  // namespace drum::server
