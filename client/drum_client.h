// DrumClient: a blocking client of drumsimd (drum.v1.DrumService plus the
// standard health service), used by the drumsim CLI and the server tests.
//
// Every unary call carries a deadline of Options::timeout_seconds. Errors come
// back as drum::Status (FromGrpcStatus): the application codes keep their
// meaning; UNAVAILABLE and DEADLINE_EXCEEDED (the daemon is unreachable, starting
// or draining) become kUnavailable with the gRPC message.
//
// Transport (docs/security.md): "unix:PATH" servers are reached with local
// credentials; with Options::ca_file the channel is TLS (and mutual TLS with
// cert_file + key_file); otherwise plain TCP. Options::token is sent as
// `authorization: Bearer <token>` on every call; gRPC sends call credentials
// only over TLS or local connections, so a token with a plain TCP server is
// refused up front: every call then returns that INVALID_ARGUMENT (status()).
//
// Thread-safety: a DrumClient may be used from several threads at once (gRPC
// stubs and channels are thread-safe).
#ifndef DRUM_CLIENT_DRUM_CLIENT_H_
#define DRUM_CLIENT_DRUM_CLIENT_H_

#include <grpcpp/grpcpp.h>

#include <functional>
#include <memory>
#include <ostream>
#include <string>

#include "base/status.h"
#include "drum/v1/drum_service.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"

namespace drum::client {

// The server address: $DRUMSIM_SERVER if set and non-empty, else 127.0.0.1:50051.
std::string DefaultServerAddress();

// ${XDG_CONFIG_HOME:-$HOME/.config}/drumsim/token.
std::string DefaultTokenFilePath();

// The token stored in `path` (first line, blanks trimmed); "" if there is none.
// `warning` (may be null) receives a note if the file is readable by others.
std::string ReadTokenFile(const std::string& path, std::string* warning);

// gRPC status -> drum::Status (see the header comment).
Status FromGrpcStatus(const grpc::Status& status);

class DrumClient {
 public:
  struct Options {
    std::string server = "127.0.0.1:50051";
    double timeout_seconds = 10;  // deadline of every unary call
    std::string ca_file;    // PEM CA(s): use TLS and verify the server's certificate against it
    std::string cert_file;  // PEM client certificate (mutual TLS; needs ca_file and key_file)
    std::string key_file;   // PEM private key of cert_file
    std::string token;      // bearer token ("" = none); needs TLS (ca_file) or a unix: server
  };

  explicit DrumClient(Options options);

  StatusOr<drum::v1::Run> CreateRun(const drum::v1::CreateRunRequest& request);
  // `view`: RUN_VIEW_BASIC leaves out the resolved scene (polling, `wait`).
  StatusOr<drum::v1::Run> GetRun(const std::string& run_id,
                                 drum::v1::RunView view = drum::v1::RUN_VIEW_FULL);
  StatusOr<drum::v1::ListRunsResponse> ListRuns(const drum::v1::ListRunsRequest& request);
  StatusOr<drum::v1::Run> CancelRun(const std::string& run_id);
  // A run's files on the daemon (particles.csv, the ParaView series).
  StatusOr<drum::v1::ListRunFilesResponse> ListRunFiles(const std::string& run_id);
  // Copies one of them to `out` in pages of 1 MiB (one ReadRunFile call each,
  // each under the timeout); returns the bytes written.
  StatusOr<int64_t> DownloadRunFile(const std::string& run_id, const std::string& name,
                                    std::ostream& out);

  // Receives one WatchRun event; return false to stop watching (the call is
  // cancelled; the run is not affected).
  using WatchHandler = std::function<bool(const drum::v1::WatchRunResponse&)>;

  // Streams WatchRun until the stream ends or `handler` returns false. No
  // deadline unless `deadline_seconds` > 0. Returns the run's final record when the
  // stream delivered one (also for a FAILED run, whose stream ends ABORTED);
  // kCancelled if the handler stopped the watch; otherwise the stream's error
  // (e.g. kUnavailable when the daemon drains: watch again from the next index).
  StatusOr<drum::v1::Run> WatchRun(const drum::v1::WatchRunRequest& request,
                                   const WatchHandler& handler, double deadline_seconds = 0);

  StatusOr<drum::v1::Sweep> CreateSweep(const drum::v1::CreateSweepRequest& request);
  StatusOr<drum::v1::Sweep> GetSweep(const std::string& sweep_id);
  StatusOr<drum::v1::ListSweepsResponse> ListSweeps(const drum::v1::ListSweepsRequest& request);
  StatusOr<drum::v1::Sweep> CancelSweep(const std::string& sweep_id);

  // Receives one WatchSweep event; return false to stop watching.
  using SweepWatchHandler = std::function<bool(const drum::v1::WatchSweepResponse&)>;
  // Streams WatchSweep like WatchRun: returns the final Sweep when the stream
  // delivered it (also for a FAILED sweep, whose stream ends ABORTED), kCancelled
  // if the handler stopped, else the stream's error.
  StatusOr<drum::v1::Sweep> WatchSweep(const std::string& sweep_id,
                                       const SweepWatchHandler& handler,
                                       double deadline_seconds = 0);

  // grpc.health.v1.Health/Check of `service` ("" = the whole server).
  StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> CheckHealth(
      const std::string& service = "");

  // Opens a grpc.health.v1.Health/Watch stream; `handler` gets each status until it
  // returns false or the stream ends. Returns the stream's end status.
  Status WatchHealth(
      const std::function<bool(grpc::health::v1::HealthCheckResponse::ServingStatus)>& handler,
      double deadline_seconds);

  // Waits up to `seconds` for the channel to connect.
  bool WaitForConnected(double seconds);

  const Options& options() const { return options_; }
  // OK, or why the channel could not be set up (unreadable CA, certificate or
  // key file; a token over plain TCP). Every call returns it when not OK.
  const Status& status() const { return status_; }

 private:
  void SetDeadline(grpc::ClientContext* context, double seconds) const;

  const Options options_;
  Status status_;  // set once by the constructor
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<drum::v1::DrumService::Stub> stub_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
};

}  // namespace drum::client

#endif  // DRUM_CLIENT_DRUM_CLIENT_H_
