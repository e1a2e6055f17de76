// Run and sweep names (CreateRunRequest.name, CreateSweepRequest.name,
// ListRunsRequest.name; drumsim submit --name, sbatch's --job-name): labels for
// people, not unique, stored in runs.name (docs/storage.md, version 7).
// Pure functions, thread-safe.
#ifndef DRUM_SERVER_RECORDS_RUN_NAME_H_
#define DRUM_SERVER_RECORDS_RUN_NAME_H_

#include <cstddef>
#include <string>

#include "base/status.h"

namespace drum::server {

inline constexpr size_t kMaxRunNameBytes = 128;

// OK for "" (no name) and for at most kMaxRunNameBytes bytes without control
// characters (bytes below 0x20 and 0x7f); else INVALID_ARGUMENT naming `field`,
// the value (echoed safely) and what is allowed.
Status CheckRunName(const std::string& field, const std::string& name);

}  // namespace drum::server

#endif  // DRUM_SERVER_RECORDS_RUN_NAME_H_
