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
#include "storage/statement.h"
#include "storage/transaction.h"

namespace drum::storage {
namespace {

constexpr int kDefaultPageSize = 50;
constexpr int kMaxPageSize = 1000;

// Column order read by ReadRun().
constexpr const char kRunColumns[] =
    "id, request_id, sweep_id, sweep_point, state, scene_json, created_at, started_at, "
    "finished_at, failure_reason, worker, attempts, cancel_requested, progress_sim_time, "
    "progress_end_time, progress_steps_per_second, progress_eta_seconds, progress_phase, "
    "summary_json, queue_seq, interruptions, owner, slurm_job_id";

// Column order read by ReadSweep().
constexpr const char kSweepColumns[] =
    "id, request_id, spec_json, state, created_at, finished_at, failure_reason, owner";

// Column order read by ReadFit().
constexpr const char kFitColumns[] =
    "id, sweep_id, kind, forcing_key, result_json, created_at, updated_at";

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

std::string Sql(std::string_view head, std::string_view columns, std::string_view tail) {
  std::string sql(head);
  sql += columns;
  sql += tail;
  return sql;
}

StatusOr<RunState> ParseStoredState(const std::string& text) {
  StatusOr<RunState> state = ParseRunState(text);
  if (!state.ok()) return Status::DataLoss("stored state \"" + text + "\" is not a known state");
  return state;
}

StatusOr<RunRecord> ReadRun(const Statement& s) {
  RunRecord r;
  r.id = s.ColumnText(0);
  r.request_id = s.ColumnText(1);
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
  return r;
}

// Reads kSweepColumns starting at column `first`.
StatusOr<SweepRecord> ReadSweep(const Statement& s, int first = 0) {
  SweepRecord r;
  r.id = s.ColumnText(first + 0);
  r.request_id = s.ColumnText(first + 1);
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

int ClampPageSize(int page_size) {
  if (page_size <= 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// Page tokens are the decimal sequence number of the last row returned; callers
// treat them as opaque.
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

}  // namespace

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

// A reader connection borrowed from the pool; returned on destruction.
class RunStore::ReaderLease {
 public:
  ReaderLease(RunStore* store, std::unique_ptr<Database> db) : store_(store), db_(std::move(db)) {}
  ReaderLease(ReaderLease&& other) noexcept = default;
  ReaderLease& operator=(ReaderLease&&) = delete;
  ReaderLease(const ReaderLease&) = delete;
  ReaderLease& operator=(const ReaderLease&) = delete;
  ~ReaderLease() {
    if (db_ != nullptr) store_->ReleaseReader(std::move(db_));
  }
  Database& db() { return *db_; }

 private:
  RunStore* store_;
  std::unique_ptr<Database> db_;
};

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
  std::unique_lock<std::mutex> lock(readers_mu_);
  readers_cv_.wait(
      lock, [this] { return !idle_readers_.empty() || open_readers_ < options_.max_readers; });
  if (!idle_readers_.empty()) {
    std::unique_ptr<Database> db = std::move(idle_readers_.back());
    idle_readers_.pop_back();
    return ReaderLease(this, std::move(db));
  }
  ++open_readers_;
  lock.unlock();
  Database::Options db_options;
  db_options.create = false;
  db_options.query_only = true;
  StatusOr<Database> db = Database::Open(path_, db_options);
  if (!db.ok()) {
    lock.lock();
    --open_readers_;
    readers_cv_.notify_one();
    return db.status();
  }
  return ReaderLease(this, std::make_unique<Database>(std::move(*db)));
}

void RunStore::ReleaseReader(std::unique_ptr<Database> db) {
  std::lock_guard<std::mutex> lock(readers_mu_);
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

namespace {

// True if `sql` (one parameter ?1 = key) finds a row.
StatusOr<bool> Exists(Database& db, std::string_view sql, const std::string& key) {
  StatusOr<ScopedStatement> s = db.Prepare(sql);
  if (!s.ok()) return s.status();
  (*s)->BindText(1, key);
  return (*s)->Step();
}

// The id found by `sql` (one parameter ?1 = request_id), or "" if none.
StatusOr<std::string> FindByRequestId(Database& db, std::string_view sql,
                                      const std::string& request_id) {
  StatusOr<ScopedStatement> s = db.Prepare(sql);
  if (!s.ok()) return s.status();
  (*s)->BindText(1, request_id);
  StatusOr<bool> row = (*s)->Step();
  if (!row.ok()) return row.status();
  return *row ? (*s)->ColumnText(0) : std::string();
}

}  // namespace

StatusOr<std::string> RunStore::InsertRunLocked(const std::string& scene_json,
                                                const std::string& request_id,
                                                const std::string& sweep_id, int64_t sweep_point,
                                                double now, const std::string& owner) {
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
      "queue_seq, owner) VALUES (?1, ?2, ?3, ?4, 'QUEUED', ?5, ?6, "
      "(SELECT ifnull(max(queue_seq), 0) + 1 FROM runs), ?7)");
  if (!s.ok()) return s.status();
  (*s)->BindText(1, id);
  (*s)->BindTextOrNull(2, request_id);
  (*s)->BindTextOrNull(3, sweep_id);
  if (sweep_point >= 0) {
    (*s)->BindInt64(4, sweep_point);
  } else {
    (*s)->BindNull(4);
  }
  (*s)->BindText(5, scene_json);
  (*s)->BindDouble(6, now);
  (*s)->BindText(7, owner);
  DRUM_RETURN_IF_ERROR((*s)->Run());
  return id;
}

StatusOr<RunRecord> RunStore::CreateRun(const std::string& scene_json,
                                        const std::string& request_id, const std::string& sweep_id,
                                        int64_t sweep_point, bool* created,
                                        const std::string& owner) {
  if (created != nullptr) *created = false;
  std::lock_guard<std::mutex> lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  if (!request_id.empty()) {
    StatusOr<std::string> existing =
        FindByRequestId(*writer_, "SELECT id FROM runs WHERE request_id = ?1", request_id);
    if (!existing.ok()) return existing.status();
    if (!existing->empty()) return GetRunOn(*writer_, *existing);  // txn rolls back: no change
  }
  if (!sweep_id.empty()) {
    StatusOr<bool> known = Exists(*writer_, "SELECT 1 FROM sweeps WHERE id = ?1", sweep_id);
    if (!known.ok()) return known.status();
    if (!*known) return Status::NotFound("no sweep " + sweep_id);
  }
  StatusOr<std::string> id =
      InsertRunLocked(scene_json, request_id, sweep_id, sweep_point, Now(), owner);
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
                                                    const std::string& sweep_id) {
  // Parse before touching *next_page_token: callers may pass the same string as both.
  StatusOr<std::optional<int64_t>> before = ParsePageToken(page_token);
  if (next_page_token != nullptr) next_page_token->clear();
  if (!before.ok()) return before.status();
  const int limit = ClampPageSize(page_size);

  // One SQL text per filter combination, so each can use its index.
  std::string sql = Sql("SELECT ", kRunColumns, " FROM runs WHERE 1");
  if (state.has_value()) sql += " AND state = ?1";
  if (!sweep_id.empty()) sql += " AND sweep_id = ?2";
  if (before->has_value()) sql += " AND queue_seq < ?3";
  sql += " ORDER BY queue_seq DESC LIMIT ?4";

  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(sql);
  if (!s.ok()) return s.status();
  if (state.has_value()) (*s)->BindText(1, RunStateName(*state));
  if (!sweep_id.empty()) (*s)->BindText(2, sweep_id);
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

StatusOr<std::optional<RunRecord>> RunStore::FindRunByRequestId(const std::string& request_id) {
  if (request_id.empty()) return Status::InvalidArgument("request_id: must not be empty");
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<std::string> id =
      FindByRequestId(reader->db(), "SELECT id FROM runs WHERE request_id = ?1", request_id);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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

namespace {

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

}  // namespace

Status RunStore::UpdateProgress(const std::string& id, double sim_time, double end_time,
                                double steps_per_second, double eta_seconds,
                                const std::string& phase, bool* cancel_requested) {
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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
                  "UPDATE runs SET state = 'QUEUED', slurm_job_id = '', worker = NULL, started_at = NULL, "
                  "interruptions = ?2, progress_sim_time = NULL, progress_end_time = NULL, "
                  "progress_steps_per_second = NULL, progress_eta_seconds = NULL, progress_phase = NULL "
                  "WHERE id = ?1")
            : writer_->Prepare(
                  "UPDATE runs SET state = ?3, interruptions = ?2, finished_at = ?4, failure_reason = ?5 "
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
  StatusOr<ScopedStatement> s = reader->db().Prepare(
      Sql("SELECT ", kRunColumns,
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

Status RunStore::AppendSamples(const std::string& run_id,
                               const std::vector<drum::engine::Sample>& batch) {
  std::lock_guard<std::mutex> lock(writer_mu_);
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

Status RunStore::CopySamples(const std::string& from_run, const std::string& to_run) {
  std::lock_guard<std::mutex> lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      Sql("INSERT OR IGNORE INTO samples (run_id, ", SampleColumns(),
          ") SELECT ?2, " + SampleColumns() + " FROM samples WHERE run_id = ?1"));
  if (!s.ok()) return s.status();
  (*s)->BindText(1, from_run);
  (*s)->BindText(2, to_run);
  return (*s)->Run();
}

Status RunStore::DeleteSamplesFrom(const std::string& run_id, int64_t from_index) {
  std::lock_guard<std::mutex> lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare("DELETE FROM samples WHERE run_id = ?1 AND idx >= ?2");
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

StatusOr<SweepRecord> RunStore::CreateSweep(const std::string& spec_json,
                                            const std::string& request_id,
                                            const std::vector<std::string>& point_scene_jsons,
                                            bool* created, const std::string& owner) {
  if (created != nullptr) *created = false;
  std::lock_guard<std::mutex> lock(writer_mu_);
  Transaction txn(*writer_);
  DRUM_RETURN_IF_ERROR(txn.Begin());
  if (!request_id.empty()) {
    StatusOr<std::string> existing =
        FindByRequestId(*writer_, "SELECT id FROM sweeps WHERE request_id = ?1", request_id);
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
    (*s)->BindTextOrNull(2, request_id);
    (*s)->BindText(3, spec_json);
    (*s)->BindDouble(4, now);
    (*s)->BindText(5, owner);
    DRUM_RETURN_IF_ERROR((*s)->Run());
  }
  for (size_t i = 0; i < point_scene_jsons.size(); ++i) {
    StatusOr<std::string> run =
        InsertRunLocked(point_scene_jsons[i], "", id, static_cast<int64_t>(i), now, owner);
    if (!run.ok()) return run.status();
  }
  StatusOr<SweepRecord> sweep = GetSweepOn(*writer_, id);
  if (!sweep.ok()) return sweep.status();
  DRUM_RETURN_IF_ERROR(txn.Commit());
  if (created != nullptr) *created = true;
  return sweep;
}

StatusOr<SweepRecord> RunStore::GetSweep(const std::string& id) {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  return GetSweepOn(reader->db(), id);
}

StatusOr<std::optional<SweepRecord>> RunStore::FindSweepByRequestId(
    const std::string& request_id) {
  if (request_id.empty()) return Status::InvalidArgument("request_id: must not be empty");
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<std::string> id =
      FindByRequestId(reader->db(), "SELECT id FROM sweeps WHERE request_id = ?1", request_id);
  if (!id.ok()) return id.status();
  if (id->empty()) return std::optional<SweepRecord>();
  StatusOr<SweepRecord> sweep = GetSweepOn(reader->db(), *id);
  if (!sweep.ok()) return sweep.status();
  return std::optional<SweepRecord>(std::move(*sweep));
}

StatusOr<std::vector<SweepRecord>> RunStore::ListUnfinishedSweeps() {
  StatusOr<ReaderLease> reader = AcquireReader();
  if (!reader.ok()) return reader.status();
  StatusOr<ScopedStatement> s = reader->db().Prepare(
      Sql("SELECT ", kSweepColumns,
          " FROM sweeps WHERE state IN ('QUEUED', 'RUNNING') ORDER BY seq"));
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
  std::lock_guard<std::mutex> lock(writer_mu_);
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

StatusOr<FitRecord> RunStore::UpsertFit(const std::string& sweep_id, const std::string& kind,
                                        const std::string& forcing_key,
                                        const std::string& result_json) {
  if (kind == "omega_c") {
    if (forcing_key.empty()) return Status::InvalidArgument("an omega_c fit needs a forcing_key");
  } else if (kind == "model") {
    if (!forcing_key.empty()) return Status::InvalidArgument("the model fit has no forcing_key");
  } else {
    return Status::InvalidArgument("unknown fit kind \"" + kind + "\"");
  }
  std::lock_guard<std::mutex> lock(writer_mu_);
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
  std::lock_guard<std::mutex> lock(writer_mu_);
  StatusOr<ScopedStatement> s = writer_->Prepare(
      "DELETE FROM fits WHERE sweep_id = ?1 AND kind = ?2 AND ifnull(forcing_key, '') = ?3 RETURNING id");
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
