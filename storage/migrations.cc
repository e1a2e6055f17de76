#include "storage/migrations.h"

#include <string>

#include "storage/transaction.h"

namespace drum::storage {
namespace {

// Version 1: runs (the job queue too) and their samples. Times are REAL unix seconds.
// Sample observables are nullable because SQLite stores NaN as NULL (a diverging run
// may report NaN); the store reads NULL back as NaN.
constexpr const char kSchemaV1[] = R"sql(
CREATE TABLE runs (
  id TEXT PRIMARY KEY NOT NULL,
  request_id TEXT UNIQUE,
  state TEXT NOT NULL
    CHECK (state IN ('QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED')),
  scene_json TEXT NOT NULL,
  created_at REAL NOT NULL,
  started_at REAL,
  finished_at REAL,
  queue_seq INTEGER NOT NULL UNIQUE,
  failure_reason TEXT,
  worker TEXT,
  attempts INTEGER NOT NULL DEFAULT 0,
  cancel_requested INTEGER NOT NULL DEFAULT 0 CHECK (cancel_requested IN (0, 1)),
  progress_sim_time REAL,
  progress_end_time REAL,
  progress_steps_per_second REAL,
  progress_eta_seconds REAL,
  progress_phase TEXT,
  summary_json TEXT
) STRICT;
CREATE INDEX runs_by_state ON runs (state, queue_seq);
CREATE TABLE samples (
  run_id TEXT NOT NULL REFERENCES runs (id) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  time REAL,
  step INTEGER NOT NULL,
  kinetic_translational REAL,
  kinetic_rotational REAL,
  kinetic_rigid REAL,
  potential REAL,
  com_x REAL,
  com_y REAL,
  com_z REAL,
  surface_angle REAL,
  PRIMARY KEY (run_id, idx)
) STRICT, WITHOUT ROWID;
)sql";

// Version 2: sweeps and their fits; runs learn which sweep point they are.
// The fit key uses an expression index because UNIQUE treats NULLs as distinct and
// the model fit's forcing_key is NULL: ifnull() makes (sweep, 'model', NULL) unique.
constexpr const char kSchemaV2[] = R"sql(
CREATE TABLE sweeps (
  id TEXT PRIMARY KEY NOT NULL,
  request_id TEXT UNIQUE,
  seq INTEGER NOT NULL UNIQUE,
  spec_json TEXT NOT NULL,
  state TEXT NOT NULL
    CHECK (state IN ('QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED')),
  created_at REAL NOT NULL,
  finished_at REAL,
  failure_reason TEXT
) STRICT;
CREATE TABLE fits (
  id INTEGER PRIMARY KEY,
  sweep_id TEXT NOT NULL REFERENCES sweeps (id) ON DELETE CASCADE,
  kind TEXT NOT NULL CHECK (kind IN ('omega_c', 'model')),
  forcing_key TEXT,
  result_json TEXT NOT NULL,
  created_at REAL NOT NULL,
  updated_at REAL NOT NULL,
  CHECK ((kind = 'model') = (forcing_key IS NULL))
) STRICT;
CREATE UNIQUE INDEX fits_key ON fits (sweep_id, kind, ifnull(forcing_key, ''));
ALTER TABLE runs ADD COLUMN sweep_id TEXT REFERENCES sweeps (id);
ALTER TABLE runs ADD COLUMN sweep_point INTEGER;
CREATE INDEX runs_by_sweep ON runs (sweep_id, sweep_point) WHERE sweep_id IS NOT NULL;
)sql";

// Version 3: how many times the daemon stopped without a drain (crash, kill -9,
// OOM) while a run was RUNNING; RequeueInterrupted fails a run that reaches the
// limit instead of requeueing it forever.
constexpr const char kSchemaV3[] = R"sql(
ALTER TABLE runs ADD COLUMN interruptions INTEGER NOT NULL DEFAULT 0;
)sql";

// Version 4: who created each run and sweep (drumsimd --tokens: the token's user
// name; "" without tokens and for rows written before v4). Sweep points carry
// their sweep's owner. CancelRun / CancelSweep compare it with the caller.
constexpr const char kSchemaV4[] = R"sql(
ALTER TABLE runs ADD COLUMN owner TEXT NOT NULL DEFAULT '';
ALTER TABLE sweeps ADD COLUMN owner TEXT NOT NULL DEFAULT '';
)sql";

// Version 5: the samples' contact observables (engine::Sample, kSampleFields):
// elastic_energy (J), contacts_per_particle and wall_contacts_per_particle (1).
// Rows from before have NULL there: absent, read as NaN.
constexpr const char kSchemaV5[] = R"sql(
ALTER TABLE samples ADD COLUMN elastic_energy REAL;
ALTER TABLE samples ADD COLUMN contacts_per_particle REAL;
ALTER TABLE samples ADD COLUMN wall_contacts_per_particle REAL;
)sql";

// Version 6: the Slurm job (drumsimd --executor slurm) that holds or last held
// the run; '' for runs of the local executor. A QUEUED run with a job id is
// pending in Slurm and is not claimed again (RunStore::ClaimNextQueued).
constexpr const char kSchemaV6[] = R"sql(
ALTER TABLE runs ADD COLUMN slurm_job_id TEXT NOT NULL DEFAULT '';
)sql";

