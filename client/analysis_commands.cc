// Registration point of model/fit/plot; empty in this commit.
#include "client/commands.h"
namespace drum::client {
void AddAnalysisCommands(CLI::App&, int*) {}
}  // namespace drum::client
