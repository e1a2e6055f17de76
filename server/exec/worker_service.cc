#include "server/exec/worker_service.h"

#include <spdlog/spdlog.h>

#include <utility>

#include "server/records/run_conversion.h"

namespace drum::server {

WorkerService::WorkerService(WorkerSessions* sessions,
                             std::function<void(const std::string&)> on_cancel_requested)
    : sessions_(sessions), on_cancel_requested_(std::move(on_cancel_requested)) {
  watchdog_ = std::thread([this] { Watchdog(); });
}

WorkerService::~WorkerService() {
  {
    MutexLock lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  watchdog_.join();
}

void WorkerService::Watchdog() {
  MutexLock lock(mu_);
  while (!stop_) {
    const auto now = std::chrono::steady_clock::now();
    for (const auto& [context, deadline] : pending_) {
      if (deadline <= now) context->TryCancel();
    }
    cv_.wait_for(lock.native(), std::chrono::milliseconds(100));
  }
}

void WorkerService::StopWatching(grpc::ServerContext* context) {
  MutexLock lock(mu_);
  pending_.erase(context);
}

grpc::Status WorkerService::Work(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<drum::v1::DaemonMessage, drum::v1::WorkerMessage>* stream) {
  {
    MutexLock lock(mu_);
    if (static_cast<int>(pending_.size()) >= kMaxUnauthenticatedWorkStreams) {
      return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                          "too many Work calls without a valid hello");
    }
    pending_[context] = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(kWorkerHelloSeconds));
  }
  // Whatever happens below, the call is not watched once it ends.
  struct Unwatch {
    WorkerService* service;
    grpc::ServerContext* context;
    ~Unwatch() { service->StopWatching(context); }
  } unwatch{this, context};
  drum::v1::WorkerMessage message;
  if (!stream->Read(&message))
    return grpc::Status(grpc::StatusCode::CANCELLED, "the worker went away");
  if (!message.has_hello()) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "the first message of Work must be hello");
  }
  const drum::v1::WorkerHello hello = message.hello();
  std::shared_ptr<WorkerSession> session = sessions_->Find(hello.run_id());
  if (!session || !session->SecretMatches(hello.secret())) {
    spdlog::warn("worker {} (peer {}) refused: no open attempt of run '{}' with that secret",
                 hello.worker_name().substr(0, 200), context->peer(), hello.run_id().substr(0, 80));
    return grpc::Status(
        grpc::StatusCode::PERMISSION_DENIED,
        "no open attempt of this run with this secret (the attempt ended, or the secret is wrong)");
  }
  StopWatching(context);
  const std::string id = session->run_id();
  if (!session->Attach([stream](const drum::v1::DaemonMessage& m) { return stream->Write(m); })) {
    return grpc::Status(grpc::StatusCode::FAILED_PRECONDITION,
                        "run " + id + ": this attempt already has a worker (or has ended)");
  }
  spdlog::debug("run {}: worker {} attached ({})", id, hello.worker_name().substr(0, 200),
                context->peer());

  bool result_seen = false;
  bool abandoned = false;
  bool stop_sent = false;  // for a storage failure
  while (!result_seen && !abandoned && stream->Read(&message)) {
    switch (message.kind_case()) {
      case drum::v1::WorkerMessage::kSamples: {
        bool storage_ok = true;
        abandoned = !session->Feed([&](RunAttempt* a) {
          for (const drum::v1::Sample& s : message.samples().samples())
            a->OnSample(SampleFromProto(s));
          storage_ok = a->storage_ok();
        });
        // Samples that cannot be stored stop the worker (the run ends FAILED).
        if (!storage_ok && !stop_sent && on_cancel_requested_) {
          stop_sent = true;
          on_cancel_requested_(id);
        }
        break;
      }
      case drum::v1::WorkerMessage::kProgress: {
        bool cancel = false;
        abandoned = !session->Feed(
            [&](RunAttempt* a) { cancel = a->OnProgress(ProgressFromProto(message.progress())); });
        if (cancel && on_cancel_requested_) on_cancel_requested_(id);
        break;
      }
      case drum::v1::WorkerMessage::kFlush: {
        bool ok = false;
        abandoned = !session->Feed([&](RunAttempt* a) { ok = a->Flush(); });
        drum::v1::DaemonMessage ack;
        ack.mutable_flush_ack()->set_sequence(message.flush().sequence());
        ack.mutable_flush_ack()->set_ok(ok && !abandoned);
        session->Send(ack);
        break;
      }
      case drum::v1::WorkerMessage::kResult:
        abandoned = !session->Feed([&](RunAttempt* a) { a->Flush(); });
        session->SetResult(message.result());
        result_seen = true;
        break;
      default:
        break;  // a second hello, or a newer worker's message: ignored
    }
  }
  session->Detach();
  if (abandoned)
    return grpc::Status(grpc::StatusCode::ABORTED,
                        "run " + id + ": the daemon gave up on this worker");
  if (!result_seen)
    return grpc::Status(grpc::StatusCode::CANCELLED, "the worker's stream ended without a result");
  return grpc::Status::OK;
}

}  // namespace drum::server
