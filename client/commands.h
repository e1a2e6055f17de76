// The registration functions of drumsim's subcommand groups. Each registers
// its subcommands on `app`; a subcommand's callback stores the process exit
// code in *exit_code (0 success; see docs/cli.md for the codes).
// AddAnalysisCommands is in client/analysis_cli.cc; the files of each group:
// client/CMakeLists.txt.
#ifndef DRUM_CLIENT_COMMANDS_H_
#define DRUM_CLIENT_COMMANDS_H_

#include <CLI/CLI.hpp>

namespace drum::client {

void AddRunCommands(CLI::App& app, int* exit_code);          // run, scene, bench
void AddAnalysisCommands(CLI::App& app, int* exit_code);     // model, fit, plot (also run, sweep)
void AddServiceCommands(CLI::App& app, int* exit_code);      // submit, watch, get, ...
void AddResponseCommands(CLI::App& app, int* exit_code);     // vibration-response
void AddBenchPriceCommand(CLI::App* bench, int* exit_code);  // bench price (bench_price.cc)
void AddMonitorCommands(CLI::App& app, int* exit_code);      // monitor (monitor_commands.cc)
void AddAnalyzeCommand(CLI::App& app, int* exit_code);       // analyze (analyze_commands.cc)

}  // namespace drum::client

#endif  // DRUM_CLIENT_COMMANDS_H_
