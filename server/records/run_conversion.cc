#include "server/records/run_conversion.h"

#include <cmath>

#include "convert/summary_conversion.h"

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
  if (!r.summary_json.empty()) (void)SummaryFromJson(r.summary_json, run.mutable_summary());
  if (with_scene) run.set_scene_json(r.scene_json);
  run.set_request_id(r.request_id);
  run.set_attempts(r.attempts);
  run.set_interruptions(r.interruptions);
  run.set_owner(r.owner);
  run.set_slurm_job_id(r.slurm_job_id);
  run.set_name(r.name);
  run.set_cancel_requested(r.cancel_requested);
  run.set_sample_count(sample_count < 0 ? 0 : sample_count);
  run.set_sweep_id(r.sweep_id);
  run.set_sweep_point(static_cast<int32_t>(r.sweep_point));
  return run;
}

}  // namespace drum::server
