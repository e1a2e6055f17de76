// Statement: one compiled SQLite statement with bind / step / column helpers, and
// StatementCache: the per-connection cache that compiles each SQL text once.
//
// Thread-safety: none. A Statement, a StatementCache and every ScopedStatement
// handed out by it belong to one connection (Database), and that connection must be
// used by one thread at a time (the owner's mutex or lease guarantees this).
#ifndef DRUM_STORAGE_STATEMENT_H_
#define DRUM_STORAGE_STATEMENT_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>

#include "base/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace drum::storage {

// Maps a SQLite result code (primary or extended) to a drum Status, with
// sqlite3_errmsg(db) (db may be null) and `context` in the message:
// BUSY/LOCKED -> UNAVAILABLE, CORRUPT/NOTADB -> DATA_LOSS,
// CONSTRAINT_PRIMARYKEY/UNIQUE -> ALREADY_EXISTS, other CONSTRAINT ->
// FAILED_PRECONDITION, FULL -> RESOURCE_EXHAUSTED, READONLY -> FAILED_PRECONDITION
// ("store is read-only: ..."), anything else -> INTERNAL.
Status SqliteStatus(int rc, sqlite3* db, std::string_view context);

// `text` with every byte that does not start a valid UTF-8 sequence (RFC 3629)
// replaced by U+FFFD; `text` itself when it is valid. *repaired (may be null)
// says whether anything was replaced.
std::string RepairUtf8(std::string_view text, bool* repaired = nullptr);

// A compiled statement. Non-copyable, non-movable (cached statements are handed out
// by pointer). Placeholders are numbered ?1, ?2, ... and bound by that number.
class Statement {
 public:
  // Compiles the first statement in `sql` (trailing text must be empty/whitespace).
  static StatusOr<std::unique_ptr<Statement>> Prepare(sqlite3* db, std::string_view sql);

  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  // Binding never fails on its own: the first bind error is remembered and returned
  // by the next Step()/Run(), so call sites stay linear.
  void BindInt64(int index, int64_t value);
  void BindDouble(int index, double value);  // NaN is stored as NULL (SQLite's rule)
  void BindText(int index, std::string_view value);
  void BindTextOrNull(int index, std::string_view value);  // "" binds NULL
  void BindNull(int index);

  // Advances: true if a row is available, false when done.
  StatusOr<bool> Step();
  // Steps to completion, discarding any rows (for INSERT/UPDATE/DELETE).
  Status Run();

  // Column accessors for the current row (0-based).
  bool ColumnIsNull(int index) const;
  int64_t ColumnInt64(int index) const;  // NULL -> 0
  double ColumnDouble(int index) const;  // NULL -> 0
  // NULL -> ""; text that is not valid UTF-8 (a store edited by hand, a disk
  // error) comes back repaired by RepairUtf8, so every string the store returns
  // can go into a protobuf message.
  std::string ColumnText(int index) const;

  // Ends the current execution (releasing its read snapshot) and clears bindings.
  void Reset();

  // Result code (extended) of the last Step(); SQLITE_OK before any.
  int last_result_code() const { return last_rc_; }
  const std::string& sql() const { return sql_; }

 private:
  Statement(sqlite3* db, sqlite3_stmt* stmt, std::string sql);
  void NoteBind(int rc, int index);

  sqlite3* const db_;         // not owned
  sqlite3_stmt* const stmt_;  // owned, finalized in the destructor
  const std::string sql_;
  Status bind_status_;
  int last_rc_ = 0;
};

// A borrowed cached Statement for one execution: resets it (ending the execution and
// its read snapshot, clearing bindings) on destruction. Movable, not copyable. At
// most one ScopedStatement per SQL text may be alive on a connection at a time.
class ScopedStatement {
 public:
  explicit ScopedStatement(Statement* statement) : statement_(statement) {}
  ScopedStatement(ScopedStatement&& other) noexcept : statement_(other.statement_) {
    other.statement_ = nullptr;
  }
  ScopedStatement& operator=(ScopedStatement&& other) noexcept;
  ScopedStatement(const ScopedStatement&) = delete;
  ScopedStatement& operator=(const ScopedStatement&) = delete;
  ~ScopedStatement() {
    if (statement_ != nullptr) statement_->Reset();
  }

  Statement* operator->() const { return statement_; }
  Statement& operator*() const { return *statement_; }

 private:
  Statement* statement_;  // not owned; owned by the StatementCache
};

// Compiles each distinct SQL text once per connection and keeps it until the cache is
// destroyed (which must happen before the connection is closed).
class StatementCache {
 public:
  explicit StatementCache(sqlite3* db) : db_(db) {}
  StatementCache(const StatementCache&) = delete;
  StatementCache& operator=(const StatementCache&) = delete;

  // The statement for `sql`, compiled on first use, reset and ready to bind.
  StatusOr<ScopedStatement> Get(std::string_view sql);
  size_t size() const { return statements_.size(); }
  void Clear() { statements_.clear(); }

 private:
  sqlite3* const db_;  // not owned
  std::unordered_map<std::string, std::unique_ptr<Statement>> statements_;
};

}  // namespace drum::storage

#endif  // DRUM_STORAGE_STATEMENT_H_
