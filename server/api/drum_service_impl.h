// DrumServiceImpl: the drum.v1.DrumService implementation (callback API).
//
// Unary methods validate, make one or two short store calls, and finish at once;
// they never wait for an engine (runs execute in the RunExecutor). WatchRun
// returns a WatchReactor fed by the RunHub.
//
// The service is registered before the store is open, so the daemon can answer
// health checks during start-up; until Attach() every method answers UNAVAILABLE.
// After StopAccepting() (draining) CreateRun and CreateSweep answer UNAVAILABLE.
// The gate is read under the create lock, right before the store commits, so
// nothing is stored once StopAccepting() has returned.
//
// Callers (server/guard/auth.h): each RPC first asks the Authorizer set by
// SetAuthorizer (none: every caller is an admin) for the caller and its
// permission; created runs and sweeps record the caller as owner, and cancels
// check it.
//
// Thread-safety: all methods may be called concurrently (gRPC does).
#ifndef DRUM_SERVER_API_DRUM_SERVICE_IMPL_H_
#define DRUM_SERVER_API_DRUM_SERVICE_IMPL_H_

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <cstdint>
#include <mutex>
#include <string>

#include "base/mutex.h"
#include "drum/v1/drum_service.grpc.pb.h"
#include "engine/cost_limits.h"
#include "server/exec/run_executor.h"
#include "server/exec/run_hub.h"
#include "server/guard/auth.h"
#include "server/guard/stream_quota.h"
#include "server/records/run_files.h"
#include "server/sweep/sweep_coordinator.h"
#include "server/sweep/sweep_watch_hub.h"
#include "storage/run_store.h"

namespace drum::server {

class DrumServiceImpl final : public drum::v1::DrumService::CallbackService {
 public:
  struct Options {
    int64_t queue_limit = 1000;           // queued runs at most; <= 0: unlimited
    size_t watch_buffer = 256;            // messages buffered per WatchRun stream
    StreamQuota* stream_quota = nullptr;  // per-client cap on open Watch streams (null: none)
    // Cost bounds of one run (engine/cost_limits.h): CreateRun and every point of
    // CreateSweep are refused (RESOURCE_EXHAUSTED) before anything is stored.
    engine::CostLimits cost_limits;
    // The runs' folders (<run_files_root>/<run id>/: particles.csv, snapshots),
    // served by ListRunFiles / ReadRunFile; "" = none served.
    std::string run_files_root;
    // The threads, queue bound and deadline of ListRunFiles / ReadRunFile.
    RunFileReader::Options file_reader;
  };

  explicit DrumServiceImpl(Options options)
      : options_(options), file_reader_(options.file_reader) {}

  // Makes the service usable. The pointers must outlive the service's calls
  // (the daemon shuts the gRPC server down before destroying them).
  // `sweeps` and `sweep_watch` may be null (in-process tests without sweeps): the
  // sweep RPCs then answer UNAVAILABLE.
  void Attach(storage::RunStore* store, RunHub* hub, RunExecutor* executor,
              SweepCoordinator* sweeps = nullptr, SweepWatchHub* sweep_watch = nullptr);
  // Authentication and roles (server/guard/auth.h); null (the default) = no tokens,
  // every caller is an admin. Set before the server starts; must outlive it.
  void SetAuthorizer(const Authorizer* auth) { auth_ = auth; }
  // Draining: CreateRun and CreateSweep answer UNAVAILABLE from now on. Waits for
  // the creates that are committing (it takes their lock), so when it returns
  // every run the store will hold from this daemon is stored already.
  void StopAccepting();

