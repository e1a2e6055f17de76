#include "server/sweep/sweep_spec.h"

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>
#include <utility>

#include "convert/scene_conversion.h"
#include "engine/analysis/study_forcings.h"
#include "engine/bounded_json.h"
#include "engine/scene.h"
#include "server/records/run_name.h"

namespace drum::server {

namespace {

constexpr double kMaxAmplitudeM = 1e-3;  // the engine's vibration.amplitude range
constexpr double kMaxFrequencyHz = 1e4;  // the engine's vibration.frequency range
constexpr double kMaxOmegaRpm = 120;     // the engine's drum.omega_rpm range
constexpr size_t kMaxLabelBytes = 64;

std::string Number(double v) {
  std::ostringstream os;
  os.precision(12);
  os << v;
  return os.str();
}

Status OutOfRange(const std::string& field, double v, const std::string& allowed) {
  return Status::InvalidArgument(field + ": value " + Number(v) + " is out of range; allowed " +
                                 allowed);
}

// The base scene's JSON as given (unresolved), like CreateRun's scene source.
StatusOr<nlohmann::json> RawBaseScene(const drum::v1::CreateSweepRequest& request,
                                      const engine::CostLimits& limits) {
  switch (request.scene_source_case()) {
    case drum::v1::CreateSweepRequest::kScene:
      return SceneProtoToJson(request.scene());
    case drum::v1::CreateSweepRequest::kSceneJson: {
      StatusOr<nlohmann::json> j =
          engine::ParseJsonBounded(request.scene_json(), limits.max_json_depth, "scene_json");
      if (!j.ok() && j.status().message().find("nesting depth") != std::string::npos)
        return j.status();
      if (!j.ok() || !j->is_object()) {
        return Status::InvalidArgument("scene_json: not a JSON object");
      }
      return j;
    }
    case drum::v1::CreateSweepRequest::SCENE_SOURCE_NOT_SET:
      break;
  }
  return nlohmann::json::object();
}

}  // namespace

const std::vector<double>& PaperOmegasRpm() {
  static const std::vector<double> omegas = {1, 2, 3, 4, 5, 6, 8, 10};
  return omegas;
}

const std::vector<SweepForcing>& PaperForcings() {
  static const std::vector<SweepForcing> forcings = [] {
    std::vector<SweepForcing> out;  // the study's Table 2, in its order
    for (const analysis::StudyForcing& row : analysis::kStudyForcings) {
      SweepForcing f;
      f.amplitude = row.amplitude_um * 1e-6;
      f.frequency = row.frequency_hz;
      f.label = row.label;
      f.key = ForcingKey(f.amplitude, f.frequency);
      out.push_back(std::move(f));
    }
    return out;
  }();
  return forcings;
}

std::string ForcingKey(double amplitude_m, double frequency_hz) {
  char buf[96];
  std::snprintf(buf, sizeof(buf), "A=%.9g,f=%.9g", amplitude_m, frequency_hz);
  return buf;
}

namespace {

Status ResolveForcings(const drum::v1::CreateSweepRequest& request, bool paper, SweepSpec* spec) {
  if (request.forcings_size() > 0) {
    if (static_cast<size_t>(request.forcings_size()) > kMaxSweepForcings) {
      return Status::InvalidArgument("forcings: " + std::to_string(request.forcings_size()) +
                                     " given; at most " + std::to_string(kMaxSweepForcings));
    }
    for (int i = 0; i < request.forcings_size(); ++i) {
      const drum::v1::Forcing& in = request.forcings(i);
      const std::string field = "forcings[" + std::to_string(i) + "]";
      if (!(in.amplitude() >= 0 && in.amplitude() <= kMaxAmplitudeM)) {
        return OutOfRange(field + ".amplitude", in.amplitude(), "[0, 0.001] m");
      }
      if (!(in.frequency() >= 0 && in.frequency() <= kMaxFrequencyHz)) {
        return OutOfRange(field + ".frequency", in.frequency(), "[0, 10000] Hz");
      }
      if (in.label().size() > kMaxLabelBytes) {
        return Status::InvalidArgument(field + ".label: longer than 64 bytes");
      }
      SweepForcing f;
      f.amplitude = in.amplitude();
      f.frequency = in.frequency();
      f.label = in.label();
      f.key = ForcingKey(f.amplitude, f.frequency);
      for (size_t j = 0; j < spec->forcings.size(); ++j) {
        if (spec->forcings[j].key == f.key) {
          return Status::InvalidArgument(field + ": the same (amplitude, frequency) as forcings[" +
                                         std::to_string(j) + "] (" + f.key + ")");
        }
      }
      spec->forcings.push_back(std::move(f));
    }
  } else if (paper) {
    spec->forcings = PaperForcings();
  } else {
    return Status::InvalidArgument(
        "forcings: at least one forcing is required (or preset \"paper\")");
  }
  return Status::Ok();
}

Status ResolveOmegas(const drum::v1::CreateSweepRequest& request, bool paper, SweepSpec* spec) {
  if (request.omega_rpm_size() > 0) {
    if (static_cast<size_t>(request.omega_rpm_size()) > kMaxSweepOmegas) {
      return Status::InvalidArgument("omega_rpm: " + std::to_string(request.omega_rpm_size()) +
                                     " given; at most " + std::to_string(kMaxSweepOmegas));
    }
    std::set<double> seen;
    for (int i = 0; i < request.omega_rpm_size(); ++i) {
      const double w = request.omega_rpm(i);
      const std::string field = "omega_rpm[" + std::to_string(i) + "]";
      if (!(w >= 0 && w <= kMaxOmegaRpm)) return OutOfRange(field, w, "[0, 120] rpm");
      if (!seen.insert(w).second) {
        return Status::InvalidArgument(field + ": value " + Number(w) + " is given twice");
      }
      spec->omega_rpm.push_back(w);
    }
  } else if (paper) {
    spec->omega_rpm = PaperOmegasRpm();
  } else {
    return Status::InvalidArgument(
        "omega_rpm: at least one drum speed is required (or preset \"paper\")");
  }
  return Status::Ok();
}

// refine, refine_tolerance_rpm and model_eps.
Status ResolveRefinement(const drum::v1::CreateSweepRequest& request, SweepSpec* spec) {
  if (!request.refine().empty() && request.refine() != "onset") {
    return Status::InvalidArgument("refine: unknown value \"" + engine::EchoText(request.refine()) +
                                   "\"; allowed \"\" (none) or \"onset\"");
  }
  spec->refine = request.refine();
  if (request.has_refine_tolerance_rpm()) {
    const double tol = request.refine_tolerance_rpm();
    if (spec->refine.empty()) {
      return Status::InvalidArgument("refine_tolerance_rpm: given without refine \"onset\"");
    }
    if (!(tol > 0 && tol <= kMaxRefineToleranceRpm))
      return OutOfRange("refine_tolerance_rpm", tol, "(0, 10] rpm");
    spec->refine_tolerance_rpm = tol;
  } else if (!spec->refine.empty()) {
    spec->refine_tolerance_rpm = kDefaultRefineToleranceRpm;
  }

  if (request.has_model_eps()) {
    const double eps = request.model_eps();
    if (!(eps > 0 && eps <= 10)) return OutOfRange("model_eps", eps, "(0, 10]");
    spec->model_eps = eps;
  }
  return Status::Ok();
}

// The base scene (with the study's protocol under preset "study"), checked as a
// scene and against the sweep's total of explicit particles; the raw JSON the
// points start from.
StatusOr<nlohmann::json> ResolveBaseScene(const drum::v1::CreateSweepRequest& request,
                                          const engine::CostLimits& limits, SweepSpec* spec) {
  StatusOr<nlohmann::json> raw = RawBaseScene(request, limits);
  if (!raw.ok()) return raw.status();
  if (spec->preset == "study") {
    if (Status st = engine::ApplyStudyProtocol(&*raw); !st.ok()) {
      return Status::InvalidArgument("scene: " + st.message());
    }
  }
  if (Status st = engine::CheckExplicitCountJson(*raw, limits); !st.ok()) {
    return Status(st.code(), "scene: " + st.message());
  }
  StatusOr<engine::Scene> base = engine::SceneFromJson(*raw);
  if (!base.ok()) return Status::InvalidArgument("scene: " + base.status().message());
  spec->base_scene = engine::SceneToJson(*base);
  spec->base_seed = base->seed;
  if (spec->seeds > 1 && base->seed > UINT64_MAX - static_cast<uint64_t>(spec->seeds)) {
    return Status::InvalidArgument("scene: particles.seed " + std::to_string(base->seed) +
                                   " leaves no room for " + std::to_string(spec->seeds) + " seeds");
  }
  // Every point stores and validates its own copy of the explicit list: bound the
  // sweep's total (points x explicit particles) by the same limit as one scene.
  const double total = static_cast<double>(spec->PointCount()) *
                       static_cast<double>(base->explicit_particles.size());
  if (total > static_cast<double>(limits.max_explicit_particles)) {
    return Status::ResourceExhausted(
        "scene: explicit particles of the sweep " + engine::FormatNumber(total) + " (" +
        std::to_string(spec->PointCount()) + " points x " +
        std::to_string(base->explicit_particles.size()) + " particles.explicit) exceed the limit " +
        std::to_string(limits.max_explicit_particles) + " (drumsimd --max-explicit-particles)");
  }
  return raw;
}

// Each point's scene, resolved and checked against the cost bounds.
Status ResolvePointScenes(const SweepSpec& spec, const nlohmann::json& raw,
                          const engine::CostLimits& limits,
                          std::vector<std::string>* point_scenes) {
  for (size_t p = 0; p < spec.PointCount(); ++p) {
    const SweepForcing& f = spec.forcings[spec.ForcingOf(p)];
    nlohmann::json scene = raw;
    scene["vibration"]["amplitude"] = f.amplitude;
    scene["vibration"]["frequency"] = f.frequency;
    scene["drum"]["omega_rpm"] = spec.OmegaOf(p);
    if (spec.seeds > 1) scene["particles"]["seed"] = spec.SeedOf(p);
    StatusOr<engine::Scene> resolved = engine::SceneFromJson(scene);
    const std::string point =
        "point " + std::to_string(p) + " (forcings[" + std::to_string(spec.ForcingOf(p)) +
        "] x omega_rpm[" + std::to_string(spec.OmegaIndexOf(p)) + "]" +
        (spec.seeds > 1 ? " x seed " + std::to_string(spec.SeedOf(p)) : std::string()) + "): ";
    if (!resolved.ok()) return Status::InvalidArgument(point + resolved.status().message());
    // Cost bounds per point (Omega changes the run's length, the vibration its grid).
    if (Status st = engine::CheckSceneCost(*resolved, limits); !st.ok()) {
      return Status(st.code(), point + st.message());
    }
    point_scenes->push_back(engine::SceneToJson(*resolved).dump());
  }
  return Status::Ok();
}

}  // namespace

StatusOr<SweepSpec> ResolveSweepRequest(const drum::v1::CreateSweepRequest& request,
                                        std::vector<std::string>* point_scenes,
                                        const engine::CostLimits& limits) {
  point_scenes->clear();
  SweepSpec spec;
  if (!request.preset().empty() && request.preset() != "paper" && request.preset() != "study") {
    return Status::InvalidArgument("preset: unknown value \"" + engine::EchoText(request.preset()) +
                                   "\"; allowed \"\" (none), \"paper\" or \"study\"");
  }
  spec.preset = request.preset();
  DRUM_RETURN_IF_ERROR(CheckRunName("name", request.name()));
  spec.name = request.name();
  // "study" is "paper" (the lists) plus the study's protocol on the base scene.
  const bool paper = spec.preset == "paper" || spec.preset == "study";
  if (request.seeds() != 0) {
    if (request.seeds() < 1 || request.seeds() > kMaxSweepSeeds) {
      return Status::InvalidArgument("seeds: value " + std::to_string(request.seeds()) +
                                     " is out of range; allowed [1, " +
                                     std::to_string(kMaxSweepSeeds) + "] (0 or unset: 1)");
    }
    spec.seeds = request.seeds();
  }

  DRUM_RETURN_IF_ERROR(ResolveForcings(request, paper, &spec));
  DRUM_RETURN_IF_ERROR(ResolveOmegas(request, paper, &spec));
  if (spec.PointCount() > kMaxSweepPoints) {
    return Status::InvalidArgument(
        "forcings x omega_rpm x seeds: " + std::to_string(spec.PointCount()) + " points; at most " +
        std::to_string(kMaxSweepPoints));
  }

  DRUM_RETURN_IF_ERROR(ResolveRefinement(request, &spec));
  StatusOr<nlohmann::json> raw = ResolveBaseScene(request, limits, &spec);
  if (!raw.ok()) return raw.status();
  DRUM_RETURN_IF_ERROR(ResolvePointScenes(spec, *raw, limits, point_scenes));
  return spec;
}

std::string SweepSpec::PointLabel(size_t point) const {
  return PointLabelAt(ForcingOf(point), SeedIndexOf(point), OmegaOf(point));
}

std::string SweepSpec::PointLabelAt(size_t f, size_t seed_index, double omega_rpm) const {
  std::string label = "#";  // (appended, not "#" + ...: GCC 12 warns a false -Wrestrict)
  if (f < forcings.size() && !forcings[f].label.empty()) {
    label = forcings[f].label;
  } else {
    label += std::to_string(f);
  }
  char omega[32];
  std::snprintf(omega, sizeof omega, "/%g", omega_rpm);
  label += omega;
  if (seeds > 1) label += "/seed" + std::to_string(seed_index);
  return label;
}

StatusOr<std::string> PointSceneJson(const SweepSpec& spec, size_t forcing, size_t seed_index,
                                     double omega_rpm) {
  if (forcing >= spec.forcings.size() || seed_index >= static_cast<size_t>(spec.seeds)) {
    return Status::InvalidArgument("no forcing " + std::to_string(forcing) + " / seed index " +
                                   std::to_string(seed_index) + " in the sweep");
  }
  const SweepForcing& f = spec.forcings[forcing];
  nlohmann::json scene = spec.base_scene;
  scene["vibration"]["amplitude"] = f.amplitude;
  scene["vibration"]["frequency"] = f.frequency;
  scene["drum"]["omega_rpm"] = omega_rpm;
  if (spec.seeds > 1) scene["particles"]["seed"] = spec.base_seed + seed_index;
  StatusOr<engine::Scene> resolved = engine::SceneFromJson(scene);
  if (!resolved.ok()) return Status::InvalidArgument(resolved.status().message());
  return engine::SceneToJson(*resolved).dump();
}

nlohmann::json SweepSpecToJson(const SweepSpec& spec) {
  nlohmann::json forcings = nlohmann::json::array();
  for (const SweepForcing& f : spec.forcings) {
    forcings.push_back({{"amplitude", f.amplitude},
                        {"frequency", f.frequency},
                        {"label", f.label},
                        {"key", f.key}});
  }
  nlohmann::json j = {{"version", 1},          {"base_scene", spec.base_scene},
                      {"forcings", forcings},  {"omega_rpm", spec.omega_rpm},
                      {"preset", spec.preset}, {"model_eps", spec.model_eps}};
  if (spec.seeds > 1) {  // absent: one seed (the layout of every sweep stored before seeds)
    j["seeds"] = spec.seeds;
    j["base_seed"] = spec.base_seed;
  }
  if (!spec.name.empty()) j["name"] = spec.name;  // absent: no name (every sweep before v7)
  if (!spec.refine.empty()) {  // absent: no refinement (every sweep before it existed)
    j["refine"] = spec.refine;
    j["refine_tolerance_rpm"] = spec.refine_tolerance_rpm;
  }
  return j;
}

StatusOr<SweepSpec> SweepSpecFromJson(const std::string& text) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  auto bad = [](const std::string& what) {
    return Status::DataLoss("stored sweep spec is malformed: " + what);
  };
  if (!j.is_object()) return bad("not a JSON object");
  SweepSpec spec;
  try {
    spec.base_scene = j.at("base_scene");
    for (const auto& f : j.at("forcings")) {
      SweepForcing out;
      out.amplitude = f.at("amplitude").get<double>();
      out.frequency = f.at("frequency").get<double>();
      out.label = f.value("label", "");
      out.key = f.value("key", ForcingKey(out.amplitude, out.frequency));
      spec.forcings.push_back(std::move(out));
    }
    spec.omega_rpm = j.at("omega_rpm").get<std::vector<double>>();
    spec.preset = j.value("preset", "");
    spec.model_eps = j.value("model_eps", 0.01);
    spec.seeds = j.value("seeds", 1);
    spec.base_seed = j.value("base_seed", uint64_t{1});
    spec.name = j.value("name", "");
    spec.refine = j.value("refine", "");
    spec.refine_tolerance_rpm = j.value("refine_tolerance_rpm", 0.0);
  } catch (const nlohmann::json::exception& e) {
    return bad(e.what());
  }
  if (spec.omega_rpm.empty() || spec.forcings.empty()) return bad("no forcings or no speeds");
  if (spec.seeds < 1 || spec.seeds > kMaxSweepSeeds) return bad("seeds out of range");
  if (!spec.refine.empty() && !(spec.refine_tolerance_rpm > 0)) return bad("refine tolerance");
  return spec;
}

}  // namespace drum::server
