#include "client/drum_client.h"

#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace drum::client {

std::string DefaultServerAddress() {
  const char* env = std::getenv("DRUMSIM_SERVER");
  if (env != nullptr && *env != '\0') return env;
  return "127.0.0.1:50051";
}

std::string DefaultTokenFilePath() {
  std::filesystem::path base;
  const char* xdg = std::getenv("XDG_CONFIG_HOME");
  if (xdg != nullptr && *xdg != '\0') {
    base = xdg;
  } else {
    const char* home = std::getenv("HOME");
    base = std::filesystem::path(home != nullptr && *home != '\0' ? home : ".") / ".config";
  }
  return (base / "drumsim" / "token").string();
}

std::string ReadTokenFile(const std::string& path, std::string* warning) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) return "";
  const size_t b = line.find_first_not_of(" \t\r");
  const size_t e = line.find_last_not_of(" \t\r");
  if (b == std::string::npos) return "";
  struct stat st {};
  if (warning != nullptr && ::stat(path.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
    *warning = "the token file " + path + " is readable by others; chmod 600 it";
  }
  return line.substr(b, e - b + 1);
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
    case grpc::StatusCode::UNAUTHENTICATED:
      return Status::Unauthenticated(m);
    case grpc::StatusCode::PERMISSION_DENIED:
      return Status::PermissionDenied(m);
    default:
      return Status::Internal(m);
  }
}

namespace {

bool ReadWholeFile(const std::string& path, std::string* out) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream text;
  text << in.rdbuf();
  *out = text.str();
  return !out->empty();
}

// The channel credentials for `o` (see the header comment), or why not.
StatusOr<std::shared_ptr<grpc::ChannelCredentials>> Credentials(const DrumClient::Options& o) {
  const bool unix_socket = o.server.rfind("unix:", 0) == 0;
  std::shared_ptr<grpc::ChannelCredentials> channel;
  if (unix_socket) {
    channel = grpc::experimental::LocalCredentials(UDS);
  } else if (!o.ca_file.empty()) {
    grpc::SslCredentialsOptions ssl;
    if (!ReadWholeFile(o.ca_file, &ssl.pem_root_certs)) {
      return Status::DataLoss("--ca " + o.ca_file + ": cannot read the file");
    }
    if (o.cert_file.empty() != o.key_file.empty()) {
      return Status::InvalidArgument("--cert and --key go together (mutual TLS)");
    }
    if (!o.cert_file.empty()) {
      if (!ReadWholeFile(o.cert_file, &ssl.pem_cert_chain)) {
        return Status::DataLoss("--cert " + o.cert_file + ": cannot read the file");
      }
      if (!ReadWholeFile(o.key_file, &ssl.pem_private_key)) {
        return Status::DataLoss("--key " + o.key_file + ": cannot read the file");
      }
    }
    channel = grpc::SslCredentials(ssl);
  } else {
    if (!o.cert_file.empty()) {
      return Status::InvalidArgument("--cert: a client certificate needs TLS: give --ca FILE");
    }
    if (!o.token.empty()) {
      return Status::InvalidArgument(
          "refusing to use the token with " + o.server +
          ": tokens need TLS (--ca FILE or DRUMSIM_CA) or a unix: socket (--server unix:PATH); "
          "gRPC does not send them over plain TCP");
    }
    return grpc::InsecureChannelCredentials();
  }
  if (o.token.empty()) return channel;
  return grpc::CompositeChannelCredentials(channel, grpc::AccessTokenCredentials(o.token));
}

}  // namespace

DrumClient::DrumClient(Options options) : options_(std::move(options)) {
  StatusOr<std::shared_ptr<grpc::ChannelCredentials>> credentials = Credentials(options_);
  if (!credentials.ok()) {
    // Never connects: every call returns status_ first.
    status_ = credentials.status();
    credentials = grpc::InsecureChannelCredentials();
  }
  // A run's resolved scene can be megabytes (explicit particles): a FULL view
  // of one (GetRun) must fit. 64 MiB is 4x the daemon's request limit.
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  channel_ = grpc::CreateCustomChannel(options_.server, *credentials, args);
  stub_ = drum::v1::DrumService::NewStub(channel_);
  health_ = grpc::health::v1::Health::NewStub(channel_);
}

