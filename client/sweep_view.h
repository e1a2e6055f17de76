// How drumsim shows a drumsimd sweep (`sweep get`, `sweep list`, `plot sweep`;
// docs/cli.md, "Output formats"): a forcing's name and amplitude, a stored
// Omega_c fit as the analysis struct the fit text and plots take, the JSON form,
// the text view and the tables. Units: A in um, f in Hz, Omega in rpm, energies in J.
#ifndef DRUM_CLIENT_SWEEP_VIEW_H_
#define DRUM_CLIENT_SWEEP_VIEW_H_

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/table_output.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/analysis/hinge_fit.h"

namespace drum::client {

// The forcing's label, else "#INDEX".
std::string ForcingName(const drum::v1::Sweep& s, int index);

// The forcing's amplitude in um (the API stores m); NaN for an index out of range.
double AmplitudeUm(const drum::v1::Sweep& s, int index);

// The stored fit as the analysis struct (for HingeText and the plots).
analysis::HingeFit ToHingeFit(const drum::v1::OmegaCFit& f);

// The sweep as JSON: the proto's JSON mapping with the state and each point's
// run_state by short name and the base scene as the object "base_scene".
nlohmann::json SweepToJson(const drum::v1::Sweep& sweep);

// `sweep get -o text` (with `wide`: the points table's wide columns) on stdout:
// the header lines, the points, Omega_c per forcing and the model fit.
void PrintSweepText(const drum::v1::Sweep& s, bool wide);

// An onset and its bracket: "3.81 (3.75, 3.875]", "<= 1 (always)", "> 10 (never)".
std::string OnsetText(const drum::v1::OnsetBracket& b);
// The stored onset fits, one line per forcing (combined, the band over the
// thresholds, per seed with its refinement points and intermittent speeds).
void PrintOnsetTable(const drum::v1::Sweep& s);

// One row per point: POINT, FORCING, A_UM, F_HZ, OMEGA_RPM, SEED, STATE,
// DELTA_K_MIN_J, REGIME, STRICT, RUN, REASON; wide and csv add each Delta K_min
// definition (LOWEST_J, GAP_MEAN_J, GAP_MEDIAN_J), VIB_FLOOR_J and BUILD (the
// engine build that ran the point).
Table PointTable(const drum::v1::Sweep& s);

// `sweep list`: ID, NAME, STATE, FORCINGS, SPEEDS, DONE, FITS; wide and csv add OWNER,
// PRESET, SEEDS, POINTS.
Table SweepTable(const std::vector<drum::v1::Sweep>& sweeps);

}  // namespace drum::client

#endif  // DRUM_CLIENT_SWEEP_VIEW_H_
