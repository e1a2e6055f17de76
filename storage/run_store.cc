// RunStore (storage/run_store.h): opening, the reader pool, runs and the queue
// (create, claim, progress, finish, cancel, requeue, the Slurm executor's calls,
// a succeeded twin). Samples, sweeps and fits are in sample_store.cc,
// sweep_store.cc and fit_store.cc; their shared row helpers in run_store_rows.h.
// About 650 lines: the run's state transitions are kept together in one file.
#include "storage/run_store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>

#include "storage/database.h"
#include "storage/migrations.h"
#include "storage/run_store_rows.h"
#include "storage/statement.h"
#include "storage/transaction.h"

namespace drum::storage {

using internal::ClampPageSize;
using internal::Exists;
using internal::ExplainRunRefusal;
using internal::FindByRequestId;
using internal::kFitColumns;
using internal::kRunColumns;
using internal::kSweepColumns;
using internal::ParsePageToken;
using internal::ReadFit;
using internal::ReadRun;
using internal::ReadSweep;
using internal::Sql;

const char* RunStateName(RunState state) {
  switch (state) {
    case RunState::kQueued:
      return "QUEUED";
    case RunState::kRunning:
      return "RUNNING";
    case RunState::kSucceeded:
      return "SUCCEEDED";
    case RunState::kFailed:
      return "FAILED";
    case RunState::kCancelled:
      return "CANCELLED";
  }
  return "UNKNOWN";
}

StatusOr<RunState> ParseRunState(std::string_view name) {
  for (RunState s : {RunState::kQueued, RunState::kRunning, RunState::kSucceeded, RunState::kFailed,
                     RunState::kCancelled}) {
    if (name == RunStateName(s)) return s;
  }
  return Status::InvalidArgument("unknown run state \"" + std::string(name) + "\"");
}

bool IsTerminal(RunState state) {
  return state == RunState::kSucceeded || state == RunState::kFailed ||
         state == RunState::kCancelled;
}

StatusOr<std::unique_ptr<RunStore>> RunStore::Open(const std::string& path) {
  return Open(path, Options());
}

StatusOr<std::unique_ptr<RunStore>> RunStore::Open(const std::string& path, Options options) {
  std::filesystem::path parent = std::filesystem::path(path).parent_path();
  if (!parent.empty()) {
    // Directories we create are the owner's only (0700); existing ones are left alone.
    std::filesystem::path partial;
    for (const std::filesystem::path& part : parent) {
      partial /= part;
      if (::mkdir(partial.c_str(), 0700) != 0 && errno != EEXIST) {
        return Status::Unavailable("cannot create directory " + partial.string() + ": " +
                                   std::strerror(errno));
      }
    }
  }
  // The store holds every user's scenes and results: a new file is created 0600
  // before SQLite opens it (its -wal and -shm files copy the file's mode).
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd >= 0) ::close(fd);
  options.max_readers = std::max(options.max_readers, 1);
  Database::Options db_options;
  db_options.sync_full = options.sync_full;
  StatusOr<Database> writer = Database::Open(path, db_options);
  if (!writer.ok()) return writer.status();
  DRUM_RETURN_IF_ERROR(Migrate(*writer));
  return std::unique_ptr<RunStore>(
      new RunStore(path, std::move(options), std::make_unique<Database>(std::move(*writer))));
}

RunStore::RunStore(std::string path, Options options, std::unique_ptr<Database> writer)
    : path_(std::move(path)), options_(std::move(options)), writer_(std::move(writer)) {
  std::random_device device;
  std::seed_seq seed{device(), device(), device(), device()};
  rng_.seed(seed);
}

RunStore::~RunStore() = default;

StatusOr<RunStore::ReaderLease> RunStore::AcquireReader() {
  {
    MutexLock lock(readers_mu_);
    while (idle_readers_.empty() && open_readers_ >= options_.max_readers) {
      readers_cv_.wait(lock.native());
    }
    if (!idle_readers_.empty()) {
      std::unique_ptr<Database> db = std::move(idle_readers_.back());
      idle_readers_.pop_back();
      return ReaderLease(this, std::move(db));
    }
    ++open_readers_;
  }
  // A new reader connection, opened outside the lock (it touches the file).
  Database::Options db_options;
  db_options.create = false;
  db_options.query_only = true;
  StatusOr<Database> db = Database::Open(path_, db_options);
  if (!db.ok()) {
    MutexLock lock(readers_mu_);
    --open_readers_;
    readers_cv_.notify_one();
    return db.status();
  }
  return ReaderLease(this, std::make_unique<Database>(std::move(*db)));
}

