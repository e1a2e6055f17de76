#include "storage/database.h"

#include <sqlite3.h>

#include <utility>

namespace drum::storage {

StatusOr<Database> Database::Open(const std::string& path, const Options& options) {
  sqlite3* raw = nullptr;
  int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX;
  if (options.create) flags |= SQLITE_OPEN_CREATE;
  int rc = sqlite3_open_v2(path.c_str(), &raw, flags, nullptr);
  if (rc != SQLITE_OK) {
    Status s = SqliteStatus(rc, raw, "open " + path);
    sqlite3_close(raw);
    return s;
  }
  sqlite3_extended_result_codes(raw, 1);
  sqlite3_busy_timeout(raw, options.busy_timeout_ms);
  Database db(raw, path);

  // journal_mode answers with the mode now in force; anything but "wal" (e.g. an
  // in-memory database) means the durability argument above does not hold.
  // WAL is a property of the file: a reader connection only checks it (setting it
  // could need a lock); the first read-write connection switches the file over.
  StatusOr<std::string> mode =
      db.QueryText(options.query_only ? "PRAGMA journal_mode" : "PRAGMA journal_mode=WAL");
  if (!mode.ok()) return mode.status();
  if (*mode != "wal") {
    return Status::Internal("cannot enable WAL for " + path + " (journal_mode=" + *mode + ")");
  }
  DRUM_RETURN_IF_ERROR(
      db.Execute(options.sync_full ? "PRAGMA synchronous=FULL" : "PRAGMA synchronous=NORMAL"));
  DRUM_RETURN_IF_ERROR(db.Execute("PRAGMA foreign_keys=ON"));
  if (options.query_only) DRUM_RETURN_IF_ERROR(db.Execute("PRAGMA query_only=ON"));
  return db;
}

Database::Database(sqlite3* db, std::string path)
    : db_(db), path_(std::move(path)), cache_(std::make_unique<StatementCache>(db)) {}

Database::Database(Database&& other) noexcept
    : db_(other.db_), path_(std::move(other.path_)), cache_(std::move(other.cache_)) {
  other.db_ = nullptr;
}

Database& Database::operator=(Database&& other) noexcept {
  if (this != &other) {
    Close();
    db_ = other.db_;
    path_ = std::move(other.path_);
    cache_ = std::move(other.cache_);
    other.db_ = nullptr;
  }
  return *this;
}

Database::~Database() { Close(); }

void Database::Close() {
  cache_.reset();  // statements must be finalized before the connection closes
  if (db_ != nullptr) {
    sqlite3_close(db_);
    db_ = nullptr;
  }
}

Status Database::Execute(std::string_view sql) {
  std::string text(sql);
  char* error = nullptr;
  int rc = sqlite3_exec(db_, text.c_str(), nullptr, nullptr, &error);
  if (rc != SQLITE_OK) {
    std::string context = text.size() > 80 ? text.substr(0, 80) + "..." : text;
    if (error != nullptr) {
      context += " (";
      context += error;
      context += ")";
    }
    sqlite3_free(error);
    return SqliteStatus(sqlite3_extended_errcode(db_), db_, context);
  }
  return Status::Ok();
}

StatusOr<ScopedStatement> Database::Prepare(std::string_view sql) { return cache_->Get(sql); }

StatusOr<int64_t> Database::QueryInt64(std::string_view sql) {
  StatusOr<ScopedStatement> stmt = Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = (*stmt)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no row for " + std::string(sql));
  return (*stmt)->ColumnInt64(0);
}

StatusOr<std::string> Database::QueryText(std::string_view sql) {
  StatusOr<ScopedStatement> stmt = Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = (*stmt)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no row for " + std::string(sql));
  return (*stmt)->ColumnText(0);
}

int64_t Database::Changes() const { return sqlite3_changes64(db_); }

bool Database::InTransaction() const { return sqlite3_get_autocommit(db_) == 0; }

}  // namespace drum::storage
