#include "storage/database.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <fstream>
#include <limits>

#include "storage/statement.h"
#include "storage/transaction.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using testing::TempDir;

TEST(DatabaseTest, OpenAppliesPragmas) {
  TempDir dir;
  ASSERT_TRUE(dir.ok());
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok()) << db.status().ToString();
  EXPECT_EQ(*db->QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(*db->QueryInt64("PRAGMA synchronous"), 1);  // NORMAL
  EXPECT_EQ(*db->QueryInt64("PRAGMA foreign_keys"), 1);
  EXPECT_EQ(*db->QueryInt64("PRAGMA busy_timeout"), 5000);
}

TEST(DatabaseTest, SyncFullOption) {
  TempDir dir;
  Database::Options options;
  options.sync_full = true;
  StatusOr<Database> db = Database::Open(dir.File("a.db"), options);
  ASSERT_TRUE(db.ok()) << db.status().ToString();
  EXPECT_EQ(*db->QueryInt64("PRAGMA synchronous"), 2);  // FULL
}

TEST(DatabaseTest, QueryOnlyConnectionRefusesWrites) {
  TempDir dir;
  StatusOr<Database> writer = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(writer.ok());
  ASSERT_TRUE(writer->Execute("CREATE TABLE t (x INTEGER) STRICT").ok());
  Database::Options options;
  options.create = false;
  options.query_only = true;
  StatusOr<Database> reader = Database::Open(dir.File("a.db"), options);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  EXPECT_FALSE(reader->Execute("INSERT INTO t VALUES (1)").ok());
  EXPECT_EQ(*reader->QueryInt64("SELECT count(*) FROM t"), 0);
}

TEST(DatabaseTest, MissingFileWithoutCreateFails) {
  TempDir dir;
  Database::Options options;
  options.create = false;
  EXPECT_FALSE(Database::Open(dir.File("missing.db"), options).ok());
}

TEST(DatabaseTest, NotADatabaseIsDataLoss) {
  TempDir dir;
  {
    std::ofstream out(dir.File("junk.db"));
    for (int i = 0; i < 200; ++i) out << "this is not an SQLite database file at all\n";
  }
  StatusOr<Database> db = Database::Open(dir.File("junk.db"));
  ASSERT_FALSE(db.ok());
  EXPECT_EQ(db.status().code(), StatusCode::kDataLoss) << db.status().ToString();
}

TEST(DatabaseTest, MoveKeepsConnectionAndCache) {
  TempDir dir;
  StatusOr<Database> opened = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(opened.ok());
  Database a = std::move(*opened);
  ASSERT_TRUE(a.Execute("CREATE TABLE t (x INTEGER) STRICT; INSERT INTO t VALUES (7)").ok());
  Database b = std::move(a);
  EXPECT_EQ(a.handle(), nullptr);
  EXPECT_EQ(*b.QueryInt64("SELECT x FROM t"), 7);
}

TEST(StatementTest, BindAndColumnRoundTrip) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE(db->Execute("CREATE TABLE t (i INTEGER, r REAL, s TEXT) STRICT").ok());
  {
    StatusOr<ScopedStatement> s = db->Prepare("INSERT INTO t VALUES (?1, ?2, ?3)");
    ASSERT_TRUE(s.ok());
    (*s)->BindInt64(1, int64_t{1} << 40);
    (*s)->BindDouble(2, 2.5);
    (*s)->BindText(3, std::string_view("h\0llo", 5));
    ASSERT_TRUE((*s)->Run().ok());
  }
  {
    StatusOr<ScopedStatement> s = db->Prepare("INSERT INTO t VALUES (?1, ?2, ?3)");
    ASSERT_TRUE(s.ok());
    (*s)->BindNull(1);
    (*s)->BindDouble(2, std::numeric_limits<double>::quiet_NaN());  // stored as NULL
    (*s)->BindTextOrNull(3, "");
    ASSERT_TRUE((*s)->Run().ok());
  }
  StatusOr<ScopedStatement> s = db->Prepare("SELECT i, r, s FROM t ORDER BY rowid");
  ASSERT_TRUE(s.ok());
  ASSERT_TRUE(*(*s)->Step());
  EXPECT_EQ((*s)->ColumnInt64(0), int64_t{1} << 40);
  EXPECT_EQ((*s)->ColumnDouble(1), 2.5);
  EXPECT_EQ((*s)->ColumnText(2), std::string("h\0llo", 5));
  ASSERT_TRUE(*(*s)->Step());
  EXPECT_TRUE((*s)->ColumnIsNull(0));
  EXPECT_TRUE((*s)->ColumnIsNull(1));
  EXPECT_TRUE((*s)->ColumnIsNull(2));
  EXPECT_EQ((*s)->ColumnText(2), "");
  EXPECT_FALSE(*(*s)->Step());
}

