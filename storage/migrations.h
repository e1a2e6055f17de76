// Schema migrations for the run store, driven by PRAGMA user_version.
//
// Version history (docs/storage.md has the full SQL):
//   0  empty file
//   1  runs (also the job queue), samples
//   2  sweeps, fits; runs.sweep_id / runs.sweep_point
//   3  runs.interruptions
//   4  runs.owner, sweeps.owner ('' for older rows)
//   5  samples.elastic_energy, contacts_per_particle, wall_contacts_per_particle (NULL = absent)
//   6  runs.slurm_job_id ('' for runs of the local executor)
//   7  runs.name ('' for older runs) and its partial index runs_by_name
// Each step runs in its own BEGIN IMMEDIATE transaction ending with
// PRAGMA user_version = N, so a crash mid-migration leaves the previous version
// intact, and two processes migrating the same file at once do each step once.
//
// Thread-safety: as the Database passed in.
#ifndef DRUM_STORAGE_MIGRATIONS_H_
#define DRUM_STORAGE_MIGRATIONS_H_

#include "base/status.h"
#include "storage/database.h"

namespace drum::storage {

// The schema version this build writes and the newest it can read.
inline constexpr int kSchemaVersion = 8;

// PRAGMA user_version of the open file.
StatusOr<int> ReadSchemaVersion(Database& db);

// Brings the file to kSchemaVersion. FAILED_PRECONDITION if the file's version is
// newer than kSchemaVersion (written by a newer drumsim: refusing protects its data),
// DATA_LOSS if the version is negative (not a file we wrote).
Status Migrate(Database& db);

// Brings the file to `target_version` (0 < target <= kSchemaVersion), for tests that
// need a file at an old version. Never downgrades: FAILED_PRECONDITION if newer.
Status MigrateTo(Database& db, int target_version);

}  // namespace drum::storage

#endif  // DRUM_STORAGE_MIGRATIONS_H_
