// How drumsim shows a drumsimd run (`get`, `list`, `watch`): the key-value text
// view, the table row of `list` (and `get -o csv`), the JSON form, and the facts
// the wide view reads from the run's resolved scene. docs/cli.md, "Output formats".
//
// Units: A in um, f in Hz, Omega in rpm, times in s.
#ifndef DRUM_CLIENT_RUN_VIEW_H_
#define DRUM_CLIENT_RUN_VIEW_H_

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/table_output.h"
#include "drum/v1/drum_service.pb.h"

namespace drum::client {

// The run as JSON: the proto's JSON mapping (proto field names, every field) with
// the state by its short name, the summary in its one JSON form
// (convert/summary_conversion.h), the resolved scene as the object "scene" and
// "build_version", the engine build that made the result ("" until finished).
nlohmann::json RunToJson(const drum::v1::Run& run);

// "2h05m", "3m07s", "12s"; "?" if negative or not finite.
std::string FormatDuration(double seconds);

// The rotating phase's length from a resolved scene: time.duration if > 0, else
// time.turns at drum.omega_rpm; 0 if unknown.
double PlannedDuration(const std::string& scene_json);

// What the wide view adds, from the resolved scene (NaN / -1 when the run was
// listed without it) and the timestamps.
struct RunFacts {
  double amplitude_um;  // vibration.amplitude
  double frequency_hz;  // vibration.frequency
  double omega_rpm;     // drum.omega_rpm
  long long particles;  // the summary's count, else the scene's; -1 if unknown
  double elapsed_s;     // start to finish (to now while RUNNING); NaN if never started
};
RunFacts FactsOf(const drum::v1::Run& run);

// The key-value view of `get -o text` (with `wide`: the RunFacts lines too) on stdout.
void PrintRunText(const drum::v1::Run& run, bool wide);

// The table of `list` and `get -o csv`: ID, NAME, STATE, OWNER, SAMPLES, CREATED,
// DETAIL; wide and csv add A_UM, F_HZ, OMEGA_RPM, PARTICLES, WORKER, ELAPSED, SWEEP,
// BUILD (the engine build that made the result).
Table RunTable(const std::vector<drum::v1::Run>& runs);

}  // namespace drum::client

#endif  // DRUM_CLIENT_RUN_VIEW_H_
