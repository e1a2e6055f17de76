// Transaction: RAII SQLite transaction that rolls back unless committed.
//
//   Transaction txn(db);                 // BEGIN IMMEDIATE by default
//   DRUM_RETURN_IF_ERROR(txn.Begin());
//   ... writes ...
//   DRUM_RETURN_IF_ERROR(txn.Commit());  // early returns above roll back
//
// IMMEDIATE takes the write lock at BEGIN, so a read-then-write transaction can never
// fail half-way with SQLITE_BUSY_SNAPSHOT; the busy timeout applies to BEGIN itself.
// Thread-safety: as the Database it wraps (one thread at a time). Not nestable.
#ifndef DRUM_STORAGE_TRANSACTION_H_
#define DRUM_STORAGE_TRANSACTION_H_

#include "base/status.h"
#include "storage/database.h"

namespace drum::storage {

class Transaction {
 public:
  enum class Mode { kDeferred, kImmediate, kExclusive };

  explicit Transaction(Database& db, Mode mode = Mode::kImmediate) : db_(db), mode_(mode) {}
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  ~Transaction() {
    if (active_) (void)Rollback();
  }

  Status Begin() {
    if (active_) return Status::FailedPrecondition("transaction already begun");
    const char* sql = mode_ == Mode::kDeferred    ? "BEGIN DEFERRED"
                      : mode_ == Mode::kExclusive ? "BEGIN EXCLUSIVE"
                                                  : "BEGIN IMMEDIATE";
    DRUM_RETURN_IF_ERROR(db_.Execute(sql));
    active_ = true;
    return Status::Ok();
  }

  // On failure (e.g. UNAVAILABLE) the transaction stays open and the destructor
  // rolls it back, unless SQLite already did.
  Status Commit() {
    if (!active_) return Status::FailedPrecondition("no transaction to commit");
    Status s = db_.Execute("COMMIT");
    if (s.ok() || !db_.InTransaction()) active_ = false;
    return s;
  }

  Status Rollback() {
    if (!active_) return Status::Ok();
    active_ = false;
    // SQLite may already have rolled back on some errors (e.g. SQLITE_FULL).
    if (!db_.InTransaction()) return Status::Ok();
    return db_.Execute("ROLLBACK");
  }

  bool active() const { return active_; }

 private:
  Database& db_;
  const Mode mode_;
  bool active_ = false;
};

}  // namespace drum::storage

#endif  // DRUM_STORAGE_TRANSACTION_H_
