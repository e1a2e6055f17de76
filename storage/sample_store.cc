// RunStore (storage/run_store.h), its samples (append in batches, copy, delete a tail, read,
// count).
#include <algorithm>
#include <limits>
#include <string>
#include <string_view>
#include <utility>

#include "storage/database.h"
#include "storage/run_store.h"
#include "storage/run_store_rows.h"
#include "storage/statement.h"
#include "storage/transaction.h"

namespace drum::storage {

using internal::Exists;
using internal::Sql;

namespace {

// The samples table's value columns, one per engine::kSampleFields entry in its
// order (the key field is the column `idx`): the one list ReadSample, the
// insert binds and CopySamples use.
std::string_view SampleColumn(const drum::engine::SampleField& f) {
  return f.kind == drum::engine::SampleKind::kKey ? std::string_view("idx") : f.name;
}

const std::string& SampleColumns() {
  static const std::string columns = [] {
    std::string out;
    for (const drum::engine::SampleField& f : drum::engine::kSampleFields) {
      if (!out.empty()) out += ", ";
      out += SampleColumn(f);
    }
    return out;
  }();
  return columns;
}

// "?2, ?3, ...": the placeholders of SampleColumns() after ?1 (the run id).
const std::string& SamplePlaceholders() {
  static const std::string placeholders = [] {
    std::string out;
    for (size_t i = 0; i < drum::engine::kSampleFields.size(); ++i) {
      out += (i == 0 ? "?" : ", ?") + std::to_string(i + 2);
    }
    return out;
  }();
  return placeholders;
}

// SQLite stores NaN as NULL; read it back as NaN.
double SampleValue(const Statement& s, int column) {
  return s.ColumnIsNull(column) ? std::numeric_limits<double>::quiet_NaN() : s.ColumnDouble(column);
}

// Reads a row of SampleColumns(); NULL (an absent field: a row from before its
// column existed, or a NaN) reads as NaN.
drum::engine::Sample ReadSample(const Statement& s) {
  drum::engine::Sample x;
  int column = 0;
  for (const drum::engine::SampleField& f : drum::engine::kSampleFields) {
    if (f.is_integer()) {
      x.*f.int_member = s.ColumnInt64(column++);
    } else {
      x.*f.double_member = SampleValue(s, column++);
    }
  }
  return x;
}

}  // namespace

Status RunStore::AppendSamples(const std::string& run_id,
                               const std::vector<drum::engine::Sample>& batch) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<bool> known = Exists(*writer_, "SELECT 1 FROM runs WHERE id = ?1", run_id);
  if (!known.ok()) return known.status();
  if (!*known) return Status::NotFound("no run " + run_id);
  if (batch.empty()) return Status::Ok();  // nothing written; the rollback is harmless
  {
    StatusOr<ScopedStatement> s =
        writer_->Prepare(Sql("INSERT OR IGNORE INTO samples (run_id, ", SampleColumns(),
                             ") VALUES (?1, " + SamplePlaceholders() + ")"));
    if (!s.ok()) return s.status();
    for (const drum::engine::Sample& x : batch) {
      (*s)->Reset();
      (*s)->BindText(1, run_id);
      int param = 2;
      for (const drum::engine::SampleField& f : drum::engine::kSampleFields) {
        if (f.is_integer()) {
          (*s)->BindInt64(param++, x.*f.int_member);
        } else {
          (*s)->BindDouble(param++, x.*f.double_member);  // NaN (absent) is stored as NULL
        }
      }
      DRUM_RETURN_IF_ERROR((*s)->Run());
    }
  }
  return txn.Commit();
}

Status RunStore::CopySamples(const std::string& from_run, const std::string& to_run) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s =
      writer_->Prepare(Sql("INSERT OR IGNORE INTO samples (run_id, ", SampleColumns(),
                           ") SELECT ?2, " + SampleColumns() + " FROM samples WHERE run_id = ?1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, from_run);
  (*s)->BindText(2, to_run);
  return (*s)->Run();
}

Status RunStore::DeleteSamplesFrom(const std::string& run_id, int64_t from_index) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s =
      writer_->Prepare("DELETE FROM samples WHERE run_id = ?1 AND idx >= ?2");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, run_id);
  (*s)->BindInt64(2, from_index);
  return (*s)->Run();
}

StatusOr<std::vector<drum::engine::Sample>> RunStore::ReadSamples(const std::string& run_id,
                                                                  int64_t from_index,
                                                                  int64_t limit) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  std::vector<drum::engine::Sample> samples;
  {
    StatusOr<ScopedStatement> s = reader->db().Prepare(
        Sql("SELECT ", SampleColumns(),
            " FROM samples WHERE run_id = ?1 AND idx >= ?2 ORDER BY idx LIMIT ?3"));
    if (!s.ok()) return s.status();
    (*s)->BindText(1, run_id);
    (*s)->BindInt64(2, from_index);
    (*s)->BindInt64(3, limit > 0 ? limit : -1);  // a negative LIMIT means none
    while (true) {
      StatusOr<bool> row = (*s)->Step();
      if (!row.ok()) return row.status();
      if (!*row) break;
      samples.push_back(ReadSample(**s));
    }
  }
  if (samples.empty()) {
    // Runs are never deleted, so checking after the read cannot race.
    StatusOr<bool> known = Exists(reader->db(), "SELECT 1 FROM runs WHERE id = ?1", run_id);
    if (!known.ok()) return known.status();
    if (!*known) return Status::NotFound("no run " + run_id);
  }
  return samples;
}

int64_t RunStore::SampleCount(const std::string& run_id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return -1;
  StatusOr<ScopedStatement> s =
      reader->db().Prepare("SELECT count(*) FROM samples WHERE run_id = ?1");
  if (!s.ok()) return -1;
  (*s)->BindText(1, run_id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok() || !*row) return -1;
  return (*s)->ColumnInt64(0);
}

}  // namespace drum::storage
