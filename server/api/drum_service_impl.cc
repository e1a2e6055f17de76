#include "server/api/drum_service_impl.h"

#include <spdlog/spdlog.h>

#include <utility>

#include "convert/scene_conversion.h"
#include "server/api/watch_reactor.h"
#include "server/guard/request_log_interceptor.h"
#include "server/records/grpc_status.h"
#include "server/records/run_conversion.h"
#include "server/records/run_files.h"
#include "server/records/run_name.h"
#include "server/sweep/sweep_conversion.h"
#include "server/sweep/sweep_spec.h"

namespace drum::server {

namespace {

constexpr size_t kMaxRequestIdBytes = 200;

// A stream that ends at once with `status` (for requests refused up front).
template <typename Response>
class FinishedWriter final : public grpc::ServerWriteReactor<Response> {
 public:
  explicit FinishedWriter(const grpc::Status& status) { this->Finish(status); }
  void OnDone() override { delete this; }
};

// " req=ID" for a log line of the caller's call ("" without one).
std::string RequestTag(const Caller* caller) {
  return caller != nullptr && !caller->request_id.empty() ? " req=" + caller->request_id : "";
}

grpc::ServerUnaryReactor* FinishUnary(grpc::CallbackServerContext* context, const Status& status) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  reactor->Finish(ToGrpcStatus(status));
  return reactor;
}

// Request ids are scoped per owner in the store ("<owner>\x1f<id>"), so a
// control character, which no client's id needs, is refused.
Status CheckRequestId(const std::string& request_id) {
  if (request_id.size() > kMaxRequestIdBytes) {
    return Status::InvalidArgument("request_id: longer than 200 bytes");
  }
  for (unsigned char c : request_id) {
    if (c < 0x20 || c == 0x7f) {
      return Status::InvalidArgument("request_id: control characters are not allowed");
    }
  }
  return Status::Ok();
}

Status CheckRunId(const std::string& run_id) {
  if (run_id.empty()) return Status::InvalidArgument("run_id: required");
  return Status::Ok();
}

}  // namespace

void DrumServiceImpl::Attach(storage::RunStore* store, RunHub* hub, RunExecutor* executor,
                             SweepCoordinator* sweeps, SweepWatchHub* sweep_watch) {
  store_ = store;
  hub_ = hub;
  executor_ = executor;
  sweeps_ = sweeps;
  sweep_watch_ = sweep_watch;
  attached_.store(true, std::memory_order_release);
}

void DrumServiceImpl::StopAccepting() {
  MutexLock lock(create_mu_);
  accepting_ = false;
}

Status DrumServiceImpl::CheckAttached() const {
  if (!attached_.load(std::memory_order_acquire)) {
    return Status::Unavailable("drumsimd is starting up; retry shortly");
  }
  return Status::Ok();
}

Status DrumServiceImpl::CheckSweepsAttached() const {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  if (sweeps_ == nullptr || sweep_watch_ == nullptr) {
    return Status::Unavailable("this server does not run sweeps");
  }
  return Status::Ok();
}

