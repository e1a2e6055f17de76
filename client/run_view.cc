#include "client/run_view.h"

#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdio>
#include <ctime>

#include "client/service_cli.h"
#include "convert/summary_conversion.h"

namespace drum::client {

nlohmann::json RunToJson(const drum::v1::Run& run) {
  std::string text;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  (void)google::protobuf::util::MessageToJsonString(run, &text, options);
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) j = nlohmann::json::object();
  j["state"] = StateName(run.state());
  // The summary in its one JSON form, as the store and summary.json have it.
  if (run.has_summary()) j["summary"] = SummaryToJson(run.summary());
  // Which build made the result, beside the run's id (summary.build_version).
  j["build_version"] = run.summary().build_version();
  j.erase("scene_json");
  nlohmann::json scene = nlohmann::json::parse(run.scene_json(), nullptr, false);
  j["scene"] = scene.is_discarded() ? nlohmann::json(nullptr) : scene;
  return j;
}

std::string FormatDuration(double seconds) {
  if (!(seconds >= 0) || !std::isfinite(seconds)) return "?";
  char buf[32];
  const long s = std::lround(seconds);
  if (s >= 3600) {
    std::snprintf(buf, sizeof(buf), "%ldh%02ldm", s / 3600, (s / 60) % 60);
  } else if (s >= 60) {
    std::snprintf(buf, sizeof(buf), "%ldm%02lds", s / 60, s % 60);
  } else {
    std::snprintf(buf, sizeof(buf), "%lds", s);
  }
  return buf;
}

namespace {

// PrintRunText's lines of the run's summary.
void PrintSummaryText(const drum::v1::RunSummary& s) {
  if (s.has_delta_k_min()) {
    std::printf("delta_k_min: %.6g J%s%s%s\n", s.delta_k_min(),
                s.delta_k_min_definition().empty() ? "" : " (", s.delta_k_min_definition().c_str(),
                s.delta_k_min_definition().empty() ? "" : ")");
  }
  if (s.has_delta_k_min_lowest()) {
    std::printf("  lowest %.6g J, gap mean %.6g J, gap median %.6g J over %lld gaps\n",
                s.delta_k_min_lowest(), s.delta_k_min_gap_mean(), s.delta_k_min_gap_median(),
                static_cast<long long>(s.gaps()));
  }
  if (s.has_vibration_floor()) {
    std::printf("vibration floor: %.6g J", s.vibration_floor());
    if (s.has_vibration_response_ratio()) {
      std::printf(" (%.3g x a bed following the walls rigidly)", s.vibration_response_ratio());
    }
    std::printf("\n");
  }
  if (!s.regime().empty()) {
    std::printf("regime:    %s (%lld avalanches in the steady window", s.regime().c_str(),
                static_cast<long long>(s.avalanche_count()));
    if (s.has_mean_avalanche_period())
      std::printf(", mean period %.3g s", s.mean_avalanche_period());
    std::printf(")\n");
    if (!s.regime_strict().empty()) {
      std::printf(
          "  strict:  %s (%lld of %lld gaps back within the threshold of the vibration floor)\n",
          s.regime_strict().c_str(), static_cast<long long>(s.gaps_returned_strict()),
          static_cast<long long>(s.gaps()));
    }
  }
  if (s.has_surface_angle_before() && s.has_surface_angle_after()) {
    std::printf("surface:   %.1f deg before avalanches, %.1f deg after\n", s.surface_angle_before(),
                s.surface_angle_after());
  }
  std::printf("speed:     %.4g particle-steps/s (%lld steps in %.3g s)\n",
              s.particle_steps_per_second(), static_cast<long long>(s.steps()), s.wall_seconds());
  if (!s.stop_reason().empty()) {
    std::printf("stop:      %s at t = %.6g s%s%s\n", s.stop_reason().c_str(), s.stop_time(),
                s.stop_verdict().empty() ? "" : ", regime decided ", s.stop_verdict().c_str());
  }
  if (!s.reused_from_run().empty()) {
    std::printf(
        "reused:    identical to run %s (same scene and build): its samples and summary, not "
        "recomputed\n",
        s.reused_from_run().c_str());
  }
  if (s.resumed_from_step() > 0) {
    std::printf("resumed:   from its checkpoint at step %lld\n",
                static_cast<long long>(s.resumed_from_step()));
  }
}

// PrintRunText's wide lines: the forcing, speed, size, elapsed time and sweep.
void PrintRunFactsText(const drum::v1::Run& run) {
  const RunFacts f = FactsOf(run);
  std::printf("forcing:   A = %s um, f = %s Hz\n", CellNumber(f.amplitude_um, 4, "?").c_str(),
              CellNumber(f.frequency_hz, 4, "?").c_str());
  std::printf("omega:     %s rpm\n", CellNumber(f.omega_rpm, 4, "?").c_str());
  std::printf("particles: %s\n", f.particles >= 0 ? std::to_string(f.particles).c_str() : "?");
  std::printf("elapsed:   %s\n",
              std::isnan(f.elapsed_s) ? "-" : FormatDuration(f.elapsed_s).c_str());
  std::printf("sweep:     %s\n",
              run.sweep_id().empty()
                  ? "-"
                  : (run.sweep_id() + " point " + std::to_string(run.sweep_point())).c_str());
}

}  // namespace