void RunStore::ReleaseReader(std::unique_ptr<Database> db) {
  MutexLock lock(readers_mu_);
  idle_readers_.push_back(std::move(db));
  readers_cv_.notify_one();
}

double RunStore::Now() {
  if (options_.clock) return options_.clock();
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string RunStore::NewId(std::string_view prefix) {
  static constexpr char kHex[] = "0123456789abcdef";
  uint64_t bits = rng_();
  std::string id(prefix);
  for (int i = 0; i < 12; ++i) {
    id += kHex[bits & 0xf];
    bits >>= 4;
  }
  return id;
}

StatusOr<RunRecord> RunStore::GetRunOn(Database& db, const std::string& id) {
  StatusOr<ScopedStatement> s = db.Prepare(Sql("SELECT ", kRunColumns, " FROM runs WHERE id = ?1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no run " + id);
  return ReadRun(**s);
}

StatusOr<SweepRecord> RunStore::GetSweepOn(Database& db, const std::string& id) {
  StatusOr<ScopedStatement> s =
      db.Prepare(Sql("SELECT ", kSweepColumns, " FROM sweeps WHERE id = ?1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::NotFound("no sweep " + id);
  return ReadSweep(**s);
}

StatusOr<FitRecord> RunStore::GetFitOn(Database& db, const std::string& sweep_id,
                                       const std::string& kind, const std::string& forcing_key) {
  StatusOr<ScopedStatement> s = db.Prepare(
      Sql("SELECT ", kFitColumns,
          " FROM fits WHERE sweep_id = ?1 AND kind = ?2 AND ifnull(forcing_key, '') = ?3"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, sweep_id);
  (*s)->BindText(2, kind);
  (*s)->BindText(3, forcing_key);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) {
    return Status::NotFound("no " + kind + " fit" +
                            (forcing_key.empty() ? "" : " for " + forcing_key) + " in sweep " +
                            sweep_id);
  }
  return ReadFit(**s);
}

StatusOr<std::string> RunStore::InsertRunLocked(const std::string& scene_json,
                                                const std::string& request_id,
                                                const std::string& sweep_id, int64_t sweep_point,
                                                double now, const std::string& owner,
                                                const std::string& name) {
  // 48 random bits: a clash is astronomically rare, but the check is cheap and we hold
  // the write lock, so it is definitive.
  std::string id;
  for (int attempt = 0;; ++attempt) {
    id = NewId("run-");
    StatusOr<bool> taken = Exists(*writer_, "SELECT 1 FROM runs WHERE id = ?1", id);
    if (!taken.ok()) return taken.status();
    if (!*taken) break;
    if (attempt == 8) return Status::Internal("cannot draw a fresh run id");
  }
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "INSERT INTO runs (id, request_id, sweep_id, sweep_point, state, scene_json, created_at, "
      "queue_seq, owner, name) VALUES (?1, ?2, ?3, ?4, 'QUEUED', ?5, ?6, "
      "(SELECT ifnull(max(queue_seq), 0) + 1 FROM runs), ?7, ?8)");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindTextOrNull(2, internal::StoredRequestKey(owner, request_id));
  (*s)->BindTextOrNull(3, sweep_id);
  if (sweep_point >= 0) {
    (*s)->BindInt64(4, sweep_point);
  } else {
    (*s)->BindNull(4);
  }
  (*s)->BindText(5, scene_json);
  (*s)->BindDouble(6, now);
  (*s)->BindText(7, owner);
  (*s)->BindText(8, name);
  DRUM_RETURN_IF_ERROR((*s)->Run());
  return id;
}

StatusOr<RunRecord> RunStore::CreateRun(const std::string& scene_json,
                                        const std::string& request_id, const std::string& sweep_id,
                                        int64_t sweep_point, bool* created,
                                        const std::string& owner, const std::string& name) {
  if (created != nullptr) *created = false;
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  if (!request_id.empty()) {
    StatusOr<std::string> existing = FindByRequestId(*writer_, "runs", request_id, owner);
    if (!existing.ok()) return existing.status();
    if (!existing->empty()) return GetRunOn(*writer_, *existing);  // txn rolls back: no change
  }
  if (!sweep_id.empty()) {
    StatusOr<bool> known = Exists(*writer_, "SELECT 1 FROM sweeps WHERE id = ?1", sweep_id);
    if (!known.ok()) return known.status();
    if (!*known) return Status::NotFound("no sweep " + sweep_id);
  }
  StatusOr<std::string> id =
      InsertRunLocked(scene_json, request_id, sweep_id, sweep_point, Now(), owner, name);
  if (!id.ok()) return id.status();
  StatusOr<RunRecord> record = GetRunOn(*writer_, *id);
  if (!record.ok()) return record.status();
  DRUM_RETURN_IF_ERROR(txn.Commit());
  if (created != nullptr) *created = true;
  return record;
}

StatusOr<RunRecord> RunStore::GetRun(const std::string& id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return GetRunOn(reader->db(), id);
}

StatusOr<std::vector<RunRecord>> RunStore::ListRuns(std::optional<RunState> state, int page_size,
                                                    const std::string& page_token,
                                                    std::string* next_page_token,
                                                    const std::string& sweep_id,
                                                    const std::string& name) {
  // Parse before touching *next_page_token: callers may pass the same string as both.
  StatusOr<std::optional<int64_t>> before = ParsePageToken(page_token);
  if (next_page_token != nullptr) next_page_token->clear();
  if (!before.ok()) return before.status();
  const int limit = ClampPageSize(page_size);

  // One SQL text per filter combination, so each can use its index.
  std::string sql = Sql("SELECT ", kRunColumns, " FROM runs WHERE 1");
  if (state.has_value()) sql += " AND state = ?1";
  if (!sweep_id.empty()) sql += " AND sweep_id = ?2";
  const bool name_prefix = !name.empty() && name.back() == '*';
  const std::string name_text = name_prefix ? name.substr(0, name.size() - 1) : name;
  if (name_prefix) {
    sql += " AND name <> '' AND substr(name, 1, length(?5)) = ?5";
  } else if (!name.empty()) {
    sql += " AND name = ?5";
  }
  if (before->has_value()) sql += " AND queue_seq < ?3";
  sql += " ORDER BY queue_seq DESC LIMIT ?4";

  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(sql);
  if (!s.ok()) return s.status();
  if (state.has_value()) (*s)->BindText(1, RunStateName(*state));
  if (!sweep_id.empty()) (*s)->BindText(2, sweep_id);
  if (!name.empty()) (*s)->BindText(5, name_text);
  if (before->has_value()) (*s)->BindInt64(3, **before);
  (*s)->BindInt64(4, limit + 1);  // one extra row tells whether another page exists

  std::vector<RunRecord> runs;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    if (static_cast<int>(runs.size()) == limit) {
      if (next_page_token != nullptr) *next_page_token = std::to_string(runs.back().queue_seq);
      break;
    }
    StatusOr<RunRecord> run = ReadRun(**s);
    if (!run.ok()) return run.status();
    runs.push_back(std::move(*run));
  }
  return runs;
}

StatusOr<std::map<RunState, int64_t>> RunStore::CountRunsByState() {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s =
      reader->db().Prepare("SELECT state, COUNT(*) FROM runs GROUP BY state");
  if (!s.ok()) return s.status();
  std::map<RunState, int64_t> counts;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<RunState> state = ParseRunState((*s)->ColumnText(0));
    if (!state.ok()) return state.status();
    counts[*state] = (*s)->ColumnInt64(1);
  }
  return counts;
}

StatusOr<std::optional<RunRecord>> RunStore::FindRunByRequestId(const std::string& request_id,
                                                                const std::string& owner) {
  if (request_id.empty()) return Status::InvalidArgument("request_id: must not be empty");
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<std::string> id = FindByRequestId(reader->db(), "runs", request_id, owner);
  if (!id.ok()) return id.status();
  if (id->empty()) return std::optional<RunRecord>();
  StatusOr<RunRecord> run = GetRunOn(reader->db(), *id);
  if (!run.ok()) return run.status();
  return std::optional<RunRecord>(std::move(*run));
}

StatusOr<std::vector<RunRecord>> RunStore::ListSweepRuns(const std::string& sweep_id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(Sql(
      "SELECT ", kRunColumns, " FROM runs WHERE sweep_id = ?1 ORDER BY sweep_point, queue_seq"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, sweep_id);
  std::vector<RunRecord> runs;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<RunRecord> run = ReadRun(**s);
    if (!run.ok()) return run.status();
    runs.push_back(std::move(*run));
  }
  return runs;
}

StatusOr<std::optional<RunRecord>> RunStore::ClaimNextQueued(const std::string& worker) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  std::optional<RunRecord> claimed;
  {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        Sql("UPDATE runs SET state = 'RUNNING', worker = ?1, started_at = ?2, "
            "attempts = attempts + 1, progress_sim_time = NULL, progress_end_time = NULL, "
            "progress_steps_per_second = NULL, progress_eta_seconds = NULL, "
            "progress_phase = NULL "
            "WHERE id = (SELECT id FROM runs WHERE state = 'QUEUED' AND slurm_job_id = '' "
            "ORDER BY queue_seq LIMIT 1) "
            "RETURNING ",
            kRunColumns, ""));
    if (!s.ok()) return s.status();
    (*s)->BindTextOrNull(1, worker);
    (*s)->BindDouble(2, Now());
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) return claimed;  // empty queue: nothing to commit
    StatusOr<RunRecord> run = ReadRun(**s);
    if (!run.ok()) return run.status();
    DRUM_RETURN_IF_ERROR((*s)->Run());
    claimed = std::move(*run);
  }
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return claimed;
}

