// engine::Sample <-> drum.v1.Sample, by field name: the engine's field table
// (engine/sample.h, kSampleFields) is walked and each field is matched to the
// drum.v1.Sample field of the same name through the descriptor (as
// convert/scene_conversion.cc does for the scene), so a new observable needs no
// code here. A proto field with presence (`optional`) is left unset for an
// absent (NaN) value and reads back as NaN when unset; plain fields carry NaN
// as it is.
//
// Used by the daemon (run hub, worker streams) and the CLI (export and watch
// lines read the proto back into engine::Sample to print it with the one CSV
// writer). Thread safety: reentrant.
#ifndef DRUM_CONVERT_SAMPLE_CONVERSION_H_
#define DRUM_CONVERT_SAMPLE_CONVERSION_H_

#include <string>

#include "base/status.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/sample.h"

namespace drum {

drum::v1::Sample SampleToProto(const engine::Sample& sample);
engine::Sample SampleFromProto(const drum::v1::Sample& sample);

// OK when every kSampleFields entry has a drum.v1.Sample field of its name and
// type (int64 / double) and the message has no other fields; else INTERNAL
// naming the first mismatch (tests check it; the conversion skips such fields).
Status CheckSampleProtoMatchesFieldTable();

}  // namespace drum

#endif  // DRUM_CONVERT_SAMPLE_CONVERSION_H_
