// RunStore (storage/run_store.h), its sweeps (created with their point runs in one transaction,
// state, listing).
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

using internal::ClampPageSize;
using internal::Exists;
using internal::FindByRequestId;
using internal::kSweepColumns;
using internal::ParsePageToken;
using internal::ReadSweep;
using internal::Sql;

StatusOr<SweepRecord> RunStore::CreateSweep(const std::string& spec_json,
                                            const std::string& request_id,
                                            const std::vector<std::string>& point_scene_jsons,
                                            bool* created, const std::string& owner,
                                            const std::string& name,
                                            const std::vector<std::string>& point_labels) {
  if (created != nullptr) *created = false;
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  if (!request_id.empty()) {
    StatusOr<std::string> existing = FindByRequestId(*writer_, "sweeps", request_id, owner);
    if (!existing.ok()) return existing.status();
    if (!existing->empty()) return GetSweepOn(*writer_, *existing);  // txn rolls back
  }
  std::string id;
  for (int attempt = 0;; ++attempt) {
    id = NewId("sweep-");
    StatusOr<bool> taken = Exists(*writer_, "SELECT 1 FROM sweeps WHERE id = ?1", id);
    if (!taken.ok()) return taken.status();
    if (!*taken) break;
    if (attempt == 8) return Status::Internal("cannot draw a fresh sweep id");
  }
  const double now = Now();
  {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        "INSERT INTO sweeps (id, request_id, seq, spec_json, state, created_at, owner) "
        "VALUES (?1, ?2, (SELECT ifnull(max(seq), 0) + 1 FROM sweeps), ?3, 'QUEUED', ?4, ?5)");
    if (!s.ok()) return s.status();
    (*s)->BindText(1, id);
    (*s)->BindTextOrNull(2, internal::StoredRequestKey(owner, request_id));
    (*s)->BindText(3, spec_json);
    (*s)->BindDouble(4, now);
    (*s)->BindText(5, owner);
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  const std::string& prefix = name.empty() ? id : name;
  for (size_t i = 0; i < point_scene_jsons.size(); ++i) {
    const std::string point_name =
        i < point_labels.size() ? prefix + "/" + point_labels[i] : std::string();
    StatusOr<std::string> run = InsertRunLocked(point_scene_jsons[i], "", id,
                                                static_cast<int64_t>(i), now, owner, point_name);
    if (!run.ok()) return run.status();
  }
  StatusOr<SweepRecord> sweep = GetSweepOn(*writer_, id);
  if (!sweep.ok()) return sweep.status();
  DRUM_RETURN_IF_ERROR(txn.Commit());
  if (created != nullptr) *created = true;
  return sweep;
}

StatusOr<std::vector<RunRecord>> RunStore::AddSweepPoints(
    const std::string& sweep_id, const std::vector<NewSweepPoint>& points) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<SweepRecord> sweep = GetSweepOn(*writer_, sweep_id);
  if (!sweep.ok()) return sweep.status();
  if (IsTerminal(sweep->state)) {
    return Status::FailedPrecondition("sweep " + sweep_id + " is " + RunStateName(sweep->state) +
                                      ": no points can be added");
  }
  const double now = Now();
  std::vector<std::string> ids;
  for (const NewSweepPoint& p : points) {
    StatusOr<ScopedStatement> q =
        writer_->Prepare("SELECT 1 FROM runs WHERE sweep_id = ?1 AND sweep_point = ?2");
    if (!q.ok()) return q.status();
    (*q)->BindText(1, sweep_id);
    (*q)->BindInt64(2, p.index);
    StatusOr<bool> taken = (*q)->Step();
    if (!taken.ok()) return taken.status();
    if (*taken) continue;
    StatusOr<std::string> run =
        InsertRunLocked(p.scene_json, "", sweep_id, p.index, now, sweep->owner, p.name);
    if (!run.ok()) return run.status();
    ids.push_back(*run);
  }
  std::vector<RunRecord> created;
  for (const std::string& id : ids) {
    StatusOr<RunRecord> r = GetRunOn(*writer_, id);
    if (!r.ok()) return r.status();
    created.push_back(std::move(*r));
  }
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return created;
}

