#include "client/drum_client.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>

namespace drum::client {

std::string DefaultServerAddress() {
  const char* env = std::getenv("DRUMSIM_SERVER");
  if (env != nullptr && *env != '\0') return env;
  return "127.0.0.1:50051";
}

Status FromGrpcStatus(const grpc::Status& s) {
  const std::string& m = s.error_message();
  switch (s.error_code()) {
    case grpc::StatusCode::OK:
      return Status::Ok();
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::OUT_OF_RANGE:
      return Status::InvalidArgument(m);
    case grpc::StatusCode::NOT_FOUND:
      return Status::NotFound(m);
    case grpc::StatusCode::FAILED_PRECONDITION:
      return Status::FailedPrecondition(m);
    case grpc::StatusCode::ALREADY_EXISTS:
      return Status::AlreadyExists(m);
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return Status::ResourceExhausted(m);
    case grpc::StatusCode::CANCELLED:
      return Status::Cancelled(m);
    case grpc::StatusCode::ABORTED:
      return Status::Diverged(m);
    case grpc::StatusCode::UNAVAILABLE:
      return Status::Unavailable(m);
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return Status::Unavailable("deadline exceeded: " + m);
    case grpc::StatusCode::DATA_LOSS:
      return Status::DataLoss(m);
    default:
      return Status::Internal(m);
  }
}

DrumClient::DrumClient(Options options)
    : options_(std::move(options)),
      channel_(grpc::CreateChannel(options_.server, grpc::InsecureChannelCredentials())),
      stub_(drum::v1::DrumService::NewStub(channel_)),
      health_(grpc::health::v1::Health::NewStub(channel_)) {}

void DrumClient::SetDeadline(grpc::ClientContext* context, double seconds) const {
  if (!(seconds > 0)) return;  // 0 or NaN: no deadline
  seconds = std::min(seconds, 1e6);  // an infinite or huge value must not overflow the clock
  context->set_deadline(std::chrono::system_clock::now() +
                        std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6)));
}

namespace {

// One unary call: `call(context, request, response)` under `context`.
template <typename Response, typename Call>
StatusOr<Response> Unary(grpc::ClientContext* context, const Call& call) {
  Response response;
  grpc::Status s = call(context, &response);
  if (!s.ok()) return FromGrpcStatus(s);
  return response;
}

// Reads a server stream until it ends or `handler` returns false; returns the
// final record that `final_of` extracts from an event (WatchRun's Run,
// WatchSweep's Sweep), kCancelled if the handler stopped, else the stream's
// error. `what` names the record in the error for a stream that ended without it.
template <typename Event, typename Final, typename Handler, typename FinalOf>
StatusOr<Final> ReadUntilFinal(grpc::ClientContext* context, grpc::ClientReader<Event>* reader,
                               const Handler& handler, const FinalOf& final_of,
                               const char* what) {
  Event event;
  std::optional<Final> final_record;
  bool stopped = false;
  while (reader->Read(&event)) {
    if (const Final* f = final_of(event)) final_record = *f;
    if (!handler(event)) {
      stopped = true;
      context->TryCancel();
      break;
    }
  }
  if (stopped) {
    // Drain what is in flight, then collect the status (CANCELLED).
    while (reader->Read(&event)) {
    }
  }
  grpc::Status s = reader->Finish();
  if (final_record) return *final_record;
  if (stopped) return Status::Cancelled("watch stopped by the client");
  if (s.ok()) return Status::Internal(std::string("the stream ended without the ") + what);
  return FromGrpcStatus(s);
}

}  // namespace

StatusOr<drum::v1::Run> DrumClient::CreateRun(const drum::v1::CreateRunRequest& request) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::Run>(&context, [&](grpc::ClientContext* c, drum::v1::Run* r) {
    return stub_->CreateRun(c, request, r);
  });
}

StatusOr<drum::v1::Run> DrumClient::GetRun(const std::string& run_id) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::GetRunRequest request;
  request.set_run_id(run_id);
  return Unary<drum::v1::Run>(&context, [&](grpc::ClientContext* c, drum::v1::Run* r) {
    return stub_->GetRun(c, request, r);
  });
}

StatusOr<drum::v1::ListRunsResponse> DrumClient::ListRuns(
    const drum::v1::ListRunsRequest& request) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::ListRunsResponse>(
      &context, [&](grpc::ClientContext* c, drum::v1::ListRunsResponse* r) {
        return stub_->ListRuns(c, request, r);
      });
}

