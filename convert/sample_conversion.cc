#include "convert/sample_conversion.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <cmath>
#include <utility>
#include <vector>

namespace drum {

namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;
using google::protobuf::Reflection;

// kSampleFields entry -> its drum.v1.Sample field (nullptr when missing or of
// another type), resolved once.
const std::vector<std::pair<const engine::SampleField*, const FieldDescriptor*>>& FieldMap() {
  static const auto map = [] {
    std::vector<std::pair<const engine::SampleField*, const FieldDescriptor*>> out;
    const Descriptor* d = drum::v1::Sample::descriptor();
    for (const engine::SampleField& f : engine::kSampleFields) {
      const FieldDescriptor* p = d->FindFieldByName(std::string(f.name));
      const auto want =
          f.is_integer() ? FieldDescriptor::CPPTYPE_INT64 : FieldDescriptor::CPPTYPE_DOUBLE;
      if (p != nullptr && (p->cpp_type() != want || p->is_repeated())) p = nullptr;
      out.emplace_back(&f, p);
    }
    return out;
  }();
  return map;
}

}  // namespace

drum::v1::Sample SampleToProto(const engine::Sample& s) {
  drum::v1::Sample out;
  const Reflection* r = out.GetReflection();
  for (const auto& [f, p] : FieldMap()) {
    if (p == nullptr) continue;
    if (f->is_integer()) {
      r->SetInt64(&out, p, s.*f->int_member);
    } else {
      const double v = s.*f->double_member;
      if (p->has_presence() && std::isnan(v)) continue;  // absent stays unset
      r->SetDouble(&out, p, v);
    }
  }
  return out;
}

engine::Sample SampleFromProto(const drum::v1::Sample& m) {
  engine::Sample s;
  const Reflection* r = m.GetReflection();
  for (const auto& [f, p] : FieldMap()) {
    if (p == nullptr) continue;
    if (f->is_integer()) {
      s.*f->int_member = r->GetInt64(m, p);
    } else {
      s.*f->double_member =
          p->has_presence() && !r->HasField(m, p) ? engine::kAbsent : r->GetDouble(m, p);
    }
  }
  return s;
}

Status CheckSampleProtoMatchesFieldTable() {
  for (const auto& [f, p] : FieldMap()) {
    if (p == nullptr) {
      return Status::Internal("drum.v1.Sample has no " +
                              std::string(f->is_integer() ? "int64" : "double") + " field " +
                              std::string(f->name));
    }
  }
  const Descriptor* d = drum::v1::Sample::descriptor();
  if (static_cast<size_t>(d->field_count()) != engine::kSampleFields.size()) {
    return Status::Internal("drum.v1.Sample has " + std::to_string(d->field_count()) +
                            " fields, the engine's table " +
                            std::to_string(engine::kSampleFields.size()));
  }
  return Status::Ok();
}

}  // namespace drum