StatusOr<SweepRecord> RunStore::GetSweep(const std::string& id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return GetSweepOn(reader->db(), id);
}

StatusOr<std::optional<SweepRecord>> RunStore::FindSweepByRequestId(const std::string& request_id,
                                                                    const std::string& owner) {
  if (request_id.empty()) return Status::InvalidArgument("request_id: must not be empty");
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<std::string> id = FindByRequestId(reader->db(), "sweeps", request_id, owner);
  if (!id.ok()) return id.status();
  if (id->empty()) return std::optional<SweepRecord>();
  StatusOr<SweepRecord> sweep = GetSweepOn(reader->db(), *id);
  if (!sweep.ok()) return sweep.status();
  return std::optional<SweepRecord>(std::move(*sweep));
}

StatusOr<std::vector<SweepRecord>> RunStore::ListUnfinishedSweeps() {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(Sql(
      "SELECT ", kSweepColumns, " FROM sweeps WHERE state IN ('QUEUED', 'RUNNING') ORDER BY seq"));
  if (!s.ok()) return s.status();
  std::vector<SweepRecord> sweeps;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<SweepRecord> sweep = ReadSweep(**s);
    if (!sweep.ok()) return sweep.status();
    sweeps.push_back(std::move(*sweep));
  }
  return sweeps;
}

StatusOr<std::vector<SweepRecord>> RunStore::ListSweeps(int page_size,
                                                        const std::string& page_token,
                                                        std::string* next_page_token) {
  // Parse before touching *next_page_token: callers may pass the same string as both.
  StatusOr<std::optional<int64_t>> before = ParsePageToken(page_token);
  if (next_page_token != nullptr) next_page_token->clear();
  if (!before.ok()) return before.status();
  const int limit = ClampPageSize(page_size);
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(
      Sql("SELECT seq, ", kSweepColumns,
          " FROM sweeps WHERE ?1 IS NULL OR seq < ?1 ORDER BY seq DESC LIMIT ?2"));
  if (!s.ok()) return s.status();
  if (before->has_value()) {
    (*s)->BindInt64(1, **before);
  } else {
    (*s)->BindNull(1);
  }
  (*s)->BindInt64(2, limit + 1);
  std::vector<SweepRecord> sweeps;
  int64_t last_seq = 0;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (static_cast<int>(sweeps.size()) == limit) {
      if (next_page_token != nullptr) *next_page_token = std::to_string(last_seq);
      break;
    }
    last_seq = (*s)->ColumnInt64(0);
    StatusOr<SweepRecord> sweep = ReadSweep(**s, 1);
    if (!sweep.ok()) return sweep.status();
    sweeps.push_back(std::move(*sweep));
  }
  return sweeps;
}

Status RunStore::UpdateSweepState(const std::string& id, RunState state,
                                  const std::string& failure_reason) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<SweepRecord> sweep = GetSweepOn(*writer_, id);
  if (!sweep.ok()) return sweep.status();
  if (IsTerminal(sweep->state)) {
    return Status::FailedPrecondition("sweep " + id + " is already " + RunStateName(sweep->state));
  }
  {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        "UPDATE sweeps SET state = ?2, finished_at = ?3, failure_reason = ?4 WHERE id = ?1");
    if (!s.ok()) return s.status();
    (*s)->BindText(1, id);
    (*s)->BindText(2, RunStateName(state));
    if (IsTerminal(state)) {
      (*s)->BindDouble(3, Now());
    } else {
      (*s)->BindNull(3);
    }
    (*s)->BindTextOrNull(4, failure_reason);
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  return txn.Commit();
}

}  // namespace drum::storage