StatusOr<drum::v1::Run> DrumClient::CancelRun(const std::string& run_id) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::CancelRunRequest request;
  request.set_run_id(run_id);
  return Unary<drum::v1::Run>(&context, [&](grpc::ClientContext* c, drum::v1::Run* r) {
    return stub_->CancelRun(c, request, r);
  });
}

StatusOr<drum::v1::Run> DrumClient::WatchRun(const drum::v1::WatchRunRequest& request,
                                             const WatchHandler& handler, double deadline_seconds) {
  grpc::ClientContext context;
  SetDeadline(&context, deadline_seconds);
  auto reader = stub_->WatchRun(&context, request);
  return ReadUntilFinal<drum::v1::WatchRunResponse, drum::v1::Run>(
      &context, reader.get(), handler,
      [](const drum::v1::WatchRunResponse& e) { return e.has_run() ? &e.run() : nullptr; },
      "run's final record");
}

StatusOr<drum::v1::Sweep> DrumClient::CreateSweep(const drum::v1::CreateSweepRequest& request) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::Sweep>(&context, [&](grpc::ClientContext* c, drum::v1::Sweep* r) {
    return stub_->CreateSweep(c, request, r);
  });
}

StatusOr<drum::v1::Sweep> DrumClient::GetSweep(const std::string& sweep_id) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::GetSweepRequest request;
  request.set_sweep_id(sweep_id);
  return Unary<drum::v1::Sweep>(&context, [&](grpc::ClientContext* c, drum::v1::Sweep* r) {
    return stub_->GetSweep(c, request, r);
  });
}

StatusOr<drum::v1::Sweep> DrumClient::CancelSweep(const std::string& sweep_id) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::CancelSweepRequest request;
  request.set_sweep_id(sweep_id);
  return Unary<drum::v1::Sweep>(&context, [&](grpc::ClientContext* c, drum::v1::Sweep* r) {
    return stub_->CancelSweep(c, request, r);
  });
}

StatusOr<drum::v1::ListSweepsResponse> DrumClient::ListSweeps(
    const drum::v1::ListSweepsRequest& request) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::ListSweepsResponse>(
      &context, [&](grpc::ClientContext* c, drum::v1::ListSweepsResponse* r) {
        return stub_->ListSweeps(c, request, r);
      });
}

StatusOr<drum::v1::Sweep> DrumClient::WatchSweep(const std::string& sweep_id,
                                                 const SweepWatchHandler& handler,
                                                 double deadline_seconds) {
  grpc::ClientContext context;
  SetDeadline(&context, deadline_seconds);
  drum::v1::WatchSweepRequest request;
  request.set_sweep_id(sweep_id);
  auto reader = stub_->WatchSweep(&context, request);
  return ReadUntilFinal<drum::v1::WatchSweepResponse, drum::v1::Sweep>(
      &context, reader.get(), handler,
      [](const drum::v1::WatchSweepResponse& e) { return e.has_sweep() ? &e.sweep() : nullptr; },
      "sweep's final record");
}

StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> DrumClient::CheckHealth(
    const std::string& service) {
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  grpc::Status s = health_->Check(&context, request, &response);
  if (!s.ok()) return FromGrpcStatus(s);
  return response.status();
}

Status DrumClient::WatchHealth(
    const std::function<bool(grpc::health::v1::HealthCheckResponse::ServingStatus)>& handler,
    double deadline_seconds) {
  grpc::ClientContext context;
  SetDeadline(&context, deadline_seconds);
  grpc::health::v1::HealthCheckRequest request;
  std::unique_ptr<grpc::ClientReader<grpc::health::v1::HealthCheckResponse>> reader =
      health_->Watch(&context, request);
  grpc::health::v1::HealthCheckResponse response;
  while (reader->Read(&response)) {
    if (!handler(response.status())) {
      context.TryCancel();
      while (reader->Read(&response)) {
      }
      reader->Finish();
      return Status::Ok();
    }
  }
  return FromGrpcStatus(reader->Finish());
}

bool DrumClient::WaitForConnected(double seconds) {
  return channel_->WaitForConnected(std::chrono::system_clock::now() +
                                    std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6)));
}

}  // namespace drum::client
