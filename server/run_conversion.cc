#include "server/run_conversion.h"

#include <cmath>

namespace drum::server {

namespace {

void SetTimestamp(double unix_seconds, google::protobuf::Timestamp* ts) {
  double whole = std::floor(unix_seconds);
  ts->set_seconds(static_cast<int64_t>(whole));
  int nanos = static_cast<int>(std::lround((unix_seconds - whole) * 1e9));
  if (nanos >= 1000000000) {
    ts->set_seconds(ts->seconds() + 1);
    nanos -= 1000000000;
  }
  ts->set_nanos(nanos);
}

void SummaryFromJson(const std::string& text, drum::v1::RunSummary* out) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (!j.is_object()) return;
  auto number = [&j](const char* key) {
    auto it = j.find(key);
    return it != j.end() && it->is_number() ? it->get<double>() : 0.0;
  };
  if (auto it = j.find("delta_k_min"); it != j.end() && it->is_number()) {
    out->set_delta_k_min(it->get<double>());
  }
  out->set_particle_steps_per_second(number("particle_steps_per_second"));
  out->set_steps(static_cast<int64_t>(number("steps")));
  out->set_wall_seconds(number("wall_seconds"));
  out->set_settle_steps(static_cast<int64_t>(number("settle_steps")));
  out->set_settle_wall_seconds(number("settle_wall_seconds"));
  out->set_dt_over_critical(number("dt_over_critical"));
  if (auto it = j.find("bed_from_cache"); it != j.end() && it->is_boolean()) {
    out->set_bed_from_cache(it->get<bool>());
  }
  if (auto it = j.find("regime"); it != j.end() && it->is_string()) {
    out->set_regime(it->get<std::string>());
  }
  if (auto it = j.find("avalanche_count"); it != j.end() && it->is_number()) {
    out->set_avalanche_count(it->get<int64_t>());
  }
  if (auto it = j.find("resumed_from_step"); it != j.end() && it->is_number_integer()) {
    out->set_resumed_from_step(it->get<int64_t>());
  }
  for (auto [key, setter] : {std::pair{"mean_avalanche_period", &drum::v1::RunSummary::set_mean_avalanche_period},
                             std::pair{"surface_angle_before", &drum::v1::RunSummary::set_surface_angle_before},
                             std::pair{"surface_angle_after", &drum::v1::RunSummary::set_surface_angle_after},
                             std::pair{"delta_k_min_lowest", &drum::v1::RunSummary::set_delta_k_min_lowest},
                             std::pair{"delta_k_min_gap_mean", &drum::v1::RunSummary::set_delta_k_min_gap_mean},
                             std::pair{"delta_k_min_gap_median", &drum::v1::RunSummary::set_delta_k_min_gap_median},
                             std::pair{"vibration_floor", &drum::v1::RunSummary::set_vibration_floor},
                             std::pair{"vibration_response_ratio", &drum::v1::RunSummary::set_vibration_response_ratio}}) {
    if (auto it = j.find(key); it != j.end() && it->is_number()) (out->*setter)(it->get<double>());
  }
  for (auto [key, setter] : {std::pair{"gaps", &drum::v1::RunSummary::set_gaps},
                             std::pair{"gaps_returned", &drum::v1::RunSummary::set_gaps_returned},
                             std::pair{"gaps_returned_strict", &drum::v1::RunSummary::set_gaps_returned_strict}}) {
    if (auto it = j.find(key); it != j.end() && it->is_number_integer()) (out->*setter)(it->get<int64_t>());
  }
  if (auto it = j.find("delta_k_min_definition"); it != j.end() && it->is_string()) {
    out->set_delta_k_min_definition(it->get<std::string>());
  }
  if (auto it = j.find("regime_strict"); it != j.end() && it->is_string()) {
    out->set_regime_strict(it->get<std::string>());
  }
  if (auto it = j.find("build_version"); it != j.end() && it->is_string()) {
    out->set_build_version(it->get<std::string>());
  }
  if (auto it = j.find("build_id"); it != j.end() && it->is_string()) out->set_build_id(it->get<std::string>());
  if (auto it = j.find("reused_from_run"); it != j.end() && it->is_string()) {
    out->set_reused_from_run(it->get<std::string>());
  }
  if (auto it = j.find("warnings"); it != j.end() && it->is_array()) {
    for (const auto& w : *it) {
      if (w.is_string()) out->add_warnings(w.get<std::string>());
    }
  }
}

}  // namespace

