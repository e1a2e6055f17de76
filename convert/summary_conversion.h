// engine::RunSummary -> drum.v1.RunSummary, and the summary's one JSON form.
//
// drum.v1.RunSummary (proto/drum/v1/drum_service.proto) is the one list of a
// run's summary fields. SummaryToProto is the one place where each field's
// value is set from the engine's outcome; the JSON that the store keeps in
// runs.summary_json, that `drumsim run` writes as summary.json and that
// `drumsim get -o json` shows is that message in protobuf's JSON mapping
// (util::MessageToJsonString, proto field names, every field printed; fields
// with presence only when set), with one deviation from the mapping: 64-bit
// integers are JSON numbers, not strings, so that every reader of the stored
// summaries gets numbers (every count is far below 2^53; the seed is a uint64,
// read exactly by nlohmann::json and Python). SummaryFromJson accepts both, so a
// summary printed by the canonical mapping loads too, and so do the summaries
// older builds stored (the same key names; null for an absent value).
//
// A new summary field: one field in the proto and one line in SummaryToProto.
//
// Thread safety: reentrant. Needs the engine's headers and drum_proto; the
// engine itself knows nothing of protobuf.
#ifndef DRUM_CONVERT_SUMMARY_CONVERSION_H_
#define DRUM_CONVERT_SUMMARY_CONVERSION_H_

#include <nlohmann/json.hpp>
#include <string>

#include "base/status.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/run_scene.h"
#include "engine/scene.h"

namespace drum {

// The summary of a run of `scene` (seed and particle count come from it).
drum::v1::RunSummary SummaryToProto(const engine::Scene& scene, const engine::RunSummary& summary);

// The JSON form described above, as an object and as compact text.
nlohmann::json SummaryToJson(const drum::v1::RunSummary& summary);
std::string SummaryToJsonText(const drum::v1::RunSummary& summary);

// Parses a stored or written summary (any of the forms above) into *out,
// ignoring unknown keys (summary.json's run fields: status, failure_reason,
// scene). INVALID_ARGUMENT with protobuf's message when the text is not such
// a JSON object; *out is then cleared.
Status SummaryFromJson(const std::string& text, drum::v1::RunSummary* out);

}  // namespace drum

#endif  // DRUM_CONVERT_SUMMARY_CONVERSION_H_
