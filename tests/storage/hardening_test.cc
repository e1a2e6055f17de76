// The store against its callers and its own disk: request ids are scoped per
// owner (rows from before the scoping still match their own owner), and text
// that is not valid UTF-8 comes back repaired (storage/statement.h, RepairUtf8).
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <memory>
#include <string>

#include "storage/run_store.h"
#include "storage/statement.h"
#include "tests/storage/temp_dir.h"

namespace drum::storage {
namespace {

using testing::TempDir;

std::unique_ptr<RunStore> OpenStore(const std::string& path) {
  StatusOr<std::unique_ptr<RunStore>> s = RunStore::Open(path);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? std::move(*s) : nullptr;
}

void Exec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error), SQLITE_OK)
      << (error != nullptr ? error : "") << "\n"
      << sql;
  sqlite3_free(error);
  sqlite3_close(db);
}

TEST(RequestIdScopeTest, EachOwnerHasItsOwnRequestIds) {
  TempDir dir;
  std::unique_ptr<RunStore> store = OpenStore(dir.File("s.db"));
  ASSERT_NE(store, nullptr);
  bool created = false;
  StatusOr<RunRecord> a = store->CreateRun("{}", "id-1", "", -1, &created, "alice");
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_TRUE(created);
  StatusOr<RunRecord> b = store->CreateRun("{}", "id-1", "", -1, &created, "bob");
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_TRUE(created) << "bob's id-1 is not alice's";
  EXPECT_NE(a->id, b->id);
  EXPECT_EQ(b->request_id, "id-1");
  StatusOr<RunRecord> a2 = store->CreateRun("{}", "id-1", "", -1, &created, "alice");
  ASSERT_TRUE(a2.ok());
  EXPECT_FALSE(created);
  EXPECT_EQ(a2->id, a->id);
  // No owner (a daemon without tokens) is an owner of its own.
  StatusOr<RunRecord> none = store->CreateRun("{}", "id-1", "", -1, &created, "");
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(created);
  StatusOr<std::optional<RunRecord>> found = store->FindRunByRequestId("id-1", "bob");
  ASSERT_TRUE(found.ok());
  ASSERT_TRUE(found->has_value());
  EXPECT_EQ((*found)->id, b->id);
  StatusOr<std::optional<RunRecord>> carol = store->FindRunByRequestId("id-1", "carol");
  ASSERT_TRUE(carol.ok());
  EXPECT_FALSE(carol->has_value());

  // Sweeps too.
  StatusOr<SweepRecord> sa = store->CreateSweep("{}", "sw-1", {"{}"}, &created, "alice");
  ASSERT_TRUE(sa.ok()) << sa.status().ToString();
  StatusOr<SweepRecord> sb = store->CreateSweep("{}", "sw-1", {"{}"}, &created, "bob");
  ASSERT_TRUE(sb.ok()) << sb.status().ToString();
  EXPECT_TRUE(created);
  EXPECT_NE(sa->id, sb->id);
  EXPECT_EQ(sb->request_id, "sw-1");
  StatusOr<std::optional<SweepRecord>> fs = store->FindSweepByRequestId("sw-1", "alice");
  ASSERT_TRUE(fs.ok());
  ASSERT_TRUE(fs->has_value());
  EXPECT_EQ((*fs)->id, sa->id);
}

// A row written before the scoping holds the bare id: it is its owner's only.
TEST(RequestIdScopeTest, RowsFromBeforeTheScopingMatchTheirOwnOwner) {
  TempDir dir;
  const std::string path = dir.File("s.db");
  std::string old_id;
  {
    std::unique_ptr<RunStore> store = OpenStore(path);
    ASSERT_NE(store, nullptr);
    StatusOr<RunRecord> r = store->CreateRun("{}", "", "", -1, nullptr, "alice");
    ASSERT_TRUE(r.ok());
    old_id = r->id;
  }
  Exec(path, "UPDATE runs SET request_id = 'legacy' WHERE id = '" + old_id + "'");
  std::unique_ptr<RunStore> store = OpenStore(path);
  ASSERT_NE(store, nullptr);
  bool created = true;
  StatusOr<RunRecord> again = store->CreateRun("{}", "legacy", "", -1, &created, "alice");
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_FALSE(created);
  EXPECT_EQ(again->id, old_id);
  EXPECT_EQ(again->request_id, "legacy");
  StatusOr<RunRecord> bob = store->CreateRun("{}", "legacy", "", -1, &created, "bob");
  ASSERT_TRUE(bob.ok()) << bob.status().ToString();
  EXPECT_TRUE(created);
  EXPECT_NE(bob->id, old_id);
}

TEST(StoredTextTest, RepairUtf8ReplacesEveryInvalidByte) {
  bool repaired = true;
  EXPECT_EQ(RepairUtf8("plain", &repaired), "plain");
  EXPECT_FALSE(repaired);
  EXPECT_EQ(RepairUtf8("\xc3\xa9\xe2\x82\xac\xf0\x9f\x98\x80", &repaired),
            "\xc3\xa9\xe2\x82\xac\xf0\x9f\x98\x80");
  EXPECT_FALSE(repaired);
  const std::string r = "\xef\xbf\xbd";
  EXPECT_EQ(RepairUtf8("A\xff"
                       "B",
                       &repaired),
            "A" + r + "B");
  EXPECT_TRUE(repaired);
  EXPECT_EQ(RepairUtf8("\xc3("), r + "(");                   // a lead byte without its tail
  EXPECT_EQ(RepairUtf8("\xc0\xaf"), r + r);                  // an overlong '/'
  EXPECT_EQ(RepairUtf8("\xed\xa0\x80"), r + r + r);          // a surrogate
  EXPECT_EQ(RepairUtf8("\xf4\x90\x80\x80"), r + r + r + r);  // past U+10FFFF
  EXPECT_EQ(RepairUtf8("ok\xe2\x82"), "ok" + r + r);         // cut short at the end
}

TEST(StoredTextTest, AStoredFieldThatIsNotUtf8IsReadBackRepaired) {
  TempDir dir;
  const std::string path = dir.File("s.db");
  std::string id;
  {
    std::unique_ptr<RunStore> store = OpenStore(path);
    ASSERT_NE(store, nullptr);
    StatusOr<RunRecord> r = store->CreateRun("{}", "", "", -1, nullptr, "alice", "name");
    ASSERT_TRUE(r.ok());
    id = r->id;
  }
  Exec(path, "UPDATE runs SET name = CAST(X'6E61FF6D65' AS TEXT) WHERE id = '" + id + "'");
  std::unique_ptr<RunStore> store = OpenStore(path);
  ASSERT_NE(store, nullptr);
  StatusOr<RunRecord> got = store->GetRun(id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->name, "na\xef\xbf\xbdme");
  StatusOr<std::vector<RunRecord>> list = store->ListRuns(std::nullopt, 0, "", nullptr);
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 1u);
  EXPECT_EQ((*list)[0].name, "na\xef\xbf\xbdme");
}

}  // namespace
}  // namespace drum::storage