void UnixToTimestamp(double unix_seconds, google::protobuf::Timestamp* ts) {
  SetTimestamp(unix_seconds, ts);
}

drum::v1::RunState RunStateToProto(storage::RunState state) {
  switch (state) {
    case storage::RunState::kQueued:
      return drum::v1::RUN_STATE_QUEUED;
    case storage::RunState::kRunning:
      return drum::v1::RUN_STATE_RUNNING;
    case storage::RunState::kSucceeded:
      return drum::v1::RUN_STATE_SUCCEEDED;
    case storage::RunState::kFailed:
      return drum::v1::RUN_STATE_FAILED;
    case storage::RunState::kCancelled:
      return drum::v1::RUN_STATE_CANCELLED;
  }
  return drum::v1::RUN_STATE_UNSPECIFIED;
}

std::optional<storage::RunState> RunStateFromProto(drum::v1::RunState state) {
  switch (state) {
    case drum::v1::RUN_STATE_QUEUED:
      return storage::RunState::kQueued;
    case drum::v1::RUN_STATE_RUNNING:
      return storage::RunState::kRunning;
    case drum::v1::RUN_STATE_SUCCEEDED:
      return storage::RunState::kSucceeded;
    case drum::v1::RUN_STATE_FAILED:
      return storage::RunState::kFailed;
    case drum::v1::RUN_STATE_CANCELLED:
      return storage::RunState::kCancelled;
    default:
      return std::nullopt;
  }
}

drum::v1::Run RunToProto(const storage::RunRecord& r, int64_t sample_count, bool with_scene) {
  drum::v1::Run run;
  run.set_id(r.id);
  run.set_state(RunStateToProto(r.state));
  run.set_failure_reason(r.failure_reason);
  if (r.created_at > 0) SetTimestamp(r.created_at, run.mutable_create_time());
  if (r.started_at > 0) SetTimestamp(r.started_at, run.mutable_start_time());
  if (r.finished_at > 0) SetTimestamp(r.finished_at, run.mutable_finish_time());
  if (r.state == storage::RunState::kRunning) {
    drum::v1::RunProgress* p = run.mutable_progress();
    p->set_phase(r.progress_phase);
    p->set_sim_time(r.progress_sim_time);
    p->set_end_time(r.progress_end_time);
    p->set_steps_per_second(r.progress_steps_per_second);
    p->set_eta_seconds(r.progress_eta_seconds);
  }
  run.set_worker(r.worker);
  if (!r.summary_json.empty()) SummaryFromJson(r.summary_json, run.mutable_summary());
  if (with_scene) run.set_scene_json(r.scene_json);
  run.set_request_id(r.request_id);
  run.set_attempts(r.attempts);
  run.set_interruptions(r.interruptions);
  run.set_owner(r.owner);
  run.set_slurm_job_id(r.slurm_job_id);
  run.set_cancel_requested(r.cancel_requested);
  run.set_sample_count(sample_count < 0 ? 0 : sample_count);
  run.set_sweep_id(r.sweep_id);
  run.set_sweep_point(static_cast<int32_t>(r.sweep_point));
  return run;
}

drum::v1::RunProgress ProgressToProto(const engine::Progress& p) {
  drum::v1::RunProgress out;
  out.set_phase(p.phase != nullptr ? p.phase : "");
  out.set_sim_time(p.sim_time);
  out.set_end_time(p.end_time);
  out.set_step(p.step);
  out.set_steps_per_second(p.steps_per_second);
  out.set_eta_seconds(p.eta_seconds);
  return out;
}

engine::Progress ProgressFromProto(const drum::v1::RunProgress& m) {
  engine::Progress p;
  p.phase = m.phase() == "settling" ? "settling" : m.phase() == "running" ? "running" : "";
  p.sim_time = m.sim_time();
  p.end_time = m.end_time();
  p.step = m.step();
  p.steps_per_second = m.steps_per_second();
  p.eta_seconds = m.eta_seconds();
  return p;
}

}  // namespace drum::server