void DrumClient::SetDeadline(grpc::ClientContext* context, double seconds) const {
  if (!(seconds > 0)) return;        // 0 or NaN: no deadline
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
                               const Handler& handler, const FinalOf& final_of, const char* what) {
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
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::Run>(&context, [&](grpc::ClientContext* c, drum::v1::Run* r) {
    return stub_->CreateRun(c, request, r);
  });
}

StatusOr<drum::v1::Run> DrumClient::GetRun(const std::string& run_id, drum::v1::RunView view) {
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::GetRunRequest request;
  request.set_run_id(run_id);
  request.set_view(view);
  return Unary<drum::v1::Run>(&context, [&](grpc::ClientContext* c, drum::v1::Run* r) {
    return stub_->GetRun(c, request, r);
  });
}

StatusOr<drum::v1::ListRunFilesResponse> DrumClient::ListRunFiles(const std::string& run_id) {
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::ListRunFilesRequest request;
  request.set_run_id(run_id);
  return Unary<drum::v1::ListRunFilesResponse>(
      &context, [&](grpc::ClientContext* c, drum::v1::ListRunFilesResponse* r) {
        return stub_->ListRunFiles(c, request, r);
      });
}

StatusOr<int64_t> DrumClient::DownloadRunFile(const std::string& run_id, const std::string& name,
                                              std::ostream& out) {
  if (!status_.ok()) return status_;
  int64_t offset = 0;
  while (true) {
    grpc::ClientContext context;
    SetDeadline(&context, options_.timeout_seconds);
    drum::v1::ReadRunFileRequest request;
    request.set_run_id(run_id);
    request.set_name(name);
    request.set_offset(offset);
    StatusOr<drum::v1::ReadRunFileResponse> chunk = Unary<drum::v1::ReadRunFileResponse>(
        &context, [&](grpc::ClientContext* c, drum::v1::ReadRunFileResponse* r) {
          return stub_->ReadRunFile(c, request, r);
        });
    if (!chunk.ok()) return chunk.status();
    out.write(chunk->data().data(), static_cast<std::streamsize>(chunk->data().size()));
    if (!out) return Status::Unavailable("cannot write " + name);
    offset += static_cast<int64_t>(chunk->data().size());
    if (chunk->eof() || chunk->data().empty()) return offset;
  }
}

StatusOr<drum::v1::ListRunsResponse> DrumClient::ListRuns(
    const drum::v1::ListRunsRequest& request) {
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::ListRunsResponse>(
      &context, [&](grpc::ClientContext* c, drum::v1::ListRunsResponse* r) {
        return stub_->ListRuns(c, request, r);
      });
}

StatusOr<drum::v1::Run> DrumClient::CancelRun(const std::string& run_id) {
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, deadline_seconds);
  auto reader = stub_->WatchRun(&context, request);
  return ReadUntilFinal<drum::v1::WatchRunResponse, drum::v1::Run>(
      &context, reader.get(), handler,
      [](const drum::v1::WatchRunResponse& e) { return e.has_run() ? &e.run() : nullptr; },
      "run's final record");
}

StatusOr<drum::v1::Sweep> DrumClient::CreateSweep(const drum::v1::CreateSweepRequest& request) {
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  return Unary<drum::v1::Sweep>(&context, [&](grpc::ClientContext* c, drum::v1::Sweep* r) {
    return stub_->CreateSweep(c, request, r);
  });
}

StatusOr<drum::v1::Sweep> DrumClient::GetSweep(const std::string& sweep_id) {
  if (!status_.ok()) return status_;
  grpc::ClientContext context;
  SetDeadline(&context, options_.timeout_seconds);
  drum::v1::GetSweepRequest request;
  request.set_sweep_id(sweep_id);
  return Unary<drum::v1::Sweep>(&context, [&](grpc::ClientContext* c, drum::v1::Sweep* r) {
    return stub_->GetSweep(c, request, r);
  });
}

StatusOr<drum::v1::Sweep> DrumClient::CancelSweep(const std::string& sweep_id) {
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return status_;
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
  if (!status_.ok()) return false;
  return channel_->WaitForConnected(std::chrono::system_clock::now() +
                                    std::chrono::microseconds(static_cast<int64_t>(seconds * 1e6)));
}

}  // namespace drum::client