Status DrumServiceImpl::DoCreateRun(const drum::v1::CreateRunRequest& request,
                                    drum::v1::Run* response, const Caller* caller) {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  DRUM_RETURN_IF_ERROR(CheckRequestId(request.request_id()));
  DRUM_RETURN_IF_ERROR(CheckRunName("name", request.name()));
  // Validation, JSON depth and cost bounds (CheckSceneCost) before anything is stored.
  StatusOr<nlohmann::json> resolved = ResolveRequestScene(request, options_.cost_limits);
  if (!resolved.ok()) return resolved.status();
  const std::string scene_json = resolved->dump();

  auto check_same_scene = [&](const storage::RunRecord& existing) {
    if (existing.scene_json != scene_json) {
      return Status::AlreadyExists("request_id " + request.request_id() + " was used for run " +
                                   existing.id + " with a different scene");
    }
    return Status::Ok();
  };

  MutexLock lock(create_mu_);
  if (!accepting_) return Status::Unavailable("drumsimd is draining; not accepting runs");
  if (options_.queue_limit > 0) {
    const int64_t queued = store_->CountRuns(storage::RunState::kQueued);
    if (queued < 0) return Status::Unavailable("cannot read the store");
    if (queued >= options_.queue_limit) {
      if (!request.request_id().empty()) {
        StatusOr<std::optional<storage::RunRecord>> existing =
            store_->FindRunByRequestId(request.request_id(), caller != nullptr ? caller->name : "");
        if (!existing.ok()) return existing.status();
        if (existing->has_value()) {
          DRUM_RETURN_IF_ERROR(check_same_scene(**existing));
          *response = RunToProto(**existing, store_->SampleCount((*existing)->id),
                                 request.view() != drum::v1::RUN_VIEW_BASIC);
          return Status::Ok();
        }
      }
      return Status::ResourceExhausted("the queue is full: " + std::to_string(queued) +
                                       " runs queued (limit " +
                                       std::to_string(options_.queue_limit) + ")");
    }
  }
  bool created = false;
  StatusOr<storage::RunRecord> record =
      store_->CreateRun(scene_json, request.request_id(), "", -1, &created,
                        caller != nullptr ? caller->name : "", request.name());
  if (!record.ok()) return record.status();
  if (!created) {
    DRUM_RETURN_IF_ERROR(check_same_scene(*record));
    *response = RunToProto(*record, store_->SampleCount(record->id),
                           request.view() != drum::v1::RUN_VIEW_BASIC);
    return Status::Ok();
  }
  spdlog::info("run {} QUEUED{}{}", record->id, RequestTag(caller),
               request.request_id().empty() ? "" : " (request_id " + request.request_id() + ")");
  executor_->Notify();
  *response = RunToProto(*record, 0, request.view() != drum::v1::RUN_VIEW_BASIC);
  return Status::Ok();
}

Status DrumServiceImpl::DoGetRun(const drum::v1::GetRunRequest& request, drum::v1::Run* response) {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  DRUM_RETURN_IF_ERROR(CheckRunId(request.run_id()));
  StatusOr<storage::RunRecord> record = store_->GetRun(request.run_id());
  if (!record.ok()) return record.status();
  *response = RunToProto(*record, store_->SampleCount(record->id),
                         request.view() != drum::v1::RUN_VIEW_BASIC);
  return Status::Ok();
}

StatusOr<std::string> DrumServiceImpl::RunFolder(const std::string& run_id) {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  DRUM_RETURN_IF_ERROR(CheckRunId(run_id));
  StatusOr<storage::RunRecord> record = store_->GetRun(run_id);
  if (!record.ok()) return record.status();
  return record->id;
}

grpc::ServerUnaryReactor* DrumServiceImpl::ListRunFiles(
    grpc::CallbackServerContext* context, const drum::v1::ListRunFilesRequest* request,
    drum::v1::ListRunFilesResponse* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "ListRunFiles");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  StatusOr<std::string> id = RunFolder(request->run_id());
  if (!id.ok()) return FinishUnary(context, id.status());
  if (options_.run_files_root.empty()) return FinishUnary(context, Status::Ok());
  // The directory walk runs on the file reader's threads, answered by its deadline.
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  auto files = std::make_shared<StatusOr<std::vector<RunFileInfo>>>(std::vector<RunFileInfo>());
  file_reader_.Submit(
      [files, root = options_.run_files_root, id = *id] {
        *files = server::ListRunFiles(root, id);
        return files->status();
      },
      [files, reactor, response](const Status& status) {
        if (status.ok()) {
          for (const RunFileInfo& f : **files) {
            drum::v1::RunFile* out = response->add_files();
            out->set_name(f.name);
            out->set_size(f.size);
          }
        }
        reactor->Finish(ToGrpcStatus(status));
      });
  return reactor;
}