void PrintRunText(const drum::v1::Run& run, bool wide) {
  std::printf("id:        %s\n", run.id().c_str());
  std::printf("name:      %s\n", run.name().empty() ? "-" : run.name().c_str());
  std::printf(
      "state:     %s%s\n", StateName(run.state()).c_str(),
      run.cancel_requested() && run.state() == drum::v1::RUN_STATE_RUNNING ? " (cancelling)" : "");
  if (!run.failure_reason().empty()) std::printf("reason:    %s\n", run.failure_reason().c_str());
  std::printf("owner:     %s\n", run.owner().empty() ? "-" : run.owner().c_str());
  if (!run.worker().empty()) {
    std::printf("worker:    %s (attempt %d%s)\n", run.worker().c_str(), run.attempts(),
                run.interruptions() > 0 ? (", " + std::to_string(run.interruptions()) +
                                           " daemon crash(es) while running")
                                              .c_str()
                                        : "");
  }
  if (!run.slurm_job_id().empty()) {
    std::printf("slurm job: %s%s\n", run.slurm_job_id().c_str(),
                run.state() == drum::v1::RUN_STATE_QUEUED ? " (pending in Slurm)" : "");
  }
  std::printf("samples:   %lld\n", static_cast<long long>(run.sample_count()));
  if (run.has_progress()) {
    const auto& p = run.progress();
    std::printf("progress:  %s %.4g / %.4g s, %.3g steps/s, ETA %s%s\n", p.phase().c_str(),
                p.sim_time(), p.end_time(), p.steps_per_second(),
                p.phase() == "settling" ? "<= " : "", FormatDuration(p.eta_seconds()).c_str());
  }
  if (run.has_summary()) PrintSummaryText(run.summary());
  if (wide) PrintRunFactsText(run);
}