Status RunStore::UpdateProgress(const std::string& id, double sim_time, double end_time,
                                double steps_per_second, double eta_seconds,
                                const std::string& phase, bool* cancel_requested) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "UPDATE runs SET progress_sim_time = ?2, progress_end_time = ?3, "
      "progress_steps_per_second = ?4, progress_eta_seconds = ?5, progress_phase = ?6 "
      "WHERE id = ?1 AND state = 'RUNNING' RETURNING cancel_requested");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindDouble(2, sim_time);
  (*s)->BindDouble(3, end_time);
  (*s)->BindDouble(4, steps_per_second);
  (*s)->BindDouble(5, eta_seconds);
  (*s)->BindTextOrNull(6, phase);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return ExplainRunRefusal(*writer_, id, "update progress of");
  bool cancel = (*s)->ColumnInt64(0) != 0;
  DRUM_RETURN_IF_ERROR((*s)->Run());  // the single-statement transaction commits here
  if (cancel_requested != nullptr) *cancel_requested = cancel;
  return Status::Ok();
}

Status RunStore::FinishRun(const std::string& id, RunState terminal_state,
                           const std::string& failure_reason, const std::string& summary_json) {
  if (!IsTerminal(terminal_state)) {
    return Status::InvalidArgument(std::string("FinishRun needs a terminal state, not ") +
                                   RunStateName(terminal_state));
  }
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "UPDATE runs SET state = ?2, finished_at = ?3, failure_reason = ?4, summary_json = ?5 "
      "WHERE id = ?1 AND state IN ('QUEUED', 'RUNNING')");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindText(2, RunStateName(terminal_state));
  (*s)->BindDouble(3, Now());
  (*s)->BindTextOrNull(4, failure_reason);
  (*s)->BindTextOrNull(5, summary_json);
  DRUM_RETURN_IF_ERROR((*s)->Run());
  if (writer_->Changes() == 0) return ExplainRunRefusal(*writer_, id, "finish");
  return Status::Ok();
}