grpc::ServerUnaryReactor* DrumServiceImpl::ReadRunFile(grpc::CallbackServerContext* context,
                                                       const drum::v1::ReadRunFileRequest* request,
                                                       drum::v1::ReadRunFileResponse* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "ReadRunFile");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  StatusOr<std::string> id = RunFolder(request->run_id());
  if (!id.ok()) return FinishUnary(context, id.status());
  if (options_.run_files_root.empty()) {
    return FinishUnary(context, Status::NotFound("this daemon serves no run files"));
  }
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  auto chunk = std::make_shared<StatusOr<RunFileChunk>>(RunFileChunk());
  file_reader_.Submit(
      [chunk, root = options_.run_files_root, id = *id, name = request->name(),
       offset = request->offset(), max_bytes = request->max_bytes()] {
        *chunk = server::ReadRunFile(root, id, name, offset, max_bytes);
        return chunk->status();
      },
      [chunk, reactor, response](const Status& status) {
        if (status.ok()) {
          response->set_data(std::move((*chunk)->data));
          response->set_size((*chunk)->size);
          response->set_eof((*chunk)->eof);
        }
        reactor->Finish(ToGrpcStatus(status));
      });
  return reactor;
}

Status DrumServiceImpl::DoListRuns(const drum::v1::ListRunsRequest& request,
                                   drum::v1::ListRunsResponse* response) {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  if (request.page_size() < 0) return Status::InvalidArgument("page_size: must be >= 0");
  std::optional<storage::RunState> state;
  if (request.state() != drum::v1::RUN_STATE_UNSPECIFIED) {
    state = RunStateFromProto(request.state());
    if (!state) {
      return Status::InvalidArgument("state: unknown value " + std::to_string(request.state()));
    }
  }
  DRUM_RETURN_IF_ERROR(CheckRunName("name", request.name()));
  std::string next;
  StatusOr<std::vector<storage::RunRecord>> runs = store_->ListRuns(
      state, request.page_size(), request.page_token(), &next, /*sweep_id=*/"", request.name());
  if (!runs.ok()) return runs.status();
  const bool full = request.view() == drum::v1::RUN_VIEW_FULL;
  for (const auto& r : *runs)
    *response->add_runs() = RunToProto(r, store_->SampleCount(r.id), full);
  response->set_next_page_token(next);
  return Status::Ok();
}

Status DrumServiceImpl::DoCancelRun(const drum::v1::CancelRunRequest& request,
                                    drum::v1::Run* response, const Caller* caller) {
  DRUM_RETURN_IF_ERROR(CheckAttached());
  DRUM_RETURN_IF_ERROR(CheckRunId(request.run_id()));
  const std::string& id = request.run_id();
  if (caller != nullptr && caller->role != Role::kAdmin) {  // ownership (server/guard/auth.h)
    StatusOr<storage::RunRecord> owned = store_->GetRun(id);
    if (!owned.ok()) return owned.status();
    DRUM_RETURN_IF_ERROR(CheckOwner(*caller, owned->owner, "run " + id));
  }
  StatusOr<storage::RunRecord> record = store_->RequestCancel(id);
  if (!record.ok()) {
    if (record.status().code() != StatusCode::kFailedPrecondition) return record.status();
    // Terminal: a repeated cancel of a cancelled run is fine (idempotent).
    StatusOr<storage::RunRecord> current = store_->GetRun(id);
    if (!current.ok()) return current.status();
    if (current->state != storage::RunState::kCancelled) {
      return Status::FailedPrecondition("run " + id + " already " +
                                        storage::RunStateName(current->state) +
                                        "; only queued or running runs can be cancelled");
    }
    *response = RunToProto(*current, store_->SampleCount(id), false);
    return Status::Ok();
  }
  if (record->state == storage::RunState::kRunning) {
    // If the worker has not registered the run yet, it sees the store's flag.
    executor_->Cancel(id);
    spdlog::info("run {} cancel requested (running){}", id, RequestTag(caller));
  } else if (record->state == storage::RunState::kCancelled) {
    spdlog::info("run {} CANCELLED (was queued){}", id, RequestTag(caller));
    // A run pending in Slurm is QUEUED in the store: its job is cancelled too.
    if (!record->slurm_job_id.empty()) executor_->Cancel(id);
    hub_->Poke(id);
    // A queued sweep point finished without a worker: the coordinator re-checks
    // the sweep (an enqueue; it never blocks here).
    if (sweeps_ != nullptr) sweeps_->NotifyRunChanged(record->sweep_id);
  }
  *response = RunToProto(*record, store_->SampleCount(id), false);
  return Status::Ok();
}

