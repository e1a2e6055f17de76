#include "server/exec/worker_service.h"

#include <grpcpp/alarm.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <chrono>
#include <deque>
#include <iterator>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "base/mutex.h"
#include "convert/work_assignment.h"
#include "server/records/run_conversion.h"

namespace drum::server {

namespace {

using WorkBidiReactor = grpc::ServerBidiReactor<drum::v1::WorkerMessage, drum::v1::DaemonMessage>;

// A Work call refused before anything is read.
class RefusedWork final : public WorkBidiReactor {
 public:
  explicit RefusedWork(grpc::Status status) { Finish(std::move(status)); }
  void OnDone() override { delete this; }
};

}  // namespace

// One Work call. Lifetime: deleted once both OnDone and the hello alarm's
// callback (which runs, fired or cancelled, exactly once) have run.
//
// Locking: mu_ guards the write queue and the call's end; it is never held
// while calling into gRPC (StartWrite, Finish, the alarm), whose reactions may
// run inline on the calling thread, nor into the session (whose writer takes
// mu_). The read side (hello_done_, session_, result_seen_, ...) is touched
// only by OnReadDone, which gRPC never runs concurrently with itself, and by
// OnDone after every other reaction.
class WorkerService::WorkReactor final : public WorkBidiReactor {
 public:
  // `admitted` is the session whose run and secret the call's metadata
  // carry; `waiting` is the counter of calls without a valid hello that
  // counted this one (the service's, local or network).
  WorkReactor(WorkerService* service, grpc::CallbackServerContext* context,
              std::shared_ptr<WorkerSession> admitted, std::atomic<int>* waiting)
      : service_(service),
        admitted_(std::move(admitted)),
        waiting_(waiting),
        peer_(context->peer()) {
    alarm_.Set(std::chrono::system_clock::now() +
                   std::chrono::duration_cast<std::chrono::system_clock::duration>(
                       std::chrono::duration<double>(service->options_.hello_seconds)),
               [this](bool fired) { OnHelloDeadline(fired); });
    StartRead(&in_);
  }

  void OnReadDone(bool ok) override {
    if (!hello_done_) {
      Hello(ok);
      return;
    }
    if (!ok) {
      // The worker half-closed or went away.
      session_->Detach();
      End(result_seen_ ? grpc::Status::OK
                       : grpc::Status(grpc::StatusCode::CANCELLED,
                                      "the worker's stream ended without a result"));
      return;
    }
    bool abandoned = false;
    const std::string& id = session_->run_id();
    switch (in_.kind_case()) {
      case drum::v1::WorkerMessage::kSamples: {
        bool storage_ok = true;
        abandoned = !session_->Feed([&](RunAttempt* a) {
          for (const drum::v1::Sample& s : in_.samples().samples()) a->OnSample(SampleFromProto(s));
          storage_ok = a->storage_ok();
        });
        // Samples that cannot be stored stop the worker (the run ends FAILED).
        if (!storage_ok && !stop_sent_ && service_->on_cancel_requested_) {
          stop_sent_ = true;
          service_->on_cancel_requested_(id);
        }
        break;
      }
      case drum::v1::WorkerMessage::kProgress: {
        bool cancel = false;
        abandoned = !session_->Feed(
            [&](RunAttempt* a) { cancel = a->OnProgress(ProgressFromProto(in_.progress())); });
        if (cancel && service_->on_cancel_requested_) service_->on_cancel_requested_(id);
        break;
      }
      case drum::v1::WorkerMessage::kFlush: {
        bool flushed = false;
        abandoned = !session_->Feed([&](RunAttempt* a) { flushed = a->Flush(); });
        drum::v1::DaemonMessage ack;
        ack.mutable_flush_ack()->set_sequence(in_.flush().sequence());
        ack.mutable_flush_ack()->set_ok(flushed && !abandoned);
        session_->Send(ack);
        break;
      }
      case drum::v1::WorkerMessage::kResult:
        abandoned = !session_->Feed([&](RunAttempt* a) { a->Flush(); });
        session_->SetResult(in_.result());
        result_seen_ = true;
        break;
      default:
        break;  // a second hello, or a newer worker's message: ignored
    }
    if (abandoned || result_seen_) {
      session_->Detach();
      End(abandoned ? grpc::Status(grpc::StatusCode::ABORTED,
                                   "run " + id + ": the daemon gave up on this worker")
                    : grpc::Status::OK);
      return;
    }
    StartRead(&in_);
  }

  void OnWriteDone(bool ok) override {
    const drum::v1::DaemonMessage* next = nullptr;
    std::optional<grpc::Status> finish;
    {
      MutexLock lock(mu_);
      outbox_.pop_front();
      if (!ok) {
        // The stream is gone: what is queued never goes out.
        outbox_.clear();
        if (!end_) end_ = grpc::Status(grpc::StatusCode::CANCELLED, "the worker went away");
      }
      if (!outbox_.empty() && !end_) {
        next = &outbox_.front();
      } else {
        writing_ = false;
        finish = TakeFinishLocked();
      }
    }
    if (next != nullptr) StartWrite(next);
    if (finish) Finish(*finish);
  }

