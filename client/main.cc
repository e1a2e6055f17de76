// drumsim: local runs, analysis, and the client of drumsimd.
#include <CLI/CLI.hpp>

#include "client/cli_errors.h"
#include "client/commands.h"
#include "engine/run_scene.h"

int main(int argc, char** argv) {
  CLI::App app{
      "drumsim: rotating-drum DEM simulations (local runs, analysis, and drumsimd client)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("drumsim ") + drum::engine::BuildVersion());
  app.failure_message(drum::client::ParseFailureMessage);  // the one error format
  int exit_code = 0;
  drum::client::AddRunCommands(app, &exit_code);
  drum::client::AddAnalysisCommands(app, &exit_code);
  drum::client::AddServiceCommands(app, &exit_code);
  drum::client::AddResponseCommands(app, &exit_code);
  drum::client::AddMonitorCommands(app, &exit_code);
  drum::client::AddAnalyzeCommand(app, &exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help / --version exit 0; every usage error exits 2 (client/cli_errors.h).
    const int code = app.exit(e);
    return code == 0 ? drum::client::kExitOk : drum::client::kExitUsage;
  }
  return exit_code;
}