grpc::ServerUnaryReactor* DrumServiceImpl::CreateRun(grpc::CallbackServerContext* context,
                                                     const drum::v1::CreateRunRequest* request,
                                                     drum::v1::Run* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kSubmit, "CreateRun");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  caller->request_id = RequestIdOf(*context);
  return FinishUnary(context, DoCreateRun(*request, response, &*caller));
}

grpc::ServerUnaryReactor* DrumServiceImpl::GetRun(grpc::CallbackServerContext* context,
                                                  const drum::v1::GetRunRequest* request,
                                                  drum::v1::Run* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "GetRun");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  return FinishUnary(context, DoGetRun(*request, response));
}

grpc::ServerUnaryReactor* DrumServiceImpl::ListRuns(grpc::CallbackServerContext* context,
                                                    const drum::v1::ListRunsRequest* request,
                                                    drum::v1::ListRunsResponse* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "ListRuns");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  return FinishUnary(context, DoListRuns(*request, response));
}

grpc::ServerUnaryReactor* DrumServiceImpl::CancelRun(grpc::CallbackServerContext* context,
                                                     const drum::v1::CancelRunRequest* request,
                                                     drum::v1::Run* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kCancel, "CancelRun");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  caller->request_id = RequestIdOf(*context);
  return FinishUnary(context, DoCancelRun(*request, response, &*caller));
}

Status DrumServiceImpl::AcquireStream(const grpc::CallbackServerContext& context,
                                      const std::string& user, StreamQuota::Ticket* ticket) {
  if (options_.stream_quota == nullptr) return Status::Ok();
  StatusOr<StreamQuota::Ticket> got =
      options_.stream_quota->Acquire(StreamQuota::ClientOf(context, user));
  if (!got.ok()) return got.status();
  *ticket = std::move(*got);
  return Status::Ok();
}

grpc::ServerWriteReactor<drum::v1::WatchRunResponse>* DrumServiceImpl::WatchRun(
    grpc::CallbackServerContext* context, const drum::v1::WatchRunRequest* request) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "WatchRun");
  if (!caller.ok())
    return new FinishedWriter<drum::v1::WatchRunResponse>(ToGrpcStatus(caller.status()));
  StreamQuota::Ticket ticket;
  Status s = AcquireStream(*context, caller->name, &ticket);
  if (s.ok()) s = CheckAttached();
  if (s.ok()) s = CheckRunId(request->run_id());
  if (s.ok() && request->from_index() < 0) {
    s = Status::InvalidArgument("from_index: must be >= 0, got " +
                                std::to_string(request->from_index()));
  }
  if (!s.ok()) return new FinishedWriter<drum::v1::WatchRunResponse>(ToGrpcStatus(s));
  WatchSession::Options options;
  options.run_id = request->run_id();
  options.from_index = request->from_index();
  options.stored_only = request->stored_only();
  options.full_view = request->view() == drum::v1::RUN_VIEW_FULL;
  options.buffer_capacity = options_.watch_buffer;
  return WatchReactor::Create(hub_, std::move(options), std::move(ticket));
}

