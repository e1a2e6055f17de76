// RunHub: the live fan-out of samples from the workers to WatchRun streams.
//
// Every sample of a run has an index (0, 1, 2, ...), and the samples with index <
// i of a run are, at any moment, in the store or in the hub's in-memory ring of
// the run's recent samples (or both): the ring drops a sample only once the worker
// has persisted it. A watcher therefore just needs its cursor `next` (the index of
// the next sample it will send) and reads sample `next` from wherever it is:
//
//   kFilling  the cursor is behind the ring (or the run is not running here):
//             the hub's catch-up threads read the next batch from the store.
//   kLive     the cursor reached the newest sample: the watcher is a subscriber,
//             and the worker appends each new sample to its bounded buffer.
//             A full buffer (slow client) makes it kFilling again; the worker
//             never waits for a watcher.
//   kWaiting  the run is not running here and the store holds nothing newer: the
//             watcher waits for the run to start (Activate) or change state
//             (Deactivate, Poke), then fills again.
//
// Because every transition happens under the hub mutex, reads and pushes are
// taken strictly in index order, so a stream has no gaps and no duplicates.
// Store reads happen only on the catch-up threads, never on a worker's thread nor
// in a gRPC reaction. A global sequence number, bumped on every Activate /
// Deactivate / Poke, detects a run that started or finished while a watcher was
// reading the store, so a watcher never waits for a run that already ended.
//
// WatchSession is the transport-independent part of one WatchRun stream: its
// buffer, cursor and the one-write-in-flight rule. WatchReactor
// (server/api/watch_reactor.h) binds it to a grpc::ServerWriteReactor; the tests bind
// it to a fake.
//
// Thread-safety: all public methods of both classes are safe to call from any
// thread. Lock order: RunHub::mu_ before WatchSession::mu_; transport calls
// (DoWrite, DoFinish) are made with no lock held.
#ifndef DRUM_SERVER_EXEC_RUN_HUB_H_
#define DRUM_SERVER_EXEC_RUN_HUB_H_

#include <grpcpp/support/status.h>

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "drum/v1/drum_service.pb.h"
#include "engine/run_scene.h"
#include "engine/sample.h"
#include "storage/run_store.h"

namespace drum::server {

class RunHub;

class WatchSession : public std::enable_shared_from_this<WatchSession> {
 public:
  struct Options {
    std::string run_id;
    int64_t from_index = 0;
    bool stored_only = false;      // WatchRunRequest.stored_only
    bool full_view = false;        // the final record carries scene_json (RUN_VIEW_FULL)
    size_t buffer_capacity = 256;  // messages buffered for this watcher (>= 2)
  };

  WatchSession(RunHub* hub, Options options);
  virtual ~WatchSession();
  WatchSession(const WatchSession&) = delete;
  WatchSession& operator=(const WatchSession&) = delete;

  // Registers with the hub and schedules the first read. Call once, after the
  // session is owned by a shared_ptr.
  void Start();
  // The write started by DoWrite completed; ok=false: the stream is broken.
  void OnWriteDone(bool ok);
  // The client cancelled the call or went away.
  void OnCancelled();
  // The transport is done with the stream (after DoFinish): leaves the hub.
  void OnDone();

  const std::string& run_id() const { return options_.run_id; }
  // Index of the next sample this session will queue (for tests and logs).
  int64_t next_index() const;

 protected:
  // Starts writing `message`, which stays valid and unchanged until OnWriteDone.
  // Never called while a write is in flight, nor after DoFinish.
  virtual void DoWrite(const drum::v1::WatchRunResponse& message) = 0;
  // Ends the stream. Called exactly once, never while a write is in flight.
  virtual void DoFinish(const grpc::Status& status) = 0;

 private:
  friend class RunHub;
  enum class Mode { kFilling, kLive, kWaiting, kDone };

  // Starts the next write, the finish, or a store read, as the state demands.
  void Pump();
  // Requires mu_. Queues the final record; the stream ends with `status` after it.
  void QueueFinalLocked(const drum::v1::Run& run, const grpc::Status& status)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  RunHub* const hub_;
  const Options options_;

