// Conversions between the store's records, the engine's values and drum.v1 messages.
#ifndef DRUM_SERVER_RECORDS_RUN_CONVERSION_H_
#define DRUM_SERVER_RECORDS_RUN_CONVERSION_H_

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "convert/progress_conversion.h"
#include "convert/sample_conversion.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/run_scene.h"
#include "engine/sample.h"
#include "storage/run_store.h"

namespace drum::server {

// Unix seconds (UTC) -> Timestamp.
void UnixToTimestamp(double unix_seconds, google::protobuf::Timestamp* ts);

drum::v1::RunState RunStateToProto(storage::RunState state);
// nullopt for RUN_STATE_UNSPECIFIED (and any unknown number).
std::optional<storage::RunState> RunStateFromProto(drum::v1::RunState state);

// The proto Run for a stored record. `sample_count` fills Run.sample_count.
// summary_json (convert/summary_conversion.h: any of its forms) fills Run.summary; progress is set
// only while the run is RUNNING. `with_scene` false gives the basic view (RUN_VIEW_BASIC: no
// scene_json).
drum::v1::Run RunToProto(const storage::RunRecord& record, int64_t sample_count,
                         bool with_scene = true);

// Samples: drum::SampleToProto / SampleFromProto (convert/sample_conversion.h);
// progress: drum::ProgressToProto / ProgressFromProto (convert/progress_conversion.h).

// The JSON stored as RunRecord::summary_json: the engine summary plus, when the
// analysis classified the run, "regime". Keys: delta_k_min (null when not valid),
// particle_steps_per_second, steps, wall_seconds, settle_steps,
// settle_wall_seconds, bed_from_cache, dt_over_critical, warnings, build_version,
// regime.

}  // namespace drum::server

#endif  // DRUM_SERVER_RECORDS_RUN_CONVERSION_H_