Status DrumServiceImpl::DoCreateSweep(const drum::v1::CreateSweepRequest& request,
                                      drum::v1::Sweep* response, const Caller* caller) {
  DRUM_RETURN_IF_ERROR(CheckSweepsAttached());
  DRUM_RETURN_IF_ERROR(CheckRequestId(request.request_id()));
  std::vector<std::string> point_scenes;
  // Every point passes CheckSceneCost before anything is stored.
  StatusOr<SweepSpec> spec = ResolveSweepRequest(request, &point_scenes, options_.cost_limits);
  if (!spec.ok()) return spec.status();
  const std::string spec_json = SweepSpecToJson(*spec).dump();

  auto existing_sweep = [&](const storage::SweepRecord& existing) -> Status {
    if (existing.spec_json != spec_json) {
      return Status::AlreadyExists("request_id " + request.request_id() + " was used for sweep " +
                                   existing.id + " with a different request");
    }
    StatusOr<drum::v1::Sweep> sweep = LoadSweep(store_, existing.id);
    if (!sweep.ok()) return sweep.status();
    *response = std::move(*sweep);
    return Status::Ok();
  };

  MutexLock lock(create_mu_);
  if (!accepting_) return Status::Unavailable("drumsimd is draining; not accepting sweeps");
  if (!request.request_id().empty()) {
    StatusOr<std::optional<storage::SweepRecord>> existing =
        store_->FindSweepByRequestId(request.request_id(), caller != nullptr ? caller->name : "");
    if (!existing.ok()) return existing.status();
    if (existing->has_value()) return existing_sweep(**existing);
  }
  if (options_.queue_limit > 0) {
    const int64_t queued = store_->CountRuns(storage::RunState::kQueued);
    if (queued < 0) return Status::Unavailable("cannot read the store");
    const int64_t points = static_cast<int64_t>(point_scenes.size());
    if (queued + points > options_.queue_limit) {
      return Status::ResourceExhausted("the queue cannot take the sweep's " +
                                       std::to_string(points) + " runs: " + std::to_string(queued) +
                                       " runs queued (limit " +
                                       std::to_string(options_.queue_limit) + ")");
    }
  }
  std::vector<std::string> point_labels;  // Run.name = "<sweep name or id>/<label>"
  for (size_t i = 0; i < point_scenes.size(); ++i) point_labels.push_back(spec->PointLabel(i));
  bool created = false;
  StatusOr<storage::SweepRecord> record =
      store_->CreateSweep(spec_json, request.request_id(), point_scenes, &created,
                          caller != nullptr ? caller->name : "", spec->name, point_labels);
  if (!record.ok()) return record.status();
  if (!created) return existing_sweep(*record);
  spdlog::info("sweep {} QUEUED: {} forcings x {} speeds = {} runs{}{}", record->id,
               spec->forcings.size(), spec->omega_rpm.size(), point_scenes.size(),
               RequestTag(caller),
               request.request_id().empty() ? "" : " (request_id " + request.request_id() + ")");
  executor_->Notify();
  StatusOr<drum::v1::Sweep> sweep = LoadSweep(store_, record->id);
  if (!sweep.ok()) return sweep.status();
  *response = std::move(*sweep);
  return Status::Ok();
}

Status DrumServiceImpl::DoGetSweep(const drum::v1::GetSweepRequest& request,
                                   drum::v1::Sweep* response) {
  DRUM_RETURN_IF_ERROR(CheckSweepsAttached());
  if (request.sweep_id().empty()) return Status::InvalidArgument("sweep_id: required");
  StatusOr<drum::v1::Sweep> sweep = LoadSweep(store_, request.sweep_id());
  if (!sweep.ok()) return sweep.status();
  *response = std::move(*sweep);
  return Status::Ok();
}

Status DrumServiceImpl::DoListSweeps(const drum::v1::ListSweepsRequest& request,
                                     drum::v1::ListSweepsResponse* response) {
  DRUM_RETURN_IF_ERROR(CheckSweepsAttached());
  if (request.page_size() < 0) return Status::InvalidArgument("page_size: must be >= 0");
  std::string next;
  StatusOr<std::vector<storage::SweepRecord>> sweeps =
      store_->ListSweeps(request.page_size(), request.page_token(), &next);
  if (!sweeps.ok()) return sweeps.status();
  for (const storage::SweepRecord& r : *sweeps) {
    StatusOr<drum::v1::Sweep> sweep = LoadSweep(store_, r.id);
    if (!sweep.ok()) return sweep.status();
    *response->add_sweeps() = std::move(*sweep);
  }
  response->set_next_page_token(next);
  return Status::Ok();
}

