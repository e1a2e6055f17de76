#include "storage/migrations.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include "engine/sample.h"
#include "storage/database.h"
#include "storage/run_store.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using testing::TempDir;

// The store fixtures: a small store of each past schema version as that
// version wrote it (tests/storage/fixtures/vN.db, made once by
// make_fixtures.py from the migrations' history and never regenerated). A
// test works on a copy in its temporary directory.
std::string CopyFixture(int version, const TempDir& dir) {
  const std::string from =
      std::string(DRUM_STORAGE_FIXTURES) + "/v" + std::to_string(version) + ".db";
  const std::string to = dir.File("v" + std::to_string(version) + ".db");
  std::error_code ec;
  std::filesystem::copy_file(from, to, std::filesystem::copy_options::overwrite_existing, ec);
  EXPECT_FALSE(ec) << from << ": " << ec.message();
  std::filesystem::permissions(
      to, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write, ec);
  return to;
}

// Runs `sql` on the file with the plain C API (default rollback journal), as an old build would.
void WriteRawFile(const std::string& path, const char* sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  int rc = sqlite3_exec(db, sql, nullptr, nullptr, &error);
  std::string message = error != nullptr ? error : "";
  sqlite3_free(error);
  sqlite3_close(db);
  ASSERT_EQ(rc, SQLITE_OK) << message;
}

std::vector<std::string> Columns(Database& db, const std::string& table) {
  std::vector<std::string> names;
  StatusOr<ScopedStatement> s = db.Prepare("SELECT name FROM pragma_table_info(?1) ORDER BY cid");
  EXPECT_TRUE(s.ok());
  (*s)->BindText(1, table);
  while (*(*s)->Step()) names.push_back((*s)->ColumnText(0));
  return names;
}

// (strict, without_rowid) from PRAGMA table_list (SQLite >= 3.37).
std::pair<bool, bool> TableFlags(Database& db, const std::string& table) {
  StatusOr<ScopedStatement> s =
      db.Prepare("SELECT strict, wr FROM pragma_table_list WHERE schema = 'main' AND name = ?1");
  EXPECT_TRUE(s.ok());
  (*s)->BindText(1, table);
  EXPECT_TRUE(*(*s)->Step()) << "no table " << table;
  return {(*s)->ColumnInt64(0) != 0, (*s)->ColumnInt64(1) != 0};
}

std::set<std::string> Tables(Database& db) {
  std::set<std::string> names;
  StatusOr<ScopedStatement> s = db.Prepare(
      "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%'");
  EXPECT_TRUE(s.ok());
  while (*(*s)->Step()) names.insert((*s)->ColumnText(0));
  return names;
}

void ExpectCurrentSchema(Database& db) {
  EXPECT_EQ(*ReadSchemaVersion(db), kSchemaVersion);
  EXPECT_EQ(*db.QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(Tables(db), (std::set<std::string>{"runs", "samples", "sweeps", "fits"}));
  EXPECT_EQ(Columns(db, "runs"), (std::vector<std::string>{"id",
                                                           "request_id",
                                                           "state",
                                                           "scene_json",
                                                           "created_at",
                                                           "started_at",
                                                           "finished_at",
                                                           "queue_seq",
                                                           "failure_reason",
                                                           "worker",
                                                           "attempts",
                                                           "cancel_requested",
                                                           "progress_sim_time",
                                                           "progress_end_time",
                                                           "progress_steps_per_second",
                                                           "progress_eta_seconds",
                                                           "progress_phase",
                                                           "summary_json",
                                                           "sweep_id",
                                                           "sweep_point",
                                                           "interruptions",
                                                           "owner",
                                                           "slurm_job_id",
                                                           "name"}));
  EXPECT_EQ(Columns(db, "samples"),
            (std::vector<std::string>{"run_id", "idx", "time", "step", "kinetic_translational",
                                      "kinetic_rotational", "kinetic_rigid", "potential", "com_x",
                                      "com_y", "com_z", "surface_angle", "elastic_energy",
                                      "contacts_per_particle", "wall_contacts_per_particle"}));
  EXPECT_EQ(Columns(db, "sweeps"),
            (std::vector<std::string>{"id", "request_id", "seq", "spec_json", "state", "created_at",
                                      "finished_at", "failure_reason", "owner"}));
  EXPECT_EQ(Columns(db, "fits"),
            (std::vector<std::string>{"id", "sweep_id", "kind", "forcing_key", "result_json",
                                      "created_at", "updated_at"}));
  for (const char* table : {"runs", "sweeps", "fits"}) {
    EXPECT_EQ(TableFlags(db, table), std::make_pair(true, false)) << table;
  }
  EXPECT_EQ(TableFlags(db, "samples"), std::make_pair(true, true));
  EXPECT_EQ(*db.QueryText("PRAGMA integrity_check"), "ok");
  EXPECT_EQ(*db.QueryInt64("SELECT count(*) FROM pragma_foreign_key_check"), 0);
}

TEST(MigrationsTest, FromEmptyFile) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("new.db"));
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), 0);
  ASSERT_TRUE(Migrate(*db).ok());
  ExpectCurrentSchema(*db);
  // Migrating again is a no-op.
  ASSERT_TRUE(Migrate(*db).ok());
  ExpectCurrentSchema(*db);
}

