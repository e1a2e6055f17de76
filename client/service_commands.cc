// Registration point of the service client commands; empty in this commit.
#include "client/commands.h"
namespace drum::client {
void AddServiceCommands(CLI::App&, int*) {}
}  // namespace drum::client
