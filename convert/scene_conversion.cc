#include "convert/scene_conversion.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <cctype>
#include <string>
#include <utility>

#include "engine/bounded_json.h"
#include "engine/scene.h"

namespace drum::server {

namespace {

using google::protobuf::Descriptor;
using google::protobuf::EnumDescriptor;
using google::protobuf::EnumValueDescriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

bool IsVector3(const Descriptor* d) { return d == drum::v1::Vector3::descriptor(); }

// "WallCalibration" -> "WALL_CALIBRATION_".
std::string EnumValuePrefix(const EnumDescriptor* e) {
  std::string out;
  for (char c : e->name()) {
    if (std::isupper(static_cast<unsigned char>(c)) && !out.empty()) out += '_';
    out += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  return out + "_";
}

std::string EnumToJsonName(const EnumValueDescriptor* v) {
  std::string name = v->name();
  const std::string prefix = EnumValuePrefix(v->type());
  if (name.rfind(prefix, 0) == 0) name = name.substr(prefix.size());
  for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return name;
}

const EnumValueDescriptor* EnumFromJsonName(const EnumDescriptor* e, const std::string& name) {
  std::string upper = EnumValuePrefix(e);
  for (char c : name) upper += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  return e->FindValueByName(upper);
}

nlohmann::json Vector3ToJson(const Message& m) {
  const auto& v = static_cast<const drum::v1::Vector3&>(m);
  return nlohmann::json::array({v.x(), v.y(), v.z()});
}

nlohmann::json MessageToJson(const Message& m);

nlohmann::json SingularToJson(const Message& m, const FieldDescriptor* f) {
  const Reflection* r = m.GetReflection();
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return r->GetDouble(m, f);
    case FieldDescriptor::CPPTYPE_FLOAT:
      return r->GetFloat(m, f);
    case FieldDescriptor::CPPTYPE_INT64:
      return r->GetInt64(m, f);
    case FieldDescriptor::CPPTYPE_INT32:
      return r->GetInt32(m, f);
    case FieldDescriptor::CPPTYPE_UINT64:
      return r->GetUInt64(m, f);
    case FieldDescriptor::CPPTYPE_UINT32:
      return r->GetUInt32(m, f);
    case FieldDescriptor::CPPTYPE_BOOL:
      return r->GetBool(m, f);
    case FieldDescriptor::CPPTYPE_STRING:
      return r->GetString(m, f);
    case FieldDescriptor::CPPTYPE_ENUM:
      return EnumToJsonName(r->GetEnum(m, f));
    case FieldDescriptor::CPPTYPE_MESSAGE: {
      const Message& sub = r->GetMessage(m, f);
      return IsVector3(f->message_type()) ? Vector3ToJson(sub) : MessageToJson(sub);
    }
  }
  return nullptr;
}

nlohmann::json RepeatedElementToJson(const Message& m, const FieldDescriptor* f, int i) {
  const Reflection* r = m.GetReflection();
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      return r->GetRepeatedDouble(m, f, i);
    case FieldDescriptor::CPPTYPE_FLOAT:
      return r->GetRepeatedFloat(m, f, i);
    case FieldDescriptor::CPPTYPE_INT64:
      return r->GetRepeatedInt64(m, f, i);
    case FieldDescriptor::CPPTYPE_INT32:
      return r->GetRepeatedInt32(m, f, i);
    case FieldDescriptor::CPPTYPE_UINT64:
      return r->GetRepeatedUInt64(m, f, i);
    case FieldDescriptor::CPPTYPE_UINT32:
      return r->GetRepeatedUInt32(m, f, i);
    case FieldDescriptor::CPPTYPE_BOOL:
      return r->GetRepeatedBool(m, f, i);
    case FieldDescriptor::CPPTYPE_STRING:
      return r->GetRepeatedString(m, f, i);
    case FieldDescriptor::CPPTYPE_ENUM:
      return EnumToJsonName(r->GetRepeatedEnum(m, f, i));
    case FieldDescriptor::CPPTYPE_MESSAGE: {
      const Message& sub = r->GetRepeatedMessage(m, f, i);
      return IsVector3(f->message_type()) ? Vector3ToJson(sub) : MessageToJson(sub);
    }
  }
  return nullptr;
}

// Only fields that are set: ListFields honours `optional` presence and message
// presence, so an unset leaf stays absent and takes the engine's default.
nlohmann::json MessageToJson(const Message& m) {
  nlohmann::json out = nlohmann::json::object();
  std::vector<const FieldDescriptor*> fields;
  m.GetReflection()->ListFields(m, &fields);
  for (const FieldDescriptor* f : fields) {
    if (f->is_repeated()) {
      nlohmann::json list = nlohmann::json::array();
      const int n = m.GetReflection()->FieldSize(m, f);
      for (int i = 0; i < n; ++i) list.push_back(RepeatedElementToJson(m, f, i));
      out[f->name()] = std::move(list);
    } else {
      out[f->name()] = SingularToJson(m, f);
    }
  }
  return out;
}

Status TypeError(const std::string& path, const char* expected, const nlohmann::json& v) {
  return Status::InvalidArgument(path + ": expected " + expected + ", got " + engine::EchoJson(v));
}

Status JsonToMessage(const nlohmann::json& j, const std::string& prefix, Message* m);

Status JsonToVector3(const nlohmann::json& j, const std::string& path, Message* m) {
  if (!j.is_array() || j.size() != 3 || !j[0].is_number() || !j[1].is_number() ||
      !j[2].is_number()) {
    return TypeError(path, "an array of 3 numbers", j);
  }
  auto* v = static_cast<drum::v1::Vector3*>(m);
  v->set_x(j[0].get<double>());
  v->set_y(j[1].get<double>());
  v->set_z(j[2].get<double>());
  return Status::Ok();
}

Status JsonToSingular(const nlohmann::json& v, const std::string& path, const FieldDescriptor* f,
                      Message* m) {
  const Reflection* r = m->GetReflection();
  switch (f->cpp_type()) {
    case FieldDescriptor::CPPTYPE_DOUBLE:
      if (!v.is_number()) return TypeError(path, "a number", v);
      r->SetDouble(m, f, v.get<double>());
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_FLOAT:
      if (!v.is_number()) return TypeError(path, "a number", v);
      r->SetFloat(m, f, v.get<float>());
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_INT64:
    case FieldDescriptor::CPPTYPE_INT32:
      if (!v.is_number_integer()) return TypeError(path, "an integer", v);
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_INT64) {
        r->SetInt64(m, f, v.get<int64_t>());
      } else {
        r->SetInt32(m, f, v.get<int32_t>());
      }
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_UINT64:
    case FieldDescriptor::CPPTYPE_UINT32:
      if (!v.is_number_unsigned()) return TypeError(path, "a non-negative integer", v);
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64) {
        r->SetUInt64(m, f, v.get<uint64_t>());
      } else {
        r->SetUInt32(m, f, v.get<uint32_t>());
      }
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_BOOL:
      if (!v.is_boolean()) return TypeError(path, "true or false", v);
      r->SetBool(m, f, v.get<bool>());
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_STRING:
      if (!v.is_string()) return TypeError(path, "a string", v);
      r->SetString(m, f, v.get<std::string>());
      return Status::Ok();
    case FieldDescriptor::CPPTYPE_ENUM: {
      const EnumValueDescriptor* e =
          v.is_string() ? EnumFromJsonName(f->enum_type(), v.get<std::string>()) : nullptr;
      if (e == nullptr || e->number() == 0) return TypeError(path, "a known name", v);
      r->SetEnum(m, f, e);
      return Status::Ok();
    }
    case FieldDescriptor::CPPTYPE_MESSAGE: {
      Message* sub = r->MutableMessage(m, f);
      if (IsVector3(f->message_type())) return JsonToVector3(v, path, sub);
      return JsonToMessage(v, path, sub);
    }
  }
  return Status::Internal(path + ": unsupported field type");
}