TEST(MigrationsTest, RunStoreOpenCreatesParentDirsAndMigrates) {
  TempDir dir;
  std::string path = dir.path() + "/a/b/store.db";
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  store->reset();
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
}

TEST(MigrationsTest, FromV1Fixture) {
  TempDir dir;
  std::string path = CopyFixture(1, dir);
  {
    StatusOr<Database> db = Database::Open(path);
    ASSERT_TRUE(db.ok());
    EXPECT_EQ(*ReadSchemaVersion(*db), 1);
  }
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  // Old data survive and read through the new schema.
  StatusOr<RunRecord> a = (*store)->GetRun("run-00000000000a");
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_EQ(a->request_id, "req-a");
  EXPECT_EQ(a->state, RunState::kSucceeded);
  EXPECT_EQ(a->summary_json, R"({"regime":"rolling"})");
  EXPECT_EQ(a->sweep_id, "");
  EXPECT_EQ(a->sweep_point, -1);
  EXPECT_EQ(a->interruptions, 0);  // v3's column, defaulted for old rows
  EXPECT_EQ(a->owner, "");         // v4's column, defaulted for old rows
  EXPECT_EQ(a->finished_at, 102.0);
  EXPECT_EQ((*store)->SampleCount("run-00000000000a"), 2);
  StatusOr<std::vector<drum::engine::Sample>> samples =
      (*store)->ReadSamples("run-00000000000a", 1, 0);
  ASSERT_TRUE(samples.ok());
  ASSERT_EQ(samples->size(), 1u);
  EXPECT_EQ((*samples)[0].step, 200);
  EXPECT_EQ((*samples)[0].surface_angle, 36.0);
  // The queue continues after the old runs: the queued v1 run is claimed first.
  StatusOr<RunRecord> c = (*store)->CreateRun("{}", "", "", -1, nullptr);
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->queue_seq, 3);
  StatusOr<std::optional<RunRecord>> claimed = (*store)->ClaimNextQueued("w1");
  ASSERT_TRUE(claimed.ok() && claimed->has_value());
  EXPECT_EQ((*claimed)->id, "run-00000000000b");
  // New tables work.
  StatusOr<SweepRecord> sweep = (*store)->CreateSweep("{}", "", {"{}"}, nullptr);
  ASSERT_TRUE(sweep.ok()) << sweep.status().ToString();
  store->reset();

  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
}

// A v3 store (before owners) with a run and a sweep: v4 gives both owner ''.
TEST(MigrationsTest, FromV3OldRowsGetAnEmptyOwner) {
  TempDir dir;
  const std::string path = CopyFixture(3, dir);
  {
    StatusOr<Database> db = Database::Open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_EQ(*ReadSchemaVersion(*db), 3);
  }
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  StatusOr<RunRecord> run = (*store)->GetRun("run-00000000000a");
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  EXPECT_EQ(run->owner, "");
  StatusOr<SweepRecord> sweep = (*store)->GetSweep("sweep-00000000000a");
  ASSERT_TRUE(sweep.ok());
  EXPECT_EQ(sweep->owner, "");
  StatusOr<RunRecord> owned = (*store)->CreateRun("{}", "", "", -1, nullptr, "alice");
  ASSERT_TRUE(owned.ok());
  EXPECT_EQ(owned->owner, "alice");
  EXPECT_EQ(run->slurm_job_id, "") << "version 6: old rows have no Slurm job";
  store->reset();
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
}

// A v6 store (before names): v7 gives its runs the name '' (no name) and keeps
// the rest; a new run stores its name.
TEST(MigrationsTest, FromV6OldRunsHaveNoName) {
  TempDir dir;
  const std::string path = CopyFixture(6, dir);
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  StatusOr<RunRecord> run = (*store)->GetRun("run-00000000000a");
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  EXPECT_EQ(run->name, "");
  EXPECT_EQ(run->owner, "bob");
  EXPECT_EQ(run->slurm_job_id, "4242");
  StatusOr<RunRecord> named = (*store)->CreateRun("{}", "", "", -1, nullptr, "", "warm-up");
  ASSERT_TRUE(named.ok());
  EXPECT_EQ((*store)->GetRun(named->id)->name, "warm-up");
  store->reset();
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM sqlite_schema WHERE name = 'runs_by_name'"), 1);
}