Status DrumServiceImpl::DoCancelSweep(const drum::v1::CancelSweepRequest& request,
                                      drum::v1::Sweep* response, const Caller* caller) {
  DRUM_RETURN_IF_ERROR(CheckSweepsAttached());
  const std::string& id = request.sweep_id();
  if (id.empty()) return Status::InvalidArgument("sweep_id: required");
  StatusOr<storage::SweepRecord> sweep = store_->GetSweep(id);
  if (!sweep.ok()) return sweep.status();
  if (caller != nullptr) DRUM_RETURN_IF_ERROR(CheckOwner(*caller, sweep->owner, "sweep " + id));
  if (storage::IsTerminal(sweep->state) && sweep->state != storage::RunState::kCancelled) {
    return Status::FailedPrecondition("sweep " + id + " already " +
                                      storage::RunStateName(sweep->state) +
                                      "; only queued or running sweeps can be cancelled");
  }
  StatusOr<std::vector<storage::RunRecord>> runs = store_->ListSweepRuns(id);
  if (!runs.ok()) return runs.status();
  int requested = 0;
  for (const storage::RunRecord& r : *runs) {
    if (storage::IsTerminal(r.state)) continue;
    drum::v1::CancelRunRequest cancel;
    cancel.set_run_id(r.id);
    drum::v1::Run ignored;
    Status st = DoCancelRun(cancel, &ignored);
    // A point that finished between the listing and the cancel keeps its result.
    if (!st.ok() && st.code() != StatusCode::kFailedPrecondition) return st;
    ++requested;
  }
  spdlog::info("sweep {} cancel requested ({} of {} points were queued or running)", id, requested,
               runs->size());
  sweeps_->NotifyRunChanged(id);
  StatusOr<drum::v1::Sweep> loaded = LoadSweep(store_, id);
  if (!loaded.ok()) return loaded.status();
  *response = std::move(*loaded);
  return Status::Ok();
}

grpc::ServerUnaryReactor* DrumServiceImpl::CancelSweep(grpc::CallbackServerContext* context,
                                                       const drum::v1::CancelSweepRequest* request,
                                                       drum::v1::Sweep* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kCancel, "CancelSweep");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  caller->request_id = RequestIdOf(*context);
  return FinishUnary(context, DoCancelSweep(*request, response, &*caller));
}

grpc::ServerUnaryReactor* DrumServiceImpl::CreateSweep(grpc::CallbackServerContext* context,
                                                       const drum::v1::CreateSweepRequest* request,
                                                       drum::v1::Sweep* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kSubmit, "CreateSweep");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  caller->request_id = RequestIdOf(*context);
  return FinishUnary(context, DoCreateSweep(*request, response, &*caller));
}

grpc::ServerUnaryReactor* DrumServiceImpl::GetSweep(grpc::CallbackServerContext* context,
                                                    const drum::v1::GetSweepRequest* request,
                                                    drum::v1::Sweep* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "GetSweep");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  return FinishUnary(context, DoGetSweep(*request, response));
}

grpc::ServerUnaryReactor* DrumServiceImpl::ListSweeps(grpc::CallbackServerContext* context,
                                                      const drum::v1::ListSweepsRequest* request,
                                                      drum::v1::ListSweepsResponse* response) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "ListSweeps");
  if (!caller.ok()) return FinishUnary(context, caller.status());
  return FinishUnary(context, DoListSweeps(*request, response));
}

grpc::ServerWriteReactor<drum::v1::WatchSweepResponse>* DrumServiceImpl::WatchSweep(
    grpc::CallbackServerContext* context, const drum::v1::WatchSweepRequest* request) {
  StatusOr<Caller> caller = AuthorizeCall(auth_, *context, Permission::kRead, "WatchSweep");
  if (!caller.ok())
    return new FinishedWriter<drum::v1::WatchSweepResponse>(ToGrpcStatus(caller.status()));
  StreamQuota::Ticket ticket;
  Status s = AcquireStream(*context, caller->name, &ticket);
  if (s.ok()) s = CheckSweepsAttached();
  if (s.ok() && request->sweep_id().empty()) s = Status::InvalidArgument("sweep_id: required");
  if (!s.ok()) return new FinishedWriter<drum::v1::WatchSweepResponse>(ToGrpcStatus(s));
  // The first poll (on the hub's thread) answers NOT_FOUND for an unknown sweep.
  return sweep_watch_->Watch(request->sweep_id(), std::move(ticket));
}

}  // namespace drum::server