StatusOr<RunRecord> RunStore::RequestCancel(const std::string& id) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<RunRecord> run = GetRunOn(*writer_, id);
  if (!run.ok()) return run.status();
  if (IsTerminal(run->state)) {
    return Status::FailedPrecondition("cannot cancel run " + id + ": it is " +
                                      RunStateName(run->state));
  }
  {
    StatusOr<ScopedStatement> s =
        run->state == RunState::kQueued
            ? writer_->Prepare(
                  "UPDATE runs SET state = 'CANCELLED', cancel_requested = 1, finished_at = ?2, "
                  "failure_reason = 'cancelled while queued' WHERE id = ?1")
            : writer_->Prepare("UPDATE runs SET cancel_requested = 1 WHERE id = ?1");
    if (!s.ok()) return s.status();
    (*s)->BindText(1, id);
    if (run->state == RunState::kQueued) (*s)->BindDouble(2, Now());
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  run = GetRunOn(*writer_, id);
  if (!run.ok()) return run.status();
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return run;
}

StatusOr<RequeueReport> RunStore::RequeueInterrupted(int max_interruptions) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  RequeueReport report;
  auto collect = [](Statement& st, std::vector<std::string>* ids) -> Status {
    std::vector<std::pair<int64_t, std::string>> rows;
    while (true) {
      StatusOr<bool> row = st.Step();
      if (!row.ok()) return row.status();
      if (!*row) break;
      rows.emplace_back(st.ColumnInt64(0), st.ColumnText(1));
    }
    std::sort(rows.begin(), rows.end());
    for (auto& [seq, id] : rows) ids->push_back(std::move(id));
    return Status::Ok();
  };
  {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        "UPDATE runs SET state = 'CANCELLED', finished_at = ?1, "
        "failure_reason = 'cancelled (the daemon stopped before the run ended)' "
        "WHERE state = 'RUNNING' AND cancel_requested = 1 RETURNING queue_seq, id");
    if (!s.ok()) return s.status();
    (*s)->BindDouble(1, Now());
    DRUM_RETURN_IF_ERROR(collect(**s, &report.cancelled));
  }
  if (max_interruptions > 0) {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        "UPDATE runs SET state = 'FAILED', finished_at = ?1, interruptions = interruptions + 1, "
        "failure_reason = 'daemon restart: the daemon stopped ' || (interruptions + 1) || "
        "' times without a drain while this run was RUNNING (limit ' || ?2 || "
        "', drumsimd --max-interruptions); not requeued again' "
        "WHERE state = 'RUNNING' AND interruptions + 1 >= ?2 RETURNING queue_seq, id");
    if (!s.ok()) return s.status();
    (*s)->BindDouble(1, Now());
    (*s)->BindInt64(2, max_interruptions);
    DRUM_RETURN_IF_ERROR(collect(**s, &report.failed));
  }
  {
    StatusOr<ScopedStatement> s = writer_->Prepare(
        "UPDATE runs SET state = 'QUEUED', worker = NULL, started_at = NULL, "
        "interruptions = interruptions + 1, "
        "progress_sim_time = NULL, progress_end_time = NULL, progress_steps_per_second = NULL, "
        "progress_eta_seconds = NULL, progress_phase = NULL "
        "WHERE state = 'RUNNING' RETURNING queue_seq, id");
    if (!s.ok()) return s.status();
    DRUM_RETURN_IF_ERROR(collect(**s, &report.requeued));
  }
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return report;
}

