#include "server/sweep/sweep_watch_hub.h"

#include <chrono>
#include <utility>
#include <vector>

#include "server/records/grpc_status.h"
#include "server/sweep/sweep_conversion.h"

namespace drum::server {

namespace {

// Binds a session to a grpc::ServerWriteReactor. The session may outlive the
// reactor (the hub holds it), but it never calls DoWrite or DoFinish after
// DoFinish, and OnDone (which deletes the reactor) comes only after Finish.
class SweepWatchReactor final : public grpc::ServerWriteReactor<drum::v1::WatchSweepResponse> {
 public:
  class Session final : public SweepWatchSession {
   public:
    Session(SweepWatchReactor* reactor, std::string sweep_id)
        : SweepWatchSession(std::move(sweep_id)), reactor_(reactor) {}

   protected:
    void DoWrite(const drum::v1::WatchSweepResponse& m) override { reactor_->StartWrite(&m); }
    void DoFinish(const grpc::Status& status) override { reactor_->Finish(status); }

   private:
    SweepWatchReactor* const reactor_;
  };

  SweepWatchReactor(const std::string& sweep_id, StreamQuota::Ticket ticket)
      : session_(std::make_shared<Session>(this, sweep_id)), ticket_(std::move(ticket)) {}

  const std::shared_ptr<Session>& session() const { return session_; }

  void OnWriteDone(bool ok) override { session_->OnWriteDone(ok); }
  void OnCancel() override { session_->OnCancelled(); }
  void OnDone() override { delete this; }

