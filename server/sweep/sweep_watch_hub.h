// WatchSweep streams: SweepWatchHub polls the store for each open stream on its
// own thread (every poll_seconds, and at once when poked by the sweep coordinator)
// and queues what changed since the stream's last message: each point whose state
// or progress changed, each fit made or remade, and, once the sweep is terminal,
// the final Sweep. A session keeps at most one write in flight and the hub queues
// a new batch only when the previous one has been written, so a slow client gets
// coalesced updates (the diff is against what was queued) and never holds up
// anything. Store reads happen only on the hub's thread, never in a gRPC reaction;
// reactions only pop the written message and start the next write.
//
// SweepWatchSession is the transport-independent part (buffer, diff, one write in
// flight); SweepWatchReactor binds it to a grpc::ServerWriteReactor.
//
// Thread-safety: all public methods are safe from any thread. Lock order: the
// hub's mutex before a session's; transport calls are made with no lock held.
#ifndef DRUM_SERVER_SWEEP_SWEEP_WATCH_HUB_H_
#define DRUM_SERVER_SWEEP_SWEEP_WATCH_HUB_H_

#include <grpcpp/grpcpp.h>

#include <condition_variable>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>

#include "base/mutex.h"
#include "drum/v1/drum_service.pb.h"
#include "server/guard/stream_quota.h"
#include "storage/run_store.h"

namespace drum::server {

class SweepWatchHub;

class SweepWatchSession : public std::enable_shared_from_this<SweepWatchSession> {
 public:
  explicit SweepWatchSession(std::string sweep_id) : sweep_id_(std::move(sweep_id)) {}
  virtual ~SweepWatchSession() = default;
  SweepWatchSession(const SweepWatchSession&) = delete;
  SweepWatchSession& operator=(const SweepWatchSession&) = delete;

  const std::string& sweep_id() const { return sweep_id_; }

  // Transport events (reactions): never block.
  void OnWriteDone(bool ok);
  void OnCancelled();

 protected:
  // Starts writing `message` (valid and unchanged until OnWriteDone). Never called
  // while a write is in flight, nor after DoFinish.
  virtual void DoWrite(const drum::v1::WatchSweepResponse& message) = 0;
  // Ends the stream; called exactly once, never while a write is in flight.
  virtual void DoFinish(const grpc::Status& status) = 0;

 private:
  friend class SweepWatchHub;

  // Hub thread: reads the sweep and queues what changed (if the previous batch has
  // been written). Returns false once the session is finished (drop it).
  bool Poll(storage::RunStore* store);
  // Ends the stream with `status` at once (drain).
  void Abort(const grpc::Status& status);
  void Pump();

  const std::string sweep_id_;
  Mutex mu_;
  // front = the write in flight
  std::deque<drum::v1::WatchSweepResponse> buffer_ ABSL_GUARDED_BY(mu_);
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
  bool finish_called_ ABSL_GUARDED_BY(mu_) = false;
  std::optional<grpc::Status> final_status_ ABSL_GUARDED_BY(mu_);  // after the buffer drains
  std::optional<grpc::Status> error_status_ ABSL_GUARDED_BY(mu_);  // at once
  // What was queued last, serialized, for the diff.
  std::map<int32_t, std::string> points_sent_ ABSL_GUARDED_BY(mu_);
  std::map<int32_t, std::string> fits_sent_ ABSL_GUARDED_BY(mu_);
  // forcing index -> the onset fit last sent
  std::map<int32_t, std::string> onset_sent_ ABSL_GUARDED_BY(mu_);
  std::string model_sent_ ABSL_GUARDED_BY(mu_);
};

class SweepWatchHub {
 public:
  struct Options {
    double poll_seconds = 0.5;  // wall s between polls of each open stream
  };

  // `store` must outlive the hub. Starts the polling thread.
  SweepWatchHub(storage::RunStore* store, Options options);
  explicit SweepWatchHub(storage::RunStore* store) : SweepWatchHub(store, Options()) {}
  // Joins the thread; call Shutdown() first when streams may be open.
  ~SweepWatchHub();
  SweepWatchHub(const SweepWatchHub&) = delete;
  SweepWatchHub& operator=(const SweepWatchHub&) = delete;

  // A new WatchSweep stream (gRPC owns the reactor; it deletes itself in OnDone).
  // `ticket`: the caller's StreamQuota slot, held until the stream ends.
  grpc::ServerWriteReactor<drum::v1::WatchSweepResponse>* Watch(const std::string& sweep_id,
                                                                StreamQuota::Ticket ticket = {});
  // Registers a session (Watch does; tests with a fake transport too) and polls it
  // at once. After Shutdown the session ends UNAVAILABLE.
  void Add(const std::shared_ptr<SweepWatchSession>& session);
  // The sweep's fits or state changed: poll its streams now. Never blocks long.
  void Poke(const std::string& sweep_id);
  // Ends every stream UNAVAILABLE (draining) and refuses new ones.
  void Shutdown();
  // Open streams (for tests and logs).
  size_t SessionCount() const;

 private:
  void Loop();

  storage::RunStore* const store_;
  const Options options_;
  mutable Mutex mu_;
  std::condition_variable cv_;
  std::map<SweepWatchSession*, std::shared_ptr<SweepWatchSession>> sessions_ ABSL_GUARDED_BY(mu_);
  bool poke_ ABSL_GUARDED_BY(mu_) = false;  // poll now
  bool shutdown_ ABSL_GUARDED_BY(mu_) = false;
  bool stop_ ABSL_GUARDED_BY(mu_) = false;
  std::thread thread_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_SWEEP_SWEEP_WATCH_HUB_H_