  mutable Mutex mu_;
  // front = the write in flight
  std::deque<drum::v1::WatchRunResponse> buffer_ ABSL_GUARDED_BY(mu_);
  int64_t next_ ABSL_GUARDED_BY(mu_) = 0;  // index of the next sample to queue
  // Changed only with the hub mutex held too.
  Mode mode_ ABSL_GUARDED_BY(mu_) = Mode::kFilling;
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool fill_scheduled_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool finish_called_ ABSL_GUARDED_BY(mu_) = false;
  // Coalesced: only the newest.
  std::optional<drum::v1::RunProgress> progress_ ABSL_GUARDED_BY(mu_);
  std::optional<grpc::Status> final_status_ ABSL_GUARDED_BY(mu_);  // after the buffer drains
  std::optional<grpc::Status> error_status_ ABSL_GUARDED_BY(mu_);  // at once, dropping the buffer
};

class RunHub {
 public:
  struct Options {
    size_t ring_capacity = 4096;  // recent samples kept per running run (at least)
    int catch_up_threads = 2;     // threads reading the store for watchers
  };

  // `store` must outlive the hub.
  RunHub(storage::RunStore* store, Options options);
  explicit RunHub(storage::RunStore* store) : RunHub(store, Options()) {}
  // Joins the catch-up threads. Call Shutdown() first when streams may be open.
  ~RunHub();
  RunHub(const RunHub&) = delete;
  RunHub& operator=(const RunHub&) = delete;

  // ---- Worker side (never blocks on a watcher) ----

  // A worker started (or restarted) the run: its ring restarts at index 0.
  // Call after the store marked it RUNNING.
  void Activate(const std::string& run_id);
  // A new sample; indices must follow each other from 0 within one activation.
  void Publish(const std::string& run_id, const engine::Sample& sample);
  // Samples with index < next_unpersisted are committed to the store.
  void SetPersisted(const std::string& run_id, int64_t next_unpersisted);
  void PublishProgress(const std::string& run_id, const engine::Progress& progress);
  // The worker stopped the run. Call after its samples are persisted and its
  // state is written: watchers then read the end from the store.
  void Deactivate(const std::string& run_id);

  // The run's state changed in the store outside a worker (e.g. a queued run was
  // cancelled): waiting watchers look again.
  void Poke(const std::string& run_id);

  // Ends every open stream UNAVAILABLE (the daemon is draining) and refuses new
  // ones the same way.
  void Shutdown();

  // Streams currently registered (for tests and logs).
  size_t SessionCount() const;

 private:
  friend class WatchSession;

  struct Entry {
    bool active = false;
    std::deque<drum::v1::Sample> ring;  // indices ring_first .. next_index - 1
    int64_t ring_first = 0;
    int64_t next_index = 0;
    int64_t persisted = 0;
    std::set<std::shared_ptr<WatchSession>> live;
    std::set<std::shared_ptr<WatchSession>> waiters;
  };

  // Returns false (and the session must end UNAVAILABLE) after Shutdown().
  bool Register(const std::shared_ptr<WatchSession>& session);
  void Remove(WatchSession* session);
  void ScheduleFill(std::shared_ptr<WatchSession> session);
  // One read step for a kFilling session (catch-up thread): PlanFill, then (if the
  // samples are not all in memory) ReadForFill and ApplyFill.
  void Fill(const std::shared_ptr<WatchSession>& session);
  struct FillPlan;
  struct FillRead;
  // Under mu_ and the session's lock: copies what the ring holds, goes live at its
  // end, or plans a store read from the cursor.
  FillPlan PlanFill(const std::shared_ptr<WatchSession>& session);
  // Without a lock: the run's record (unless it runs here) and the planned samples.
  FillRead ReadForFill(const WatchSession& session, const FillPlan& plan);
  // Under mu_ and the session's lock: queues the samples read, or the final
  // record, or an error; or parks the session as a waiter of a queued run.
  void ApplyFill(const std::shared_ptr<WatchSession>& session, const FillPlan& plan,
                 const FillRead& read);
  void CatchUpLoop();
  // Requires mu_. Moves the run's live and waiting sessions to kFilling; appends
  // them to *to_pump. Erases the entry when it is inactive and empty.
  void WakeAllLocked(const std::string& run_id, std::vector<std::shared_ptr<WatchSession>>* to_pump)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void TrimLocked(Entry* entry) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  storage::RunStore* const store_;
  const Options options_;

  mutable Mutex mu_;
  std::map<std::string, Entry> runs_ ABSL_GUARDED_BY(mu_);
  std::map<WatchSession*, std::weak_ptr<WatchSession>> sessions_ ABSL_GUARDED_BY(mu_);
  uint64_t seq_ ABSL_GUARDED_BY(mu_) = 0;
  bool shutdown_ ABSL_GUARDED_BY(mu_) = false;

  Mutex queue_mu_;
  std::condition_variable queue_cv_;
  std::deque<std::shared_ptr<WatchSession>> queue_ ABSL_GUARDED_BY(queue_mu_);
  bool stop_ ABSL_GUARDED_BY(queue_mu_) = false;
  std::vector<std::thread> threads_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_EXEC_RUN_HUB_H_