 private:
  std::shared_ptr<Session> session_;
  StreamQuota::Ticket ticket_;  // the client's stream slot, released with the reactor
};

grpc::Status EndStatusFor(const drum::v1::Sweep& sweep) {
  if (sweep.state() == drum::v1::RUN_STATE_FAILED) {
    return grpc::Status(grpc::StatusCode::ABORTED,
                        sweep.failure_reason().empty() ? "sweep failed" : sweep.failure_reason());
  }
  return grpc::Status::OK;
}

bool IsTerminal(drum::v1::RunState s) {
  return s == drum::v1::RUN_STATE_SUCCEEDED || s == drum::v1::RUN_STATE_FAILED ||
         s == drum::v1::RUN_STATE_CANCELLED;
}

}  // namespace

// ---------------------------------------------------------------------------
// SweepWatchSession

void SweepWatchSession::OnWriteDone(bool ok) {
  {
    MutexLock lock(mu_);
    writing_ = false;
    if (!buffer_.empty()) buffer_.pop_front();
    if (!ok) cancelled_ = true;
  }
  Pump();
}

void SweepWatchSession::OnCancelled() {
  {
    MutexLock lock(mu_);
    cancelled_ = true;
  }
  Pump();
}

void SweepWatchSession::Abort(const grpc::Status& status) {
  {
    MutexLock lock(mu_);
    if (!finish_called_) error_status_ = status;
  }
  Pump();
}

void SweepWatchSession::Pump() {
  const drum::v1::WatchSweepResponse* message = nullptr;
  std::optional<grpc::Status> finish;
  {
    MutexLock lock(mu_);
    if (finish_called_ || writing_) return;
    if (cancelled_) {
      finish = grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled");
    } else if (error_status_) {
      finish = *error_status_;
    } else if (!buffer_.empty()) {
      writing_ = true;
      message = &buffer_.front();  // stays put until OnWriteDone pops it
    } else if (final_status_) {
      finish = *final_status_;
    }
    if (finish) {
      finish_called_ = true;
      buffer_.clear();
    }
  }
  if (message != nullptr) {
    DoWrite(*message);
  } else if (finish) {
    DoFinish(*finish);
  }
}

bool SweepWatchSession::Poll(storage::RunStore* store) {
  {
    MutexLock lock(mu_);
    if (finish_called_) return false;
    // The previous batch is still being written, or the end is queued: coalesce.
    if (cancelled_ || error_status_ || final_status_ || !buffer_.empty()) return true;
  }
  StatusOr<drum::v1::Sweep> sweep = LoadSweep(store, sweep_id_);
  {
    MutexLock lock(mu_);
    if (!sweep.ok()) {
      // Unknown sweep (the first poll) or a store error: end the stream with it.
      error_status_ = ToGrpcStatus(sweep.status());
    } else {
      for (const drum::v1::SweepPoint& p : sweep->points()) {
        std::string text = p.SerializeAsString();
        std::string& sent = points_sent_[p.index()];
        if (sent == text) continue;
        sent = std::move(text);
        *buffer_.emplace_back().mutable_point() = p;
      }
      for (const drum::v1::OmegaCFit& f : sweep->omega_c_fits()) {
        std::string text = f.SerializeAsString();
        std::string& sent = fits_sent_[f.forcing_index()];
        if (sent == text) continue;
        sent = std::move(text);
        *buffer_.emplace_back().mutable_omega_c_fit() = f;
      }
      for (const drum::v1::OnsetFit& f : sweep->onset_fits()) {
        std::string text = f.SerializeAsString();
        std::string& sent = onset_sent_[f.forcing_index()];
        if (sent == text) continue;
        sent = std::move(text);
        *buffer_.emplace_back().mutable_onset_fit() = f;
      }
      if (sweep->has_model_fit()) {
        std::string text = sweep->model_fit().SerializeAsString();
        if (text != model_sent_) {
          model_sent_ = std::move(text);
          *buffer_.emplace_back().mutable_model_fit() = sweep->model_fit();
        }
      }
      if (IsTerminal(sweep->state())) {
        final_status_ = EndStatusFor(*sweep);
        *buffer_.emplace_back().mutable_sweep() = std::move(*sweep);
      }
    }
  }
  Pump();
  MutexLock lock(mu_);
  return !finish_called_;
}

// ---------------------------------------------------------------------------
// SweepWatchHub

SweepWatchHub::SweepWatchHub(storage::RunStore* store, Options options)
    : store_(store), options_(options) {
  thread_ = std::thread([this] { Loop(); });
}

SweepWatchHub::~SweepWatchHub() {
  {
    MutexLock lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

grpc::ServerWriteReactor<drum::v1::WatchSweepResponse>* SweepWatchHub::Watch(
    const std::string& sweep_id, StreamQuota::Ticket ticket) {
  auto* reactor = new SweepWatchReactor(sweep_id, std::move(ticket));
  Add(reactor->session());
  return reactor;
}

void SweepWatchHub::Add(const std::shared_ptr<SweepWatchSession>& session) {
  bool refused = false;
  {
    MutexLock lock(mu_);
    if (shutdown_) {
      refused = true;
    } else {
      sessions_[session.get()] = session;
      poke_ = true;
    }
  }
  if (refused) {
    session->Abort(grpc::Status(grpc::StatusCode::UNAVAILABLE, "drumsimd is shutting down"));
    return;
  }
  cv_.notify_all();
}

void SweepWatchHub::Poke(const std::string& /*sweep_id*/) {
  // Polling every open stream is cheap (a few reads each); no per-sweep index.
  {
    MutexLock lock(mu_);
    poke_ = true;
  }
  cv_.notify_all();
}

void SweepWatchHub::Shutdown() {
  std::vector<std::shared_ptr<SweepWatchSession>> open;
  {
    MutexLock lock(mu_);
    shutdown_ = true;
    for (auto& [ptr, s] : sessions_) open.push_back(s);
    sessions_.clear();
  }
  for (const auto& s : open) {
    s->Abort(grpc::Status(grpc::StatusCode::UNAVAILABLE,
                          "drumsimd is shutting down; watch the sweep again later"));
  }
}

size_t SweepWatchHub::SessionCount() const {
  MutexLock lock(mu_);
  return sessions_.size();
}

void SweepWatchHub::Loop() {
  const auto period = std::chrono::duration_cast<std::chrono::steady_clock::duration>(
      std::chrono::duration<double>(options_.poll_seconds));
  while (true) {
    std::vector<std::shared_ptr<SweepWatchSession>> open;
    {
      MutexLock lock(mu_);
      const auto deadline = std::chrono::steady_clock::now() + period;
      while (!stop_ && !poke_) {
        if (cv_.wait_until(lock.native(), deadline) == std::cv_status::timeout) break;
      }
      if (stop_) return;
      poke_ = false;
      for (auto& [ptr, s] : sessions_) open.push_back(s);
    }
    for (const auto& s : open) {
      if (s->Poll(store_)) continue;
      MutexLock lock(mu_);
      sessions_.erase(s.get());
    }
  }
}

}  // namespace drum::server