Status RunStore::RequeueDrained(const std::string& id) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "UPDATE runs SET state = 'QUEUED', worker = NULL, started_at = NULL, "
      "progress_sim_time = NULL, progress_end_time = NULL, progress_steps_per_second = NULL, "
      "progress_eta_seconds = NULL, progress_phase = NULL, slurm_job_id = '' "
      "WHERE id = ?1 AND state = 'RUNNING' RETURNING id");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return Status::FailedPrecondition("run " + id + " is not RUNNING");
  StatusOr<bool> done = (*s)->Step();
  return done.ok() ? Status::Ok() : done.status();
}

Status RunStore::SetSlurmJob(const std::string& id, const std::string& job_id) {
  if (job_id.empty()) return Status::InvalidArgument("SetSlurmJob needs a job id");
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "UPDATE runs SET state = 'QUEUED', slurm_job_id = ?2, worker = NULL, started_at = NULL "
      "WHERE id = ?1 AND state = 'RUNNING' AND slurm_job_id = ''");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindText(2, job_id);
  DRUM_RETURN_IF_ERROR((*s)->Run());
  if (writer_->Changes() == 0) return ExplainRunRefusal(*writer_, id, "record a Slurm job for");
  return Status::Ok();
}

Status RunStore::StartSlurmRun(const std::string& id, const std::string& worker) {
  MutexLock lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "UPDATE runs SET state = 'RUNNING', worker = ?2, started_at = ?3 "
      "WHERE id = ?1 AND state = 'QUEUED' AND slurm_job_id != '' AND cancel_requested = 0");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindTextOrNull(2, worker);
  (*s)->BindDouble(3, Now());
  DRUM_RETURN_IF_ERROR((*s)->Run());
  if (writer_->Changes() == 0) return ExplainRunRefusal(*writer_, id, "start the Slurm job of");
  return Status::Ok();
}