// A v7 store (fit kinds omega_c and model only): v8 rebuilds the fits table,
// keeping every row, its id and times and the unique key, and takes onset fits.
TEST(MigrationsTest, FromV7FitsKeepTheirRowsAndTakeOnsetFits) {
  TempDir dir;
  const std::string path = CopyFixture(7, dir);
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  StatusOr<std::vector<FitRecord>> fits = (*store)->ListFits("sweep-00000000000a");
  ASSERT_TRUE(fits.ok()) << fits.status().ToString();
  ASSERT_EQ(fits->size(), 2u);
  EXPECT_EQ((*fits)[0].kind, "model");
  EXPECT_EQ((*fits)[0].result_json, "{\"r1\":1.4}");
  EXPECT_EQ((*fits)[1].kind, "omega_c");
  EXPECT_EQ((*fits)[1].forcing_key, "A=0,f=120");
  EXPECT_EQ((*fits)[1].created_at, 2.0);
  EXPECT_EQ((*fits)[1].updated_at, 3.0);
  StatusOr<FitRecord> onset =
      (*store)->UpsertFit("sweep-00000000000a", "onset", "A=0,f=120", "{\"rule\":\"x\"}");
  ASSERT_TRUE(onset.ok()) << onset.status().ToString();
  EXPECT_EQ((*store)->GetFit("sweep-00000000000a", "onset", "A=0,f=120")->result_json,
            "{\"rule\":\"x\"}");
  // The key is still unique: an upsert of the old omega_c fit replaces it.
  ASSERT_TRUE((*store)->UpsertFit("sweep-00000000000a", "omega_c", "A=0,f=120", "{}").ok());
  EXPECT_EQ((*store)->ListFits("sweep-00000000000a")->size(), 3u);
  EXPECT_FALSE((*store)->UpsertFit("sweep-00000000000a", "onset", "", "{}").ok());
  store->reset();
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM sqlite_schema WHERE name = 'fits_key'"), 1);
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM sqlite_schema WHERE name = 'fits_v8'"), 0);
}

// A v4 store (before the contact observables) with a sample: v5 adds the
// columns; the old sample reads them as absent (NaN), new samples keep them.
TEST(MigrationsTest, FromV4OldSamplesHaveTheContactObservablesAbsent) {
  TempDir dir;
  const std::string path = CopyFixture(4, dir);
  {
    StatusOr<Database> db = Database::Open(path);
    ASSERT_TRUE(db.ok());
    ASSERT_EQ(*ReadSchemaVersion(*db), 4);
  }
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  drum::engine::Sample next;
  next.index = 1;
  next.step = 200;
  next.elastic_energy = 2.5e-9;
  next.contacts_per_particle = 4.25;
  next.wall_contacts_per_particle = 0.125;
  ASSERT_TRUE((*store)->AppendSamples("run-00000000000a", {next}).ok());
  StatusOr<std::vector<drum::engine::Sample>> samples =
      (*store)->ReadSamples("run-00000000000a", 0, 0);
  ASSERT_TRUE(samples.ok());
  ASSERT_EQ(samples->size(), 2u);
  EXPECT_EQ((*samples)[0].surface_angle, 35.5);
  EXPECT_TRUE(std::isnan((*samples)[0].elastic_energy));
  EXPECT_TRUE(std::isnan((*samples)[0].contacts_per_particle));
  EXPECT_TRUE(std::isnan((*samples)[0].wall_contacts_per_particle));
  EXPECT_TRUE(drum::engine::SameSample((*samples)[1], next));
  store->reset();
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  ExpectCurrentSchema(*db);
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM samples WHERE elastic_energy IS NULL"), 1);
}

