// drumsimd: the drumsim simulation service (docs/service.md).
#include "server/daemon/daemon.h"

int main(int argc, char** argv) { return drum::server::DaemonMain(argc, argv); }