// Version 7: the run's label (drumsim submit --name; a sweep point's is
// "<sweep name or id>/<forcing>/<omega>"), not unique; '' for older runs. The
// partial index serves `drumsim list --name` without growing with unnamed runs.
constexpr const char kSchemaV7[] = R"sql(
ALTER TABLE runs ADD COLUMN name TEXT NOT NULL DEFAULT '';
CREATE INDEX runs_by_name ON runs (name, queue_seq) WHERE name <> '';
)sql";

// Version 8: a third fit kind, "onset" (the refined onset of continuous flow per
// forcing, server/sweep/sweep_fits.h). SQLite cannot change a CHECK constraint in
// place, so the fits table is rebuilt with the same columns, rows and index.
constexpr const char kSchemaV8[] = R"sql(
CREATE TABLE fits_v8 (
  id INTEGER PRIMARY KEY,
  sweep_id TEXT NOT NULL REFERENCES sweeps (id) ON DELETE CASCADE,
  kind TEXT NOT NULL CHECK (kind IN ('omega_c', 'model', 'onset')),
  forcing_key TEXT,
  result_json TEXT NOT NULL,
  created_at REAL NOT NULL,
  updated_at REAL NOT NULL,
  CHECK ((kind = 'model') = (forcing_key IS NULL))
) STRICT;
INSERT INTO fits_v8 (id, sweep_id, kind, forcing_key, result_json, created_at, updated_at)
  SELECT id, sweep_id, kind, forcing_key, result_json, created_at, updated_at FROM fits;
DROP TABLE fits;
ALTER TABLE fits_v8 RENAME TO fits;
CREATE UNIQUE INDEX fits_key ON fits (sweep_id, kind, ifnull(forcing_key, ''));
)sql";

// Applies the step that produces `version` from `version - 1`, in one transaction.
// The version is re-read under the write lock: if another process has already done
// this step, it is skipped.
Status ApplyStep(Database& db, int version, const char* sql) {
  Transaction txn(db);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<int> current = ReadSchemaVersion(db);
  if (!current.ok()) return current.status();
  if (*current >= version) return txn.Commit();
  if (*current != version - 1) {
    return Status::Internal("schema version changed to " + std::to_string(*current) +
                            " during migration to " + std::to_string(version));
  }
  DRUM_RETURN_IF_ERROR(db.Execute(sql));
  DRUM_RETURN_IF_ERROR(db.Execute("PRAGMA user_version = " + std::to_string(version)));
  return txn.Commit();
}

}  // namespace

StatusOr<int> ReadSchemaVersion(Database& db) {
  StatusOr<int64_t> version = db.QueryInt64("PRAGMA user_version");
  if (!version.ok()) return version.status();
  return static_cast<int>(*version);
}

Status MigrateTo(Database& db, int target_version) {
  if (target_version < 1 || target_version > kSchemaVersion) {
    return Status::InvalidArgument("no schema version " + std::to_string(target_version));
  }
  StatusOr<int> version = ReadSchemaVersion(db);
  if (!version.ok()) return version.status();
  if (*version < 0) {
    return Status::DataLoss(db.path() + " has schema version " + std::to_string(*version) +
                            ": not a drumsim store");
  }
  if (*version > kSchemaVersion) {
    return Status::FailedPrecondition(
        db.path() + " has schema version " + std::to_string(*version) +
        ", newer than the newest this drumsim knows (" + std::to_string(kSchemaVersion) +
        "); refusing to open it so its data stay intact. Use a newer drumsim.");
  }
  if (*version > target_version) {
    return Status::FailedPrecondition("cannot downgrade " + db.path() + " from schema version " +
                                      std::to_string(*version) + " to " +
                                      std::to_string(target_version));
  }
  switch (*version) {
    case 0:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 1, kSchemaV1));
      if (target_version == 1) return Status::Ok();
      [[fallthrough]];
    case 1:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 2, kSchemaV2));
      if (target_version == 2) return Status::Ok();
      [[fallthrough]];
    case 2:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 3, kSchemaV3));
      if (target_version == 3) return Status::Ok();
      [[fallthrough]];
    case 3:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 4, kSchemaV4));
      if (target_version == 4) return Status::Ok();
      [[fallthrough]];
    case 4:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 5, kSchemaV5));
      if (target_version == 5) return Status::Ok();
      [[fallthrough]];
    case 5:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 6, kSchemaV6));
      if (target_version == 6) return Status::Ok();
      [[fallthrough]];
    case 6:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 7, kSchemaV7));
      if (target_version == 7) return Status::Ok();
      [[fallthrough]];
    case 7:
      DRUM_RETURN_IF_ERROR(ApplyStep(db, 8, kSchemaV8));
      [[fallthrough]];
    case kSchemaVersion:
      break;
  }
  return Status::Ok();
}

Status Migrate(Database& db) { return MigrateTo(db, kSchemaVersion); }

}  // namespace drum::storage
