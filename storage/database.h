// Database: one RAII SQLite connection, configured for drumsim's store, with its
// own statement cache.
//
// Durability: Open() sets journal_mode=WAL and synchronous=NORMAL. In WAL mode a
// commit is complete once its frames are written to the -wal file with write(2); with
// NORMAL, SQLite fsyncs only at checkpoints, not at every commit. A crashed or
// SIGKILLed *process* cannot lose those writes: they are already in the kernel's page
// cache, which outlives the process, and the next opener replays the WAL. Only a
// kernel crash or power loss can drop the last few commits (never corrupt the file).
// The daemon's requirement is "survive kill -9 with nothing committed lost", so
// NORMAL is enough and saves an fsync per commit (per sample batch). Options::sync_full
// selects FULL for machines where power loss matters too.
//
// Thread-safety: none; a Database must be used by one thread at a time. It is opened
// with SQLITE_OPEN_NOMUTEX because its owner provides that exclusion.
#ifndef DRUM_STORAGE_DATABASE_H_
#define DRUM_STORAGE_DATABASE_H_

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "base/status.h"
#include "storage/statement.h"

struct sqlite3;

namespace drum::storage {

class Database {
 public:
  struct Options {
    bool create = true;       // create the file if missing
    bool query_only = false;  // PRAGMA query_only=ON: a reader connection
    bool sync_full = false;   // synchronous=FULL instead of NORMAL
    int busy_timeout_ms = 5000;
  };

  // Opens `path` and applies journal_mode=WAL, synchronous, foreign_keys=ON,
  // busy_timeout. DATA_LOSS if the file is not a database, UNAVAILABLE if it is
  // locked beyond the busy timeout, INTERNAL if WAL cannot be enabled.
  static StatusOr<Database> Open(const std::string& path, const Options& options);
  static StatusOr<Database> Open(const std::string& path) { return Open(path, Options()); }

  Database(Database&& other) noexcept;
  Database& operator=(Database&& other) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database();  // finalizes cached statements, then closes

  // Runs one or more SQL statements that return no rows needed (schema, PRAGMA).
  Status Execute(std::string_view sql);

  // The cached statement for `sql`, reset and ready to bind.
  StatusOr<ScopedStatement> Prepare(std::string_view sql);

  // First column of the first row of `sql` (no parameters); NOT_FOUND if no row.
  StatusOr<int64_t> QueryInt64(std::string_view sql);
  StatusOr<std::string> QueryText(std::string_view sql);

  // Rows changed by the last INSERT/UPDATE/DELETE on this connection.
  int64_t Changes() const;
  bool InTransaction() const;  // false in autocommit mode

  sqlite3* handle() const { return db_; }
  const std::string& path() const { return path_; }

 private:
  Database(sqlite3* db, std::string path);
  void Close();

  sqlite3* db_ = nullptr;  // owned
  std::string path_;
  std::unique_ptr<StatementCache> cache_;  // heap-held so ScopedStatements survive a move
};

}  // namespace drum::storage

#endif  // DRUM_STORAGE_DATABASE_H_