  void OnCancel() override {
    End(grpc::Status(grpc::StatusCode::CANCELLED, "the Work call was cancelled"));
  }

  void OnDone() override {
    // A session still attached (the call was cancelled) hears no more from it.
    if (session_ && attached_) session_->Detach();
    Uncount();
    alarm_.Cancel();
    Unref();
  }

 private:
  // The first message: a hello that repeats the run and the secret of the
  // call's metadata, else the call ends.
  void Hello(bool ok) {
    hello_done_ = true;
    if (!ok) {
      End(grpc::Status(grpc::StatusCode::CANCELLED, "the worker went away"));
      return;
    }
    if (!in_.has_hello()) {
      End(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                       "the first message of Work must be hello"));
      return;
    }
    const drum::v1::WorkerHello& hello = in_.hello();
    // The attempt must still be open (it may have ended since Work admitted
    // the call) and be the one the metadata named.
    std::shared_ptr<WorkerSession> session = service_->sessions_->Find(hello.run_id());
    if (!session || session != admitted_ || !session->SecretMatches(hello.secret())) {
      spdlog::warn("worker {} (peer {}) refused: no open attempt of run '{}' with that secret",
                   hello.worker_name().substr(0, 200), peer_, hello.run_id().substr(0, 80));
      End(grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                       "no open attempt of this run with this secret (the attempt ended, or the "
                       "secret is wrong)"));
      return;
    }
    {
      // Decided with the alarm's callback under one lock: either the alarm
      // ended the call first, or the call is no longer waiting for its hello.
      MutexLock lock(mu_);
      if (end_) return;  // the hello alarm (or a cancel) came first
      counted_ = false;
    }
    waiting_->fetch_sub(1);
    alarm_.Cancel();
    session_ = std::move(session);
    const std::string& id = session_->run_id();
    const bool attached = session_->Attach([this](const drum::v1::DaemonMessage& m) {
      installed_.store(true);
      return Enqueue(m);
    });
    // Attach installs this call's writer before it sends the assignment: a
    // call that was installed must detach, whatever Attach returned.
    attached_ = installed_.load();
    if (!attached) {
      if (attached_) session_->Detach();
      End(grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                       "run " + id + ": this attempt already has a worker (or has ended)"));
      return;
    }
    spdlog::debug("run {}: worker {} attached ({})", id, hello.worker_name().substr(0, 200), peer_);
    StartRead(&in_);
  }

  void OnHelloDeadline(bool fired) {
    if (fired) {
      // Only a call still waiting for its hello ends here (Hello cancels the
      // alarm once the secret matched; a cancel that loses the race is a no-op).
      bool waiting = false;
      {
        MutexLock lock(mu_);
        waiting = counted_;
      }
      if (waiting) {
        End(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                         "no valid hello within the worker channel's deadline"));
      }
    }
    Unref();
  }

  // The session's writer: queues `m`; false once the call is ending.
  bool Enqueue(const drum::v1::DaemonMessage& m) {
    const drum::v1::DaemonMessage* start = nullptr;
    std::optional<grpc::Status> finish;
    bool queued = false;
    {
      MutexLock lock(mu_);
      if (end_) return false;
      if (static_cast<int>(outbox_.size()) >= kMaxQueuedWorkerMessages) {
        end_ = grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            "the worker does not read the daemon's messages");
        if (!writing_) finish = TakeFinishLocked();
      } else {
        outbox_.push_back(m);
        queued = true;
        if (!writing_) {
          writing_ = true;
          start = &outbox_.back();
        }
      }
    }
    if (start != nullptr) StartWrite(start);
    if (finish) Finish(*finish);
    return queued;
  }

  // Ends the call with `status` (the first end wins) once the write in flight
  // is done.
  void End(grpc::Status status) {
    std::optional<grpc::Status> finish;
    {
      MutexLock lock(mu_);
      if (!end_) end_ = std::move(status);
      if (!writing_) finish = TakeFinishLocked();
    }
    if (finish) Finish(*finish);
  }

  // The status to Finish with, once: set when the call should end and has not
  // been finished yet.
  std::optional<grpc::Status> TakeFinishLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    if (!end_ || finished_) return std::nullopt;
    finished_ = true;
    return *end_;
  }

  // The call no longer counts as waiting for its hello.
  void Uncount() {
    bool was = false;
    {
      MutexLock lock(mu_);
      was = counted_;
      counted_ = false;
    }
    if (was) waiting_->fetch_sub(1);
  }

  void Unref() {
    bool last = false;
    {
      MutexLock lock(mu_);
      last = --refs_ == 0;
    }
    if (last) delete this;
  }

  WorkerService* const service_;
  const std::shared_ptr<WorkerSession> admitted_;
  std::atomic<int>* const waiting_;
  const std::string peer_;
  grpc::Alarm alarm_;

  // Read side (see the class comment).
  drum::v1::WorkerMessage in_;
  bool hello_done_ = false;
  bool attached_ = false;  // this call's writer was installed in the session
  bool result_seen_ = false;
  bool stop_sent_ = false;  // for a storage failure
  std::shared_ptr<WorkerSession> session_;
  // Set by the writer, which Attach calls first on this reaction's thread.
  std::atomic<bool> installed_{false};

  Mutex mu_;
  // Counted in *waiting_ (from Work until the hello matched or the call is
  // done).
  bool counted_ ABSL_GUARDED_BY(mu_) = true;
  // Messages to the worker; the front one is being written while writing_.
  std::deque<drum::v1::DaemonMessage> outbox_ ABSL_GUARDED_BY(mu_);
  bool writing_ ABSL_GUARDED_BY(mu_) = false;
  // The call ends with this status (no more writes are queued).
  std::optional<grpc::Status> end_ ABSL_GUARDED_BY(mu_);
  bool finished_ ABSL_GUARDED_BY(mu_) = false;  // Finish was called
  int refs_ ABSL_GUARDED_BY(mu_) = 2;           // OnDone and the alarm's callback
};