TEST(StatementTest, CacheCompilesEachTextOnce) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok());
  Statement* first = nullptr;
  {
    StatusOr<ScopedStatement> s = db->Prepare("SELECT 1 + ?1");
    ASSERT_TRUE(s.ok());
    first = &**s;
    (*s)->BindInt64(1, 1);
    ASSERT_TRUE(*(*s)->Step());
    EXPECT_EQ((*s)->ColumnInt64(0), 2);
  }
  StatusOr<ScopedStatement> again = db->Prepare("SELECT 1 + ?1");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(&**again, first);
  // Handed out reset, with bindings cleared: 1 + NULL is NULL.
  ASSERT_TRUE(*(*again)->Step());
  EXPECT_TRUE((*again)->ColumnIsNull(0));
}

TEST(StatementTest, ErrorsMapToStatusCodes) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok());
  EXPECT_EQ(db->Prepare("SELECT 1; SELECT 2").status().code(), StatusCode::kInvalidArgument);
  EXPECT_FALSE(db->Prepare("SELEKT 1").ok());
  ASSERT_TRUE(db->Execute("CREATE TABLE t (x INTEGER PRIMARY KEY, y INTEGER NOT NULL) STRICT; "
                          "INSERT INTO t VALUES (1, 1)")
                  .ok());
  EXPECT_EQ(db->Execute("INSERT INTO t VALUES (1, 2)").code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(db->Execute("INSERT INTO t VALUES (2, NULL)").code(), StatusCode::kFailedPrecondition);
  StatusOr<ScopedStatement> s = db->Prepare("SELECT ?1");
  ASSERT_TRUE(s.ok());
  (*s)->BindInt64(5, 1);  // out of range: reported by Step
  EXPECT_FALSE((*s)->Step().ok());
}

TEST(TransactionTest, RollsBackUnlessCommitted) {
  TempDir dir;
  StatusOr<Database> db = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(db.ok());
  ASSERT_TRUE(db->Execute("CREATE TABLE t (x INTEGER) STRICT").ok());
  {
    Transaction txn(*db);
    ASSERT_TRUE(txn.Begin().ok());
    EXPECT_TRUE(db->InTransaction());
    ASSERT_TRUE(db->Execute("INSERT INTO t VALUES (1)").ok());
  }
  EXPECT_FALSE(db->InTransaction());
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM t"), 0);
  {
    Transaction txn(*db);
    ASSERT_TRUE(txn.Begin().ok());
    ASSERT_TRUE(db->Execute("INSERT INTO t VALUES (2)").ok());
    ASSERT_TRUE(txn.Commit().ok());
    EXPECT_FALSE(txn.active());
  }
  EXPECT_EQ(*db->QueryInt64("SELECT count(*) FROM t"), 1);
}

TEST(TransactionTest, ImmediateTakesTheWriteLock) {
  TempDir dir;
  StatusOr<Database> a = Database::Open(dir.File("a.db"));
  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(a->Execute("CREATE TABLE t (x INTEGER) STRICT").ok());
  Database::Options quick;
  quick.busy_timeout_ms = 50;
  StatusOr<Database> b = Database::Open(dir.File("a.db"), quick);
  ASSERT_TRUE(b.ok());
  Transaction held(*a);
  ASSERT_TRUE(held.Begin().ok());
  Transaction blocked(*b);
  EXPECT_EQ(blocked.Begin().code(), StatusCode::kUnavailable);
  // A reader is not blocked by the writer (WAL).
  EXPECT_EQ(*b->QueryInt64("SELECT count(*) FROM t"), 0);
  ASSERT_TRUE(held.Commit().ok());
  EXPECT_TRUE(blocked.Begin().ok());
}

}  // namespace
}  // namespace drum::storage
