// Helpers shared by drumsim's analysis commands (client/model_commands.cc,
// client/fit_commands.cc, client/plot_commands.cc): range checks that name the
// flag, the model's parameter flags, and the registration functions
// AddAnalysisCommands (client/commands.h) calls. Errors and exit codes:
// client/cli_errors.h (2 invalid input, 1 files and gnuplot).
#ifndef DRUM_CLIENT_ANALYSIS_CLI_H_
#define DRUM_CLIENT_ANALYSIS_CLI_H_

#include <CLI/CLI.hpp>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"
#include "client/cli_errors.h"
#include "engine/analysis/selkov_model.h"

namespace drum::client {

inline constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// m g d for the default grains (d = 1 mm, 2500 kg/m^3), J: docs/science.md section 4.
inline constexpr double kDefaultEnergyScale = 1.308997e-6 * 9.81 * 1e-3;

// `v` as a JSON number, null if it is not finite.
inline nlohmann::json JsonNum(double v) {
  if (!std::isfinite(v)) return nullptr;
  return v;
}

// INVALID_ARGUMENT "FLAG = V is out of range (allowed: ALLOWED)" unless lo <= v <= hi.
Status CheckRange(const std::string& flag, double v, double lo, double hi,
                  const std::string& allowed);

// INVALID_ARGUMENT if one of the files PREFIX + suffixes would overwrite `input`.
Status CheckOutputsSpareInput(const std::string& prefix, const std::vector<std::string>& suffixes,
                              const std::string& input);

// --eps, --r1, --r2, --k into *p (the model's parameters, defaults the study's).
void AddModelParamOptions(CLI::App* cmd, analysis::SelkovParams* p);

// `model simulate|critical|fit` (client/model_commands.cc).
void AddModelCommands(CLI::App& app, int* exit_code);
// `fit` (client/fit_commands.cc).
void AddFitCommand(CLI::App& app, int* exit_code);
// `plot kt|hinge|critical|model|run|sweep` (client/plot_commands.cc).
void AddPlotCommands(CLI::App& app, int* exit_code);

}  // namespace drum::client

#endif  // DRUM_CLIENT_ANALYSIS_CLI_H_