WorkerService::WorkerService(WorkerSessions* sessions,
                             std::function<void(const std::string&)> on_cancel_requested,
                             WorkerServiceOptions options)
    : sessions_(sessions),
      on_cancel_requested_(std::move(on_cancel_requested)),
      options_(options) {}

namespace {

// The one value of `key` in the call's metadata; nullopt if it has none or
// more than one.
std::optional<std::string> OneMetadataValue(const grpc::CallbackServerContext& context,
                                            const char* key) {
  const auto& metadata = context.client_metadata();
  auto [begin, end] = metadata.equal_range(key);
  if (begin == end || std::next(begin) != end) return std::nullopt;
  return std::string(begin->second.data(), begin->second.size());
}

}  // namespace

std::shared_ptr<WorkerSession> WorkerService::Admit(
    const grpc::CallbackServerContext& context) const {
  const std::optional<std::string> run_id = OneMetadataValue(context, kWorkRunMetadataKey);
  const std::optional<std::string> secret = OneMetadataValue(context, kWorkSecretMetadataKey);
  if (!run_id || !secret) return nullptr;
  std::shared_ptr<WorkerSession> session = sessions_->Find(*run_id);
  if (!session || !session->SecretMatches(*secret)) return nullptr;
  return session;
}

void WorkerService::NoteRefusal(const grpc::CallbackServerContext& context) {
  refusals_unlogged_.fetch_add(1);
  const int64_t now = std::chrono::duration_cast<std::chrono::nanoseconds>(
                          std::chrono::steady_clock::now().time_since_epoch())
                          .count();
  int64_t last = last_refusal_log_ns_.load();
  const auto interval = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(kRefusalLogSeconds));
  if (last != 0 && now - last < interval.count()) return;
  // One thread wins the right to log; the others' refusals go into the next line.
  if (!last_refusal_log_ns_.compare_exchange_strong(last, now)) return;
  const int64_t count = refusals_unlogged_.exchange(0);
  spdlog::warn(
      "worker channel: refused {} Work call(s) without an open attempt's run and secret in their "
      "metadata (the last from peer {}, run '{}')",
      count, context.peer(),
      OneMetadataValue(context, kWorkRunMetadataKey).value_or("").substr(0, 80));
}

grpc::ServerBidiReactor<drum::v1::WorkerMessage, drum::v1::DaemonMessage>* WorkerService::Work(
    grpc::CallbackServerContext* context) {
  // Before anything is read or counted: a call that does not carry an open
  // attempt's run and secret is finished here.
  std::shared_ptr<WorkerSession> admitted = Admit(*context);
  if (!admitted) {
    NoteRefusal(*context);
    return new RefusedWork(
        grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                     std::string("no open attempt with this run and secret in the call's "
                                 "metadata (") +
                         kWorkRunMetadataKey + ", " + kWorkSecretMetadataKey +
                         "): the attempt ended, or the secret is wrong or missing"));
  }
  std::atomic<int>* waiting =
      context->peer().rfind("unix:", 0) == 0 ? &local_waiting_ : &network_waiting_;
  if (waiting->fetch_add(1) >= options_.max_unauthenticated) {
    waiting->fetch_sub(1);
    refused_at_cap_.fetch_add(1);
    return new RefusedWork(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                        "too many Work calls without a valid hello"));
  }
  return new WorkReactor(this, context, std::move(admitted), waiting);
}

}  // namespace drum::server
