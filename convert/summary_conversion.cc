#include "convert/summary_conversion.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "engine/checkpoint.h"

namespace drum {

namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// protobuf's JSON mapping writes 64-bit integers as strings; write them back
// as numbers (see the header), through the descriptor, nested messages too.
void Int64StringsToNumbers(const Descriptor* d, nlohmann::json* j) {
  if (!j->is_object()) return;
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    auto it = j->find(f->name());
    if (it == j->end()) continue;
    auto convert = [f](nlohmann::json* v) {
      if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) {
        Int64StringsToNumbers(f->message_type(), v);
      } else if (v->is_string() && f->cpp_type() == FieldDescriptor::CPPTYPE_INT64) {
        *v = std::stoll(v->get<std::string>());
      } else if (v->is_string() && f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64) {
        *v = std::stoull(v->get<std::string>());
      }
    };
    if (it->is_array()) {
      for (auto& e : *it) convert(&e);
    } else {
      convert(&*it);
    }
  }
}

}  // namespace

drum::v1::RunSummary SummaryToProto(const engine::Scene& scene, const engine::RunSummary& s) {
  drum::v1::RunSummary out;
  auto set_finite = [](bool valid, double v, auto set) {
    if (valid && std::isfinite(v)) set(v);
  };
  set_finite(s.delta_k_min_valid, s.delta_k_min, [&](double v) { out.set_delta_k_min(v); });
  out.set_particle_steps_per_second(s.particle_steps_per_second);
  out.set_steps(s.steps);
  out.set_stop_reason(s.stop_reason);
  out.set_stop_verdict(s.stop_verdict);
  out.set_stop_time(s.stop_time);
  out.set_wall_seconds(s.wall_seconds);
  out.set_cpu_seconds(s.cpu_seconds);
  out.set_settle_steps(s.settle_steps);
  out.set_settle_wall_seconds(s.settle_wall_seconds);
  out.set_bed_from_cache(s.bed_from_cache);
  out.set_dt_over_critical(s.dt_over_critical);
  for (const std::string& w : s.warnings) out.add_warnings(w);
  out.set_resumed_from_step(s.resumed_from_step);
  out.set_build_version(engine::BuildVersion());
  out.set_build_id(
      engine::BuildIdentity());  // version + executable hash: equal ids give equal results
  out.set_seed(scene.seed);
  const int64_t n = scene.ParticleCount();
  out.set_particles(n);
  out.set_particle_steps_per_cpu_second(
      s.cpu_seconds > 0 ? static_cast<double>(n) * static_cast<double>(s.steps) / s.cpu_seconds
                        : 0.0);
  out.set_neighbor_rebuilds(s.profile.rebuilds);
  const double steps = std::max<double>(1, static_cast<double>(s.profile.steps));
  auto ns = [&](double seconds) { return 1e9 * seconds / steps / static_cast<double>(n); };
  drum::v1::StageProfile* p = out.mutable_profile_ns_per_particle_step();
  p->set_neighbor_search(ns(s.profile.neighbor_search));
  p->set_pair_forces(ns(s.profile.pair_forces));
  p->set_wall_forces(ns(s.profile.wall_forces));
  p->set_integration(ns(s.profile.integration));
  p->set_sampling(ns(s.profile.sampling));
  const analysis::RunAnalysis& a = s.analysis;
  if (a.valid) {
    out.set_regime(analysis::RegimeName(a.regime));
    out.set_avalanche_count(a.avalanche_count);
    set_finite(true, a.mean_avalanche_period, [&](double v) { out.set_mean_avalanche_period(v); });
    set_finite(a.angles_valid, a.surface_angle_before,
               [&](double v) { out.set_surface_angle_before(v); });
    set_finite(a.angles_valid, a.surface_angle_after,
               [&](double v) { out.set_surface_angle_after(v); });
    set_finite(true, a.delta_k_min_lowest, [&](double v) { out.set_delta_k_min_lowest(v); });
    set_finite(true, a.delta_k_min_gap_mean, [&](double v) { out.set_delta_k_min_gap_mean(v); });
    set_finite(true, a.delta_k_min_gap_median,
               [&](double v) { out.set_delta_k_min_gap_median(v); });
    out.set_delta_k_min_definition(s.delta_k_min_definition);
    out.set_regime_strict(analysis::RegimeName(a.regime_strict));
    out.set_gaps(a.gaps);
    out.set_gaps_returned(a.gaps_returned);
    out.set_gaps_returned_strict(a.gaps_returned_strict);
  }
  set_finite(s.vibration_floor_measured, s.vibration_floor,
             [&](double v) { out.set_vibration_floor(v); });
  set_finite(s.vibration_floor_measured, s.vibration_response_ratio,
             [&](double v) { out.set_vibration_response_ratio(v); });
  out.set_vibration_probe_steps(s.vibration_probe_steps);
  out.set_vibration_probe_wall_seconds(s.vibration_probe_wall_seconds);
  return out;
}

nlohmann::json SummaryToJson(const drum::v1::RunSummary& summary) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string text;
  (void)google::protobuf::util::MessageToJsonString(summary, &text, options);
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return nlohmann::json::object();
  Int64StringsToNumbers(drum::v1::RunSummary::descriptor(), &j);
  return j;
}

std::string SummaryToJsonText(const drum::v1::RunSummary& summary) {
  return SummaryToJson(summary).dump();
}

Status SummaryFromJson(const std::string& text, drum::v1::RunSummary* out) {
  out->Clear();
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = true;
  const auto parsed = google::protobuf::util::JsonStringToMessage(text, out, options);
  if (!parsed.ok()) {
    out->Clear();
    return Status::InvalidArgument("summary JSON: " + std::string(parsed.message()));
  }
  return Status::Ok();
}

}  // namespace drum