// Every past version's fixture opens, migrates to the current schema and keeps
// its rows; the migrated file equals the schema a new store gets.
TEST(MigrationsTest, EveryPastVersionFixtureMigrates) {
  for (int version = 1; version < kSchemaVersion; ++version) {
    SCOPED_TRACE("v" + std::to_string(version));
    TempDir dir;
    const std::string path = CopyFixture(version, dir);
    int64_t runs = 0, samples = 0;
    {
      StatusOr<Database> db = Database::Open(path);
      ASSERT_TRUE(db.ok());
      ASSERT_EQ(*ReadSchemaVersion(*db), version);
      runs = *db->QueryInt64("SELECT count(*) FROM runs");
      samples = *db->QueryInt64("SELECT count(*) FROM samples");
      EXPECT_GT(runs, 0);
    }
    StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
    ASSERT_TRUE(store.ok()) << store.status().ToString();
    StatusOr<RunRecord> a = (*store)->GetRun("run-00000000000a");
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    EXPECT_EQ((*store)->CountRuns(std::nullopt), runs);
    EXPECT_EQ((*store)->SampleCount("run-00000000000a"), samples);
    StatusOr<RunRecord> added = (*store)->CreateRun("{}", "", "", -1, nullptr);
    ASSERT_TRUE(added.ok()) << added.status().ToString();
    EXPECT_EQ(added->queue_seq, runs + 1);
    store->reset();
    StatusOr<Database> db = Database::Open(path);
    ASSERT_TRUE(db.ok());
    ExpectCurrentSchema(*db);
    StatusOr<Database> fresh = Database::Open(dir.File("fresh.db"));
    ASSERT_TRUE(fresh.ok() && Migrate(*fresh).ok());
    for (const char* table : {"runs", "samples", "sweeps", "fits"}) {
      EXPECT_EQ(Columns(*db, table), Columns(*fresh, table)) << table;
    }
  }
}

// The samples table has one column per engine::kSampleFields entry, in order
// (the key field is `idx`).
TEST(MigrationsTest, SampleColumnsFollowTheFieldTable) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("new.db"));
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE(Migrate(*db).ok());
  std::vector<std::string> expected = {"run_id"};
  for (const drum::engine::SampleField& f : drum::engine::kSampleFields) {
    expected.push_back(f.kind == drum::engine::SampleKind::kKey ? "idx" : std::string(f.name));
  }
  EXPECT_EQ(Columns(*db, "samples"), expected);
}

TEST(MigrationsTest, CodeV1MatchesFrozenFixture) {
  TempDir dir;
  StatusOr<Database> fixture = Database::Open(CopyFixture(1, dir));
  StatusOr<Database> fresh = Database::Open(dir.File("fresh.db"));
  ASSERT_TRUE(fixture.ok() && fresh.ok());
  ASSERT_TRUE(MigrateTo(*fresh, 1).ok());
  EXPECT_EQ(*ReadSchemaVersion(*fresh), 1);
  EXPECT_EQ(Tables(*fresh), Tables(*fixture));
  for (const char* table : {"runs", "samples"}) {
    EXPECT_EQ(Columns(*fresh, table), Columns(*fixture, table)) << table;
  }
}

TEST(MigrationsTest, RefusesNewerVersion) {
  TempDir dir;
  std::string path = CopyFixture(1, dir);
  WriteRawFile(path, ("PRAGMA user_version = " + std::to_string(kSchemaVersion + 1) + ";").c_str());
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(store.status().message().find("newer"), std::string::npos) << store.status().message();
  // The file is left as it was.
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), kSchemaVersion + 1);
  EXPECT_EQ(Tables(*db), (std::set<std::string>{"runs", "samples"}));
}

TEST(MigrationsTest, NegativeVersionIsDataLoss) {
  TempDir dir;
  WriteRawFile(dir.File("odd.db"), "PRAGMA user_version = -3;");
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(dir.File("odd.db"));
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss);
}

TEST(MigrationsTest, FailedStepRollsBackWhole) {
  TempDir dir;
  // A v1 file that happens to hold a table named like one v2 creates, so step 2
  // fails after its first statements would have run.
  std::string path = CopyFixture(1, dir);
  WriteRawFile(path, "CREATE TABLE fits (x INTEGER);");
  StatusOr<std::unique_ptr<RunStore>> store = RunStore::Open(path);
  ASSERT_FALSE(store.ok());
  StatusOr<Database> db = Database::Open(path);
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(*ReadSchemaVersion(*db), 1);
  EXPECT_EQ(Tables(*db), (std::set<std::string>{"runs", "samples", "fits"}));  // no sweeps
  EXPECT_EQ(Columns(*db, "runs").size(), 18u);  // no sweep columns added
}

TEST(MigrationsTest, MigrateToRejectsBadTargetsAndDowngrade) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(MigrateTo(*db, 0).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(MigrateTo(*db, kSchemaVersion + 1).code(), StatusCode::kInvalidArgument);
  ASSERT_TRUE(Migrate(*db).ok());
  EXPECT_EQ(MigrateTo(*db, 1).code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace drum::storage