Status JsonToMessage(const nlohmann::json& j, const std::string& prefix, Message* m) {
  if (!j.is_object()) return TypeError(prefix.empty() ? "scene" : prefix, "a JSON object", j);
  const Descriptor* d = m->GetDescriptor();
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    const FieldDescriptor* f = d->FindFieldByName(it.key());
    if (f == nullptr) return Status::InvalidArgument(path + ": unknown scene key");
    if (!f->is_repeated()) {
      DRUM_RETURN_IF_ERROR(JsonToSingular(it.value(), path, f, m));
      continue;
    }
    if (!it.value().is_array()) return TypeError(path, "a list", it.value());
    if (f->cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) {
      return Status::Internal(path + ": repeated scalars are not part of the scene");
    }
    for (size_t i = 0; i < it.value().size(); ++i) {
      const std::string element = path + "[" + std::to_string(i) + "]";
      Message* sub = m->GetReflection()->AddMessage(m, f);
      if (IsVector3(f->message_type())) {
        DRUM_RETURN_IF_ERROR(JsonToVector3(it.value()[i], element, sub));
      } else {
        DRUM_RETURN_IF_ERROR(JsonToMessage(it.value()[i], element, sub));
      }
    }
  }
  return Status::Ok();
}

}  // namespace

nlohmann::json SceneProtoToJson(const drum::v1::Scene& scene) { return MessageToJson(scene); }

Status SceneJsonToProto(const nlohmann::json& json, drum::v1::Scene* scene) {
  scene->Clear();
  return JsonToMessage(json, "", scene);
}

StatusOr<nlohmann::json> ResolveRequestScene(const drum::v1::CreateRunRequest& request,
                                             const engine::CostLimits& limits) {
  nlohmann::json json = nlohmann::json::object();
  switch (request.scene_source_case()) {
    case drum::v1::CreateRunRequest::kScene:
      json = SceneProtoToJson(request.scene());
      break;
    case drum::v1::CreateRunRequest::kSceneJson: {
      StatusOr<nlohmann::json> parsed =
          engine::ParseJsonBounded(request.scene_json(), limits.max_json_depth, "scene_json");
      if (!parsed.ok()) return parsed.status();
      json = std::move(*parsed);
      break;
    }
    case drum::v1::CreateRunRequest::SCENE_SOURCE_NOT_SET:
      break;
  }
  DRUM_RETURN_IF_ERROR(engine::CheckExplicitCountJson(json, limits));
  StatusOr<engine::Scene> scene = engine::SceneFromJson(json);
  if (!scene.ok()) return scene.status();
  DRUM_RETURN_IF_ERROR(engine::CheckSceneCost(*scene, limits));
  return engine::SceneToJson(*scene);
}

}  // namespace drum::server
