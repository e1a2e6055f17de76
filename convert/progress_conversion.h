// engine::Progress <-> drum.v1.RunProgress: a run's progress report as the
// engine makes it and as the service sends it (a worker process to the daemon,
// the daemon to watchers, the CLI's live view back to the engine's struct).
// Units: s of simulated time, steps/s, s of wall time. Reentrant.
#ifndef DRUM_CONVERT_PROGRESS_CONVERSION_H_
#define DRUM_CONVERT_PROGRESS_CONVERSION_H_

#include "drum/v1/drum_service.pb.h"
#include "engine/run_scene.h"

namespace drum {

drum::v1::RunProgress ProgressToProto(const engine::Progress& progress);
// Progress::phase points at a static string: "settling", "running", or "" for
// anything else.
engine::Progress ProgressFromProto(const drum::v1::RunProgress& progress);

}  // namespace drum

#endif  // DRUM_CONVERT_PROGRESS_CONVERSION_H_