double PlannedDuration(const std::string& scene_json) {
  nlohmann::json j = nlohmann::json::parse(scene_json, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return 0;
  const double duration = j.value("/time/duration"_json_pointer, 0.0);
  if (duration > 0) return duration;
  const double turns = j.value("/time/turns"_json_pointer, 0.0);
  const double rpm = j.value("/drum/omega_rpm"_json_pointer, 0.0);
  return rpm > 0 ? turns * 60.0 / rpm : 0.0;
}

namespace {

double Seconds(const google::protobuf::Timestamp& t) { return t.seconds() + 1e-9 * t.nanos(); }

std::string UtcTime(const google::protobuf::Timestamp& t) {
  char text[32] = "";
  const time_t s = static_cast<time_t>(t.seconds());
  struct tm tm_utc;
  if (gmtime_r(&s, &tm_utc) != nullptr)
    std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &tm_utc);
  return text;
}

// The DETAIL column: the failure reason, a running run's phase and percentage,
// the Slurm job.
std::string Detail(const drum::v1::Run& r) {
  std::string detail = r.failure_reason();
  if (r.state() == drum::v1::RUN_STATE_RUNNING && r.has_progress() && r.progress().end_time() > 0) {
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%s %.0f%%", r.progress().phase().c_str(),
                  100 * r.progress().sim_time() / r.progress().end_time());
    detail = buf;
  }
  if (!r.slurm_job_id().empty()) {
    detail = "slurm job " + r.slurm_job_id() + (detail.empty() ? "" : ", " + detail);
  }
  return detail;
}

}  // namespace

RunFacts FactsOf(const drum::v1::Run& run) {
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  RunFacts f{kNaN, kNaN, kNaN, -1, kNaN};
  const nlohmann::json scene = nlohmann::json::parse(run.scene_json(), nullptr, false);
  auto number = [&](const char* pointer) {
    const nlohmann::json::json_pointer p(pointer);
    return scene.is_object() && scene.contains(p) && scene.at(p).is_number()
               ? scene.at(p).get<double>()
               : kNaN;
  };
  f.amplitude_um = number("/vibration/amplitude") * 1e6;
  f.frequency_hz = number("/vibration/frequency");
  f.omega_rpm = number("/drum/omega_rpm");
  if (run.has_summary() && run.summary().particles() > 0) {
    f.particles = run.summary().particles();
  } else if (scene.is_object()) {
    const nlohmann::json::json_pointer explicit_list("/particles/explicit");
    if (scene.contains(explicit_list) && scene.at(explicit_list).is_array() &&
        !scene.at(explicit_list).empty()) {
      f.particles = static_cast<long long>(scene.at(explicit_list).size());
    } else if (const double count = number("/particles/count"); std::isfinite(count)) {
      f.particles = static_cast<long long>(count);
    }
  }
  if (run.has_start_time()) {
    const double end = run.has_finish_time() ? Seconds(run.finish_time())
                                             : static_cast<double>(std::time(nullptr));
    f.elapsed_s = std::max(0.0, end - Seconds(run.start_time()));
  }
  return f;
}

Table RunTable(const std::vector<drum::v1::Run>& runs) {
  Table t({{"ID", "id"},
           {"NAME", "name"},
           {"STATE", "state"},
           {"OWNER", "owner"},
           {"SAMPLES", "samples"},
           {"CREATED", "created"},
           {"DETAIL", "detail"},
           {"A_UM", "amplitude_um", true},
           {"F_HZ", "frequency_hz", true},
           {"OMEGA_RPM", "omega_rpm", true},
           {"PARTICLES", "particles", true},
           {"WORKER", "worker", true},
           {"ELAPSED", "elapsed_s", true},
           {"SWEEP", "sweep_id", true},
           {"BUILD", "build_version", true}});
  for (const auto& r : runs) {
    const RunFacts f = FactsOf(r);
    t.AddRow({r.id(), r.name(), StateName(r.state()), r.owner(), std::to_string(r.sample_count()),
              UtcTime(r.create_time()), Detail(r), CellNumber(f.amplitude_um, 4),
              CellNumber(f.frequency_hz, 4), CellNumber(f.omega_rpm, 4),
              f.particles >= 0 ? std::to_string(f.particles) : "", r.worker(),
              Table::Cell(std::isnan(f.elapsed_s) ? "" : FormatDuration(f.elapsed_s),
                          CellNumber(f.elapsed_s, 6)),
              r.sweep_id(), r.summary().build_version()});
  }
  return t;
}

}  // namespace drum::client