  grpc::ServerUnaryReactor* CreateRun(grpc::CallbackServerContext* context,
                                      const drum::v1::CreateRunRequest* request,
                                      drum::v1::Run* response) override;
  grpc::ServerUnaryReactor* GetRun(grpc::CallbackServerContext* context,
                                   const drum::v1::GetRunRequest* request,
                                   drum::v1::Run* response) override;
  grpc::ServerUnaryReactor* ListRunFiles(grpc::CallbackServerContext* context,
                                         const drum::v1::ListRunFilesRequest* request,
                                         drum::v1::ListRunFilesResponse* response) override;
  grpc::ServerUnaryReactor* ReadRunFile(grpc::CallbackServerContext* context,
                                        const drum::v1::ReadRunFileRequest* request,
                                        drum::v1::ReadRunFileResponse* response) override;
  grpc::ServerUnaryReactor* ListRuns(grpc::CallbackServerContext* context,
                                     const drum::v1::ListRunsRequest* request,
                                     drum::v1::ListRunsResponse* response) override;
  grpc::ServerUnaryReactor* CancelRun(grpc::CallbackServerContext* context,
                                      const drum::v1::CancelRunRequest* request,
                                      drum::v1::Run* response) override;
  grpc::ServerWriteReactor<drum::v1::WatchRunResponse>* WatchRun(
      grpc::CallbackServerContext* context, const drum::v1::WatchRunRequest* request) override;
  grpc::ServerUnaryReactor* CreateSweep(grpc::CallbackServerContext* context,
                                        const drum::v1::CreateSweepRequest* request,
                                        drum::v1::Sweep* response) override;
  grpc::ServerUnaryReactor* GetSweep(grpc::CallbackServerContext* context,
                                     const drum::v1::GetSweepRequest* request,
                                     drum::v1::Sweep* response) override;
  grpc::ServerUnaryReactor* ListSweeps(grpc::CallbackServerContext* context,
                                       const drum::v1::ListSweepsRequest* request,
                                       drum::v1::ListSweepsResponse* response) override;
  grpc::ServerUnaryReactor* CancelSweep(grpc::CallbackServerContext* context,
                                        const drum::v1::CancelSweepRequest* request,
                                        drum::v1::Sweep* response) override;
  grpc::ServerWriteReactor<drum::v1::WatchSweepResponse>* WatchSweep(
      grpc::CallbackServerContext* context, const drum::v1::WatchSweepRequest* request) override;

  // The statuses behind the unary methods (also used by the in-process tests).
  // `caller` (null = trusted, an admin named ""): the owner of what is created,
  // and whose ownership a cancel checks (server/guard/auth.h, CheckOwner).
  Status DoCreateRun(const drum::v1::CreateRunRequest& request, drum::v1::Run* response,
                     const Caller* caller = nullptr);
  Status DoGetRun(const drum::v1::GetRunRequest& request, drum::v1::Run* response);
  // The id of an existing run, whose folder the run-file RPCs serve (NOT_FOUND
  // for an unknown one).
  StatusOr<std::string> RunFolder(const std::string& run_id);
  Status DoListRuns(const drum::v1::ListRunsRequest& request, drum::v1::ListRunsResponse* response);
  Status DoCancelRun(const drum::v1::CancelRunRequest& request, drum::v1::Run* response,
                     const Caller* caller = nullptr);
  // CreateSweep validates every point's scene with the engine (tens of
  // microseconds each; at most kMaxSweepPoints) and stores the sweep with all its
  // runs in one transaction.
  Status DoCreateSweep(const drum::v1::CreateSweepRequest& request, drum::v1::Sweep* response,
                       const Caller* caller = nullptr);
  Status DoGetSweep(const drum::v1::GetSweepRequest& request, drum::v1::Sweep* response);
  Status DoListSweeps(const drum::v1::ListSweepsRequest& request,
                      drum::v1::ListSweepsResponse* response);
  // Cancels every QUEUED or RUNNING point through DoCancelRun, then pokes the
  // sweep coordinator (which moves the sweep to its terminal state).
  Status DoCancelSweep(const drum::v1::CancelSweepRequest& request, drum::v1::Sweep* response,
                       const Caller* caller = nullptr);

 private:
  // Takes the caller's slot for one more open stream (RESOURCE_EXHAUSTED beyond the cap).
  // `user`: the authenticated caller ("" without tokens: the peer's host counts).
  Status AcquireStream(const grpc::CallbackServerContext& context, const std::string& user,
                       StreamQuota::Ticket* ticket);
  Status CheckAttached() const;
  Status CheckSweepsAttached() const;

  const Options options_;
  std::atomic<bool> attached_{false};
  storage::RunStore* store_ = nullptr;  // set once by Attach, before attached_
  RunHub* hub_ = nullptr;
  RunExecutor* executor_ = nullptr;
  SweepCoordinator* sweeps_ = nullptr;
  SweepWatchHub* sweep_watch_ = nullptr;
  // Makes "check the gate, count queued, then insert" atomic among creates and
  // against StopAccepting.
  Mutex create_mu_;
  bool accepting_ ABSL_GUARDED_BY(create_mu_) = true;
  const Authorizer* auth_ = nullptr;  // set before serving (SetAuthorizer); null = no tokens
  RunFileReader file_reader_;         // ListRunFiles / ReadRunFile, off the gRPC threads
};

}  // namespace drum::server

#endif  // DRUM_SERVER_API_DRUM_SERVICE_IMPL_H_
