// RunStore (storage/run_store.h), its fits (one per sweep, kind and forcing; upsert, delete, read).
#include <algorithm>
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
using internal::kFitColumns;
using internal::ReadFit;
using internal::Sql;

StatusOr<FitRecord> RunStore::UpsertFit(const std::string& sweep_id, const std::string& kind,
                                        const std::string& forcing_key,
                                        const std::string& result_json) {
  if (kind == "omega_c" || kind == "onset") {
    if (forcing_key.empty())
      return Status::InvalidArgument("an " + kind + " fit needs a forcing_key");
  } else if (kind == "model") {
    if (!forcing_key.empty()) return Status::InvalidArgument("the model fit has no forcing_key");
  } else {
    return Status::InvalidArgument("unknown fit kind \"" + kind + "\"");
  }
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<bool> known = Exists(*writer_, "SELECT 1 FROM sweeps WHERE id = ?1", sweep_id);
  if (!known.ok()) return known.status();
  if (!*known) return Status::NotFound("no sweep " + sweep_id);
  FitRecord fit;
  {
    // The conflict target names the fits_key expression index (see migrations.cc).
    StatusOr<ScopedStatement> s = writer_->Prepare(
        Sql("INSERT INTO fits (sweep_id, kind, forcing_key, result_json, created_at, updated_at) "
            "VALUES (?1, ?2, ?3, ?4, ?5, ?5) "
            "ON CONFLICT (sweep_id, kind, ifnull(forcing_key, '')) DO UPDATE SET "
            "result_json = excluded.result_json, updated_at = excluded.updated_at RETURNING ",
            kFitColumns, ""));
    if (!s.ok()) return s.status();
    (*s)->BindText(1, sweep_id);
    (*s)->BindText(2, kind);
    (*s)->BindTextOrNull(3, forcing_key);
    (*s)->BindText(4, result_json);
    (*s)->BindDouble(5, Now());
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) return Status::Internal("upsert of a fit returned no row");
    fit = ReadFit(**s);
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return fit;
}

Status RunStore::DeleteFit(const std::string& sweep_id, const std::string& kind,
                           const std::string& forcing_key) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "DELETE FROM fits WHERE sweep_id = ?1 AND kind = ?2 AND ifnull(forcing_key, '') = ?3 "
      "RETURNING id");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, sweep_id);
  (*s)->BindText(2, kind);
  (*s)->BindText(3, forcing_key);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no " + kind + " fit of sweep " + sweep_id);
  return (*s)->Run();
}

StatusOr<FitRecord> RunStore::GetFit(const std::string& sweep_id, const std::string& kind,
                                     const std::string& forcing_key) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return GetFitOn(reader->db(), sweep_id, kind, forcing_key);
}

StatusOr<std::vector<FitRecord>> RunStore::ListFits(const std::string& sweep_id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(
      Sql("SELECT ", kFitColumns,
          " FROM fits WHERE sweep_id = ?1 ORDER BY kind, ifnull(forcing_key, '')"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, sweep_id);
  std::vector<FitRecord> fits;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    fits.push_back(ReadFit(**s));
  }
  return fits;
}

}  // namespace drum::storage
