#include "storage/run_store_rows.h"

#include <algorithm>
#include <charconv>
#include <system_error>

namespace drum::storage::internal {

std::string Sql(std::string_view head, std::string_view columns, std::string_view tail) {
  std::string sql(head);
  sql += columns;
  sql += tail;
  return sql;
}

namespace {

StatusOr<RunState> ParseStoredState(const std::string& text) {
  StatusOr<RunState> state = ParseRunState(text);
  if (!state.ok()) return Status::DataLoss("stored state \"" + text + "\" is not a known state");
  return state;
}

}  // namespace

StatusOr<RunRecord> ReadRun(const Statement& s) {
  RunRecord r;
  r.id = s.ColumnText(0);
  r.request_id = ClientRequestId(s.ColumnText(1));
  r.sweep_id = s.ColumnText(2);
  r.sweep_point = s.ColumnIsNull(3) ? -1 : s.ColumnInt64(3);
  StatusOr<RunState> state = ParseStoredState(s.ColumnText(4));
  if (!state.ok()) return state.status();
  r.state = *state;
  r.scene_json = s.ColumnText(5);
  r.created_at = s.ColumnDouble(6);
  r.started_at = s.ColumnDouble(7);
  r.finished_at = s.ColumnDouble(8);
  r.failure_reason = s.ColumnText(9);
  r.worker = s.ColumnText(10);
  r.attempts = static_cast<int>(s.ColumnInt64(11));
  r.cancel_requested = s.ColumnInt64(12) != 0;
  r.progress_sim_time = s.ColumnDouble(13);
  r.progress_end_time = s.ColumnDouble(14);
  r.progress_steps_per_second = s.ColumnDouble(15);
  r.progress_eta_seconds = s.ColumnDouble(16);
  r.progress_phase = s.ColumnText(17);
  r.summary_json = s.ColumnText(18);
  r.queue_seq = s.ColumnInt64(19);
  r.interruptions = static_cast<int>(s.ColumnInt64(20));
  r.owner = s.ColumnText(21);
  r.slurm_job_id = s.ColumnText(22);
  r.name = s.ColumnText(23);
  return r;
}

// Reads kSweepColumns starting at column `first`.
StatusOr<SweepRecord> ReadSweep(const Statement& s, int first) {
  SweepRecord r;
  r.id = s.ColumnText(first + 0);
  r.request_id = ClientRequestId(s.ColumnText(first + 1));
  r.spec_json = s.ColumnText(first + 2);
  StatusOr<RunState> state = ParseStoredState(s.ColumnText(first + 3));
  if (!state.ok()) return state.status();
  r.state = *state;
  r.created_at = s.ColumnDouble(first + 4);
  r.finished_at = s.ColumnDouble(first + 5);
  r.failure_reason = s.ColumnText(first + 6);
  r.owner = s.ColumnText(first + 7);
  return r;
}

FitRecord ReadFit(const Statement& s) {
  FitRecord r;
  r.id = s.ColumnInt64(0);
  r.sweep_id = s.ColumnText(1);
  r.kind = s.ColumnText(2);
  r.forcing_key = s.ColumnText(3);
  r.result_json = s.ColumnText(4);
  r.created_at = s.ColumnDouble(5);
  r.updated_at = s.ColumnDouble(6);
  return r;
}

int ClampPageSize(int page_size) {
  if (page_size <= 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

StatusOr<std::optional<int64_t>> ParsePageToken(const std::string& token) {
  if (token.empty()) return std::optional<int64_t>();
  int64_t value = 0;
  const char* end = token.data() + token.size();
  auto [ptr, ec] = std::from_chars(token.data(), end, value);
  if (ec != std::errc() || ptr != end || value <= 0) {
    return Status::InvalidArgument("malformed page token");
  }
  return std::optional<int64_t>(value);
}

// True if `sql` (one parameter ?1 = key) finds a row.
StatusOr<bool> Exists(Database& db, std::string_view sql, const std::string& key) {
  StatusOr<ScopedStatement> s = db.Prepare(sql);
  if (!s.ok()) return s.status();
  (*s)->BindText(1, key);
  return (*s)->Step();
}

std::string StoredRequestKey(const std::string& owner, const std::string& request_id) {
  return request_id.empty() ? std::string() : owner + '\x1f' + request_id;
}

std::string ClientRequestId(const std::string& stored) {
  const size_t sep = stored.find('\x1f');
  return sep == std::string::npos ? stored : stored.substr(sep + 1);
}

StatusOr<std::string> FindByRequestId(Database& db, std::string_view table,
                                      const std::string& request_id, const std::string& owner) {
  // Both terms use the UNIQUE index on request_id.
  StatusOr<ScopedStatement> s =
      db.Prepare(Sql("SELECT id FROM ", table,
                     " WHERE request_id = ?1 OR (request_id = ?2 AND owner = ?3) LIMIT 1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, StoredRequestKey(owner, request_id));
  (*s)->BindText(2, request_id);
  (*s)->BindText(3, owner);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  return *row ? (*s)->ColumnText(0) : std::string();
}

// NOT_FOUND if `id` names no run, else FAILED_PRECONDITION naming its state; used
// after a conditional UPDATE changed nothing.
Status ExplainRunRefusal(Database& db, const std::string& id, std::string_view action) {
  StatusOr<ScopedStatement> s = db.Prepare("SELECT state FROM runs WHERE id = ?1");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no run " + id);
  return Status::FailedPrecondition("cannot " + std::string(action) + " run " + id + ": it is " +
                                    (*s)->ColumnText(0));
}

}  // namespace drum::storage::internal
