// The run store's row helpers shared by its files (run_store.cc: runs and the
// queue; sample_store.cc, sweep_store.cc, fit_store.cc): column lists, row
// readers, paging and small queries. Internal to storage/; the interface is
// RunStore (storage/run_store.h). Thread safety: as the Database passed in.
#ifndef DRUM_STORAGE_RUN_STORE_ROWS_H_
#define DRUM_STORAGE_RUN_STORE_ROWS_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "base/status.h"
#include "storage/database.h"
#include "storage/run_store.h"
#include "storage/statement.h"

namespace drum::storage::internal {

inline constexpr int kDefaultPageSize = 50;
inline constexpr int kMaxPageSize = 1000;

// Column order read by ReadRun().
inline constexpr char kRunColumns[] =
    "id, request_id, sweep_id, sweep_point, state, scene_json, created_at, started_at, "
    "finished_at, failure_reason, worker, attempts, cancel_requested, progress_sim_time, "
    "progress_end_time, progress_steps_per_second, progress_eta_seconds, progress_phase, "
    "summary_json, queue_seq, interruptions, owner, slurm_job_id, name";

// Column order read by ReadSweep().
inline constexpr char kSweepColumns[] =
    "id, request_id, spec_json, state, created_at, finished_at, failure_reason, owner";

// Column order read by ReadFit().
inline constexpr char kFitColumns[] =
    "id, sweep_id, kind, forcing_key, result_json, created_at, updated_at";

std::string Sql(std::string_view head, std::string_view columns, std::string_view tail);

StatusOr<RunRecord> ReadRun(const Statement& s);
StatusOr<SweepRecord> ReadSweep(const Statement& s, int first = 0);
FitRecord ReadFit(const Statement& s);

int ClampPageSize(int page_size);
// Page tokens are the decimal sequence number of the last row returned; callers
// treat them as opaque.
StatusOr<std::optional<int64_t>> ParsePageToken(const std::string& token);

// True if `sql` (one parameter ?1 = key) finds a row.
StatusOr<bool> Exists(Database& db, std::string_view sql, const std::string& key);
// Request ids are scoped per owner: the request_id column holds
// "<owner>\x1f<request id>" (StoredRequestKey), so two callers' equal ids are
// two keys. Rows written before the scoping hold the bare id; they match their
// own owner only (FindByRequestId). StoredRequestKey("", "") is "" (no id).
std::string StoredRequestKey(const std::string& owner, const std::string& request_id);
// The client's request id of a stored key (the part after the owner).
std::string ClientRequestId(const std::string& stored);
// The id of the row of `table` ("runs" or "sweeps") that `owner` created with
// `request_id`, or "" if none.
StatusOr<std::string> FindByRequestId(Database& db, std::string_view table,
                                      const std::string& request_id, const std::string& owner);
// NOT_FOUND if `id` names no run, else FAILED_PRECONDITION naming its state; used
// after a conditional UPDATE changed nothing.
Status ExplainRunRefusal(Database& db, const std::string& id, std::string_view action);

}  // namespace drum::storage::internal

namespace drum::storage {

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

}  // namespace drum::storage

#endif  // DRUM_STORAGE_RUN_STORE_ROWS_H_
