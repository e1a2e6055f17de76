// `drumsim analyze SOURCE [--stop length|decided]`: a finished run's samples
// analysed again as the run driver analyses them (engine::AnalyzeSamples), and
// with --stop decided the decided-stop rule replayed over them
// (engine::ReplayDecidedStop, the code RunScene stops by): where the same run
// under time.stop = "decided" ends, its verdict, Delta K_min and regime there,
// beside the full run's (docs/cli.md, docs/analysis.md "Decided stops").
//
// SOURCE is a drumsimd run id (its stored samples and resolved scene) or a
// local run's samples.csv / output folder (the scene and vibration floor from
// summary.json beside it).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <regex>
#include <string>
#include <vector>

#include "client/cli_errors.h"
#include "client/commands.h"
#include "client/csv_table.h"
#include "client/drum_client.h"
#include "client/service_cli.h"
#include "convert/sample_conversion.h"
#include "engine/analysis/run_analysis.h"
#include "engine/analysis/stop_rule.h"
#include "engine/run_scene.h"
#include "engine/sample.h"
#include "engine/scene.h"

namespace drum::client {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A finished run as analyse needs it: its samples, the scene (as JSON, so that
// --set can change it), the vibration floor and what the run itself reported.
struct RunInput {
  std::string label;
  std::vector<engine::Sample> samples;
  nlohmann::json scene_json;
  engine::RunSummary summary;  // only the vibration floor is read
  std::string stop_reason;     // the run's own: "length" or "decided" ("" unknown)
  std::string build_version;
};

bool LooksLikeRunId(const std::string& s) {
  static const std::regex kRunId("run-[0-9a-f]{12}");
  return std::regex_match(s, kRunId);
}

StatusOr<RunInput> ReadDaemonRun(const Common& common, const std::string& id) {
  DrumClient client(common.ClientOptions());
  RunInput in;
  in.label = id;
  StatusOr<drum::v1::Run> run = ReadStoredSamples(
      client, id, [&](const drum::v1::Sample& x) { in.samples.push_back(SampleFromProto(x)); });
  if (!run.ok()) return run.status();
  // The watch's final record need not carry the scene: the run's own record does.
  run = client.GetRun(id);
  if (!run.ok()) return run.status();
  if (!run->name().empty()) in.label = run->name() + " (" + id + ")";
  in.scene_json = nlohmann::json::parse(run->scene_json(), nullptr, false);
  if (run->summary().has_vibration_floor()) {
    in.summary.vibration_floor = run->summary().vibration_floor();
    in.summary.vibration_floor_measured = true;
  }
  in.stop_reason = run->summary().stop_reason();
  in.build_version = run->summary().build_version();
  return in;
}

// samples.csv as `drumsim run` and `drumsim export` write it (every column of
// engine::kSampleFields that is present; an empty cell is an absent value).
Status ReadSamplesCsv(const std::string& path, std::vector<engine::Sample>* out) {
  StatusOr<CsvTable> t = ReadCsv(path, "SOURCE");
  if (!t.ok()) return t.status();
  std::vector<std::pair<const engine::SampleField*, int>> columns;
  for (const engine::SampleField& f : engine::kSampleFields) {
    const int c = ColumnIndex(*t, std::string(f.name));
    if (c >= 0) columns.push_back({&f, c});
  }
  for (const char* needed : {"time", "step", "kinetic_translational", "kinetic_rigid"}) {
    if (Status s = RequireColumn(*t, needed).status(); !s.ok()) return s;
  }
  for (size_t r = 0; r < t->rows.size(); ++r) {
    engine::Sample s;
    s.index = static_cast<int64_t>(r);
    for (const auto& [field, col] : columns) {
      const std::string& cell = t->rows[r][col];
      char* end = nullptr;
      if (field->is_integer()) {
        const long long v = std::strtoll(cell.c_str(), &end, 10);
        if (cell.empty() || *end != '\0') {
          return Status::InvalidArgument(path + " line " + std::to_string(t->line_numbers[r]) +
                                         ": column '" + std::string(field->name) + "' value '" +
                                         cell + "' is not an integer");
        }
        s.*field->int_member = v;
      } else if (cell.empty()) {
        s.*field->double_member = kNaN;
      } else {
        const double v = std::strtod(cell.c_str(), &end);
        if (*end != '\0') {
          return Status::InvalidArgument(path + " line " + std::to_string(t->line_numbers[r]) +
                                         ": column '" + std::string(field->name) + "' value '" +
                                         cell + "' is not a number");
        }
        s.*field->double_member = v;
      }
    }
    out->push_back(s);
  }
  if (out->empty()) return Status::InvalidArgument(path + ": no data rows");
  return Status::Ok();
}

// A local run: SOURCE is samples.csv or the folder holding it; summary.json
// (with the resolved scene) must be beside it.
StatusOr<RunInput> ReadLocalRun(const std::string& source) {
  namespace fs = std::filesystem;
  fs::path samples = source;
  if (fs::is_directory(samples)) samples /= "samples.csv";
  RunInput in;
  in.label = samples.string();
  if (Status s = ReadSamplesCsv(samples.string(), &in.samples); !s.ok()) return s;
  const fs::path summary_path = samples.parent_path() / "summary.json";
  std::ifstream f(summary_path);
  if (!f) {
    return Status::InvalidArgument(summary_path.string() +
                                   ": cannot open it (analyze needs the run's summary.json, "
                                   "with its scene, beside samples.csv)");
  }
  nlohmann::json j = nlohmann::json::parse(f, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object() || !j.contains("scene")) {
    return Status::InvalidArgument(summary_path.string() + ": no \"scene\" object");
  }
  in.scene_json = j["scene"];
  for (const char* key : {"vibration_floor", "vibrationFloor"}) {
    if (j.contains(key) && j[key].is_number()) {
      in.summary.vibration_floor = j[key].get<double>();
      in.summary.vibration_floor_measured = true;
    }
  }
  for (const char* key : {"stop_reason", "stopReason"}) {
    if (j.contains(key) && j[key].is_string()) in.stop_reason = j[key].get<std::string>();
  }
  for (const char* key : {"build_version", "buildVersion"}) {
    if (j.contains(key) && j[key].is_string()) in.build_version = j[key].get<std::string>();
  }
  return in;
}

// One row of the comparison: a run that ends after `samples`.
struct Row {
  std::string stop;     // "length" / "decided" / the run's own reason
  std::string verdict;  // the stop rule's ("" for the full run)
  size_t samples = 0;
  int64_t steps = 0;
  double time = 0;   // s
  double turns = 0;  // drum turns
  double particle_steps = 0;
  analysis::RunAnalysis analysis;
};

nlohmann::json RowJson(const Row& r, double mgd) {
  const analysis::RunAnalysis& a = r.analysis;
  const bool has_dk = a.valid && std::isfinite(a.delta_k_min);
  nlohmann::json j = {
      {"stop", r.stop},
      {"verdict", r.verdict},
      {"samples", r.samples},
      {"steps", r.steps},
      {"time_s", r.time},
      {"turns", r.turns},
      {"particle_steps", r.particle_steps},
      {"regime", a.valid ? analysis::RegimeName(a.regime) : ""},
      {"regime_strict", a.valid ? analysis::RegimeName(a.regime_strict) : ""},
      {"gaps", a.gaps},
      {"gaps_returned", a.gaps_returned},
      {"gaps_returned_strict", a.gaps_returned_strict},
      {"avalanche_count", a.avalanche_count},
  };
  j["delta_k_min_j"] = has_dk ? nlohmann::json(a.delta_k_min) : nlohmann::json(nullptr);
  j["delta_k_min_mgd"] = has_dk ? nlohmann::json(a.delta_k_min / mgd) : nlohmann::json(nullptr);
  return j;
}

std::string Fixed(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

std::string Sci(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.3g", v);
  return buf;
}

void PrintRow(const std::string& name, const Row& r, double mgd) {
  const analysis::RunAnalysis& a = r.analysis;
  const bool has_dk = a.valid && std::isfinite(a.delta_k_min);
  std::printf("%-9s %-8s %-11s %9s %6s %7zu %10s %-11s %-11s %5d %11s\n", name.c_str(),
              r.stop.c_str(), r.verdict.empty() ? "-" : r.verdict.c_str(), Fixed(r.time, 3).c_str(),
              Fixed(r.turns, 3).c_str(), r.samples, Sci(r.particle_steps).c_str(),
              a.valid ? analysis::RegimeName(a.regime) : "-",
              a.valid ? analysis::RegimeName(a.regime_strict) : "-", a.gaps,
              has_dk ? Fixed(a.delta_k_min / mgd, 4).c_str() : "-");
}

struct AnalyzeArgs {
  std::string source;
  std::string stop = "length";
  std::vector<std::string> sets;
  std::string output = "text";
};

int RunAnalyze(const AnalyzeArgs& args, const Common& common) {
  StatusOr<RunInput> in =
      LooksLikeRunId(args.source) ? ReadDaemonRun(common, args.source) : ReadLocalRun(args.source);
  if (!in.ok()) return Fail(in.status());
  if (in->samples.empty()) {
    return Fail(Status::FailedPrecondition(in->label + " has no samples"));
  }
  if (!in->scene_json.is_object()) {
    return Fail(Status::InvalidArgument(in->label + ": the run's scene is not a JSON object"));
  }
  for (const std::string& set : args.sets) {
    if (Status s = engine::ApplySceneOverride(set, &in->scene_json); !s.ok()) return Fail(s);
  }
  StatusOr<engine::Scene> scene = engine::SceneFromJson(in->scene_json);
  if (!scene.ok()) return Fail(scene.status());
  const double mgd =
      scene->ParticleMass() * engine::Norm(scene->gravity) * scene->particle_diameter;
  const double particles = static_cast<double>(scene->ParticleCount());
  auto fill = [&](Row* r, const engine::Sample& last) {
    r->steps = last.step;
    r->time = last.time;
    r->turns = std::abs(scene->omega) * last.time / (2 * std::numbers::pi);
    r->particle_steps = particles * static_cast<double>(last.step);
  };

  Row full;
  full.stop = in->stop_reason.empty() ? "length" : in->stop_reason;
  full.samples = in->samples.size();
  fill(&full, in->samples.back());
  StatusOr<analysis::RunAnalysis> a = engine::AnalyzeSamples(*scene, in->samples, in->summary);
  if (!a.ok()) return Fail(a.status());
  full.analysis = *a;

  std::optional<Row> decided;
  if (args.stop == "decided") {
    StatusOr<engine::DecidedStop> d = engine::ReplayDecidedStop(*scene, in->samples, in->summary);
    if (!d.ok()) return Fail(d.status());
    Row r;
    r.stop = d->decided ? "decided" : "length";
    r.verdict = analysis::StopVerdictName(d->verdict);
    r.samples = d->samples;
    fill(&r, in->samples[d->samples - 1]);
    r.analysis = d->analysis;
    decided = r;
  }

  if (args.output == "json") {
    nlohmann::json j = {{"source", args.source},
                        {"label", in->label},
                        {"build_version", in->build_version},
                        {"particles", scene->ParticleCount()},
                        {"omega_rpm", scene->omega * 60 / (2 * std::numbers::pi)},
                        {"energy_scale_j", mgd},
                        {"full", RowJson(full, mgd)}};
    if (decided) {
      j["decided"] = RowJson(*decided, mgd);
      j["particle_steps_saved_fraction"] =
          full.particle_steps > 0 ? 1.0 - decided->particle_steps / full.particle_steps : 0.0;
    }
    std::cout << j.dump(2) << "\n";
    return kExitOk;
  }
  std::printf("%s: %lld grains at %.6g rpm%s%s\n", in->label.c_str(),
              static_cast<long long>(scene->ParticleCount()),
              scene->omega * 60 / (2 * std::numbers::pi),
              in->build_version.empty() ? "" : ", build ", in->build_version.c_str());
  std::printf("%-9s %-8s %-11s %9s %6s %7s %10s %-11s %-11s %5s %11s\n", "RUN", "STOP", "VERDICT",
              "T_S", "TURNS", "SAMPLES", "PART_STEPS", "REGIME", "STRICT", "GAPS", "DKMIN_MGD");
  PrintRow("full", full, mgd);
  if (decided) {
    PrintRow("decided", *decided, mgd);
    if (full.particle_steps > 0) {
      std::printf("decided stop: %.1f%% of the full run's particle-steps saved\n",
                  100.0 * (1.0 - decided->particle_steps / full.particle_steps));
    }
  }
  return kExitOk;
}

}  // namespace

void AddAnalyzeCommand(CLI::App& app, int* exit_code) {
  auto* sub = app.add_subcommand(
      "analyze",
      "a finished run's samples analysed as the run driver does; with --stop decided also where "
      "the same run under time.stop = decided would have stopped, with its verdict, regime and "
      "Delta K_min there (the run driver's stop rule replayed)");
  auto args = std::make_shared<AnalyzeArgs>();
  auto common = std::make_shared<Common>();
  sub->add_option("source", args->source,
                  "a drumsimd run id (run-...), or a local run's samples.csv or output folder "
                  "(summary.json beside it)")
      ->required();
  sub->add_option("--stop", args->stop,
                  "length: the run as it is; decided: also the decided-stop rule replayed")
      ->check(CLI::IsMember({"length", "decided"}));
  sub->add_option("--set", args->sets,
                  "key.path=value on the run's scene before the analysis (e.g. "
                  "time.decided_gaps=4, analysis.strict_return_threshold=2)");
  sub->add_option("-o,--output", args->output, "text or json")
      ->check(CLI::IsMember({"text", "json"}));
  AddCommon(sub, common);
  sub->callback([args, common, exit_code] { *exit_code = RunAnalyze(*args, *common); });
}

}  // namespace drum::client