StatusOr<RunState> RunStore::EndSlurmJob(const std::string& id, bool interruption,
                                         const std::string& reason, int max_interruptions) {
  MutexLock lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  StatusOr<RunRecord> run = GetRunOn(*writer_, id);
  if (!run.ok()) return run.status();
  if (IsTerminal(run->state)) {
    return Status::FailedPrecondition("cannot end the Slurm job of run " + id + ": it is " +
                                      RunStateName(run->state));
  }
  const int interruptions = run->interruptions + (interruption ? 1 : 0);
  RunState next = RunState::kQueued;
  std::string why;
  if (run->cancel_requested) {
    next = RunState::kCancelled;
    why = "cancelled by request";
  } else if (interruption && max_interruptions > 0 && interruptions >= max_interruptions) {
    next = RunState::kFailed;
    why = reason + " (interruption " + std::to_string(interruptions) + " of at most " +
          std::to_string(max_interruptions) + ", drumsimd --max-interruptions; not requeued again)";
  }
  {
    StatusOr<ScopedStatement> s =
        next == RunState::kQueued
            ? writer_->Prepare(
                  "UPDATE runs SET state = 'QUEUED', slurm_job_id = '', worker = NULL, started_at "
                  "= NULL, "
                  "interruptions = ?2, progress_sim_time = NULL, progress_end_time = NULL, "
                  "progress_steps_per_second = NULL, progress_eta_seconds = NULL, progress_phase = "
                  "NULL "
                  "WHERE id = ?1")
            : writer_->Prepare(
                  "UPDATE runs SET state = ?3, interruptions = ?2, finished_at = ?4, "
                  "failure_reason = ?5 "
                  "WHERE id = ?1");
    if (!s.ok()) return s.status();
    (*s)->BindText(1, id);
    (*s)->BindInt64(2, interruptions);
    if (next != RunState::kQueued) {
      (*s)->BindText(3, RunStateName(next));
      (*s)->BindDouble(4, Now());
      (*s)->BindText(5, why);
    }
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  DRUM_RETURN_IF_ERROR(txn.Commit());
  return next;
}

StatusOr<std::vector<RunRecord>> RunStore::ListSlurmRuns() {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(Sql(
      "SELECT ", kRunColumns,
      " FROM runs WHERE state IN ('QUEUED', 'RUNNING') AND slurm_job_id != '' ORDER BY queue_seq"));
  if (!s.ok()) return s.status();
  std::vector<RunRecord> out;
  while (true) {
    StatusOr<bool> row = (*s)->Step();
    if (!row.ok()) return row.status();
    if (!*row) break;
    StatusOr<RunRecord> run = ReadRun(**s);
    if (!run.ok()) return run.status();
    out.push_back(std::move(*run));
  }
  return out;
}

int64_t RunStore::CountRuns(std::optional<RunState> state) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return -1;
  StatusOr<ScopedStatement> s =
      reader->db().Prepare(state.has_value() ? "SELECT count(*) FROM runs WHERE state = ?1"
                                             : "SELECT count(*) FROM runs");
  if (!s.ok()) return -1;
  if (state.has_value()) (*s)->BindText(1, RunStateName(*state));
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok() || !*row) return -1;
  return (*s)->ColumnInt64(0);
}

StatusOr<std::optional<RunRecord>> RunStore::FindSucceededTwin(const std::string& run_id,
                                                               const std::string& scene_json,
                                                               const std::string& build_id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(
      Sql("SELECT ", kRunColumns,
          " FROM runs WHERE state = 'SUCCEEDED' AND id != ?1 AND scene_json = ?2 "
          "AND json_extract(summary_json, '$.build_id') = ?3 "
          "AND IFNULL(json_extract(summary_json, '$.reused_from_run'), '') = '' "
          "ORDER BY queue_seq LIMIT 1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, run_id);
  (*s)->BindText(2, scene_json);
  (*s)->BindText(3, build_id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  if (!*row) return std::optional<RunRecord>();
  StatusOr<RunRecord> twin = ReadRun(**s);
  if (!twin.ok()) return twin.status();
  return std::optional<RunRecord>(std::move(*twin));
}

}  // namespace drum::storage
