// drumsimd's life as the phases of one Daemon object (Prepare, Listen, Recover,
// StartExecutor, WaitForDrainSignal, Drain), in one file because they share its
// members; the setup pieces they call live in daemon_setup.h.
#include "server/daemon/daemon.h"

#include <fcntl.h>
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <pthread.h>
#include <signal.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "server/api/drum_service_impl.h"
#include "server/api/health_service.h"
#include "server/daemon/daemon_setup.h"
#include "server/exec/run_hub.h"
#include "server/exec/slurm/slurm_executor.h"
#include "server/exec/worker_pool.h"
#include "server/exec/worker_service.h"
#include "server/exec/worker_session.h"
#include "server/guard/auth.h"
#include "server/guard/request_status_interceptor.h"
#include "server/metrics/metrics.h"
#include "server/sweep/sweep_coordinator.h"
#include "server/sweep/sweep_watch_hub.h"
#include "server/worker/worker_main.h"
#include "storage/run_store.h"
#include "storage/store_lock.h"

namespace drum::server {

namespace {

// The daemon's parts and its phases. Members are declared in the order the
// phases make them, so they are destroyed in the reverse order (the executors
// before the hubs and the store, the servers after the listener that feeds
// them); a phase that fails leaves the later members empty.
class Daemon {
 public:
  explicit Daemon(const DaemonConfig& config) : config_(config) {}

  // Each returns 0 to go on, else the process's exit code (RunDaemon's contract).
  // Logging, the umask, the store's lock and mode, who may call.
  int Prepare();
  // The services (NOT_SERVING), the public listener and the worker channel, the
  // port file.
  int Listen();
  // Opens the store, requeues the interrupted runs, removes stale checkpoints,
  // starts --metrics-listen.
  int Recover();
  // The run hub, sweeps and the executor (local pool or Slurm); SERVING.
  int StartExecutor();
  // Waits for SIGTERM or SIGINT and returns it; SIGHUP reloads the tokens, and
  // after a full disk the recovery is retried once a second.
  int WaitForDrainSignal();
  // Refuses new runs, NOT_SERVING, stops the engines (their runs go back to
  // QUEUED with a checkpoint) and the servers.
  void Drain(int sig);

 private:
  void BuildPublicServer();
  int ListenWorkers();
  int CheckPublicListener();
  int WritePortFile();
  int StartMetrics();
  std::function<void(const storage::RunRecord&)> RunChanged();
  WorkerPool::Options PoolOptions();
  int StartSlurm();
  void StartLocal();

  const DaemonConfig& config_;
  std::unique_ptr<storage::StoreLock> store_lock_;
  std::shared_ptr<grpc::ServerCredentials> credentials_;
  UnixPeers unix_peers_;              // the uids of a unix socket's peers (no --tokens)
  std::unique_ptr<Authorizer> auth_;  // null: no --tokens; outlives the servers below
  // A unix socket without tokens: each caller is its peer's uid (SO_PEERCRED),
  // so owners apply; the daemon accepts the connections itself to read it.
  bool callers_by_uid_ = false;
  std::optional<StreamQuota> stream_quota_;
  std::optional<HealthService> health_service_;
  std::optional<DrumServiceImpl> service_;
  WorkerSessions worker_sessions_;
  RunExecutor* executor_ = nullptr;  // set once the executor exists, before any worker starts
  std::optional<WorkerService> worker_service_;
  std::optional<PrivateDir> private_dir_;
  std::string worker_binary_;
  std::string worker_address_;  // the private unix socket of local workers
  int port_ = 0;
  std::unique_ptr<grpc::Server> server_;
  std::string worker_listen_;  // --worker-listen, or the Slurm daemon's kept port
  int worker_port_ = 0;
  std::unique_ptr<grpc::Server> worker_server_;
  bool unix_socket_ = false;
  UnixPeerListener unix_listener_;  // stopped before the server goes (drain, or scope exit)
  std::unique_ptr<storage::RunStore> store_;
  std::optional<storage::RequeueReport> requeued_;  // empty while the disk is full
  std::optional<MetricsServer> metrics_;
  std::string bed_cache_dir_;  // "" if it cannot be created
  std::optional<RunHub> hub_;
  std::optional<SweepWatchHub> sweep_watch_;
  std::optional<SweepCoordinator> sweeps_;
  std::optional<WorkerPool> pool_;  // with --executor slurm it claims nothing
  std::unique_ptr<SlurmExecutor> slurm_executor_;
};

int Daemon::Prepare() {
  spdlog::set_default_logger(spdlog::stderr_color_mt("drumsimd"));
  spdlog::set_level(spdlog::level::from_str(config_.log_level));
  // UTC with the zone, ISO 8601: 2026-12-18T13:05:09.123Z info ...
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %^%l%$ %v", spdlog::pattern_time_type::utc);
  // Everything the daemon creates (store, WAL, checkpoints, beds, snapshots,
  // the socket) is its user's only unless made otherwise explicitly.
  ::umask(077);
  // A read-only store is refused before anything touches it (never chmodded).
  if (const Status writable = CheckStoreWritable(config_.store); !writable.ok()) {
    spdlog::critical("cannot start: {}", writable.message());
    return 1;
  }
  // One daemon per store, before anything else touches it (storage/store_lock.h).
  StatusOr<std::unique_ptr<storage::StoreLock>> store_lock =
      storage::StoreLock::Acquire(config_.store);
  if (!store_lock.ok()) {
    spdlog::critical("cannot start: {}", store_lock.status().message());
    return 1;
  }
  store_lock_ = std::move(*store_lock);
  for (const std::string& f : {config_.store, config_.store + "-wal", config_.store + "-shm"}) {
    // Only the group's and others' bits go; the owner's stay as they are.
    struct stat st {};
    if (::stat(f.c_str(), &st) == 0 && (st.st_mode & 077) != 0 &&
        ::chmod(f.c_str(), st.st_mode & 07700) == 0) {
      spdlog::warn("{} was readable by others (mode {:o}); now {:o}", f, st.st_mode & 0777,
                   st.st_mode & 0700);
    }
  }
  if (const int code = SetUpCallers(config_, &credentials_, &auth_); code != 0) return code;
  callers_by_uid_ = IsUnixAddress(config_.listen) && !auth_;
  if (callers_by_uid_) auth_ = std::make_unique<Authorizer>(&unix_peers_, ::geteuid());
  return 0;
}

int Daemon::Listen() {
  // Our grpc.health.v1.Health (server/api/health_service.h) instead of gRPC's
  // default, which would report SERVING before the store has recovered.
  grpc::EnableDefaultHealthCheckService(false);
  stream_quota_.emplace(config_.max_streams_per_client, "--max-streams-per-client");
  HealthService::Options health_options;
  health_options.quota = &*stream_quota_;
  health_service_.emplace(std::vector<std::string>{drum::v1::DrumService::service_full_name()},
                          health_options);
  if (config_.reflection) grpc::reflection::InitProtoReflectionServerBuilderPlugin();

  DrumServiceImpl::Options service_options;
  service_options.queue_limit = config_.queue_limit;
  service_options.stream_quota = &*stream_quota_;
  service_options.cost_limits = config_.limits.cost;   // engine::CheckSceneCost per request
  service_options.run_files_root = config_.snapshots;  // as the executors write them
  service_.emplace(service_options);
  service_->SetAuthorizer(auth_.get());
  health_service_->SetAuthorizer(auth_.get());

  // Engines run in worker processes that reach the daemon on a private unix
  // socket (server/worker/worker_main.h); a crash of one ends only its run.
  worker_service_.emplace(&worker_sessions_, [this](const std::string& id) {
    if (executor_ != nullptr) executor_->Cancel(id);
  });
  private_dir_.emplace();
  worker_binary_ = SelfExecutable();
  if (private_dir_->path().empty() || worker_binary_.empty()) {
    spdlog::critical(
        "cannot prepare the worker processes (a private directory under {}, /proc/self/exe)",
        std::filesystem::temp_directory_path().string());
    return 1;
  }
  worker_address_ = "unix:" + private_dir_->path() + "/worker.sock";
  BuildPublicServer();
  if (const int code = ListenWorkers(); code != 0) return code;
  if (const int code = CheckPublicListener(); code != 0) return code;
  return WritePortFile();
}

// The public listener; whether it listens is checked after the worker channel
// is up (CheckPublicListener).
void Daemon::BuildPublicServer() {
  grpc::ServerBuilder builder;
  if (!config_.reflection) builder.SetOption(std::make_unique<WithoutReflection>());
  // A second daemon on the same port must fail, not silently share the traffic.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // --max-request-bytes: larger messages get RESOURCE_EXHAUSTED before any handler.
  builder.SetMaxReceiveMessageSize(static_cast<int>(config_.limits.max_request_bytes));
  if (!callers_by_uid_) builder.AddListeningPort(config_.listen, credentials_, &port_);
  builder.RegisterService(&*service_);
  builder.RegisterService(&*health_service_);
  // Malformed requests: INVALID_ARGUMENT with a message, not gRPC's bare UNIMPLEMENTED.
  builder.experimental().SetInterceptorCreators(RequestInterceptors(
      {drum::v1::DrumService::service_full_name(), grpc::health::v1::Health::service_full_name()}));
  server_ = builder.BuildAndStart();
}

// A unix socket's own listener (callers by uid) and its mode, or the TCP port.
int Daemon::CheckPublicListener() {
  unix_socket_ = IsUnixAddress(config_.listen);
  if (server_ && callers_by_uid_) {
    if (const Status bound = unix_listener_.Bind(config_.listen.substr(5)); !bound.ok()) {
      spdlog::critical("{}", bound.message());
      server_->Shutdown();
      return 1;
    }
    unix_listener_.Start(server_.get(), &unix_peers_);
  }
  if (!server_ || (port_ == 0 && !unix_socket_)) {
    spdlog::critical("cannot listen on {}", config_.listen);
    return 1;
  }
  if (unix_socket_) {
    // Created 0600 under the umask; the group (e.g. the lab's) may connect.
    const std::string socket_path = config_.listen.substr(5);
    if (::chmod(socket_path.c_str(), 0660) != 0) {
      spdlog::critical("cannot chmod 0660 the socket {}", socket_path);
      server_->Shutdown();
      return 1;
    }
    port_ = 0;  // the port file gets 0: there is no port
  }
  return 0;
}

// The worker channel: a server of its own, never the public listener. Local
// workers reach it on the private unix socket; remote (Slurm) workers on
// --worker-listen (with the daemon's TLS). A callback service: calls that
// never authenticate hold no thread and are capped (server/exec/worker_service.h).
// Without --worker-listen a Slurm daemon takes a free port on --listen's host
// and keeps it in <shared>/worker.port, so a restart listens where the jobs
// still running call back.
int Daemon::ListenWorkers() {
  worker_listen_ = config_.worker_listen;
  const std::string worker_port_file = config_.shared_dir + "/worker.port";
  if (worker_listen_.empty() && config_.executor == "slurm") {
    int kept = 0;
    std::ifstream in(worker_port_file);
    if (!(in >> kept) || kept <= 0 || kept > 65535) kept = 0;
    worker_listen_ =
        config_.listen.substr(0, config_.listen.rfind(':')) + ":" + std::to_string(kept);
  }
  grpc::ServerBuilder worker_builder;
  worker_builder.SetOption(std::make_unique<WithoutReflection>());
  worker_builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // A worker process makes one Work call at a time on its own connection; the
  // limit bounds the streams gRPC's transport takes in on one connection ahead
  // of the service, which refuses strangers only once it sees their calls.
  worker_builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, 8);
  worker_builder.SetMaxReceiveMessageSize(static_cast<int>(config_.limits.max_request_bytes));
  worker_builder.AddListeningPort(worker_address_, grpc::InsecureServerCredentials());
  if (!worker_listen_.empty())
    worker_builder.AddListeningPort(worker_listen_, credentials_, &worker_port_);
  worker_builder.RegisterService(&*worker_service_);
  worker_builder.experimental().SetInterceptorCreators(
      RequestInterceptors({drum::v1::WorkerService::service_full_name()}));
  worker_server_ = worker_builder.BuildAndStart();
  if (!worker_server_ || (!worker_listen_.empty() && worker_port_ == 0)) {
    spdlog::critical("cannot listen for workers on {}",
                     worker_listen_.empty() ? worker_address_ : worker_listen_);
    if (server_) server_->Shutdown();
    return 1;
  }
  if (config_.worker_listen.empty() && config_.executor == "slurm") {
    std::error_code dir_ec;
    std::filesystem::create_directories(config_.shared_dir, dir_ec);
    std::ofstream out(worker_port_file, std::ios::trunc);
    out << worker_port_ << "\n";
    if (!out) spdlog::warn("cannot write {}", worker_port_file);
  }
  if (!worker_listen_.empty()) {
    spdlog::info("workers call back on {}:{}{}",
                 worker_listen_.substr(0, worker_listen_.rfind(':')), worker_port_,
                 config_.tls_cert.empty() ? "" : " (TLS)");
  }
  return 0;
}

// --port-file, and the line saying where the daemon listens (NOT_SERVING, the
// health service's initial state, until the store has recovered).
int Daemon::WritePortFile() {
  const std::string host = config_.listen.substr(0, config_.listen.rfind(':'));
  if (!config_.port_file.empty()) {
    // Written to a temporary name and renamed, so a reader never sees half a number.
    const std::string tmp = config_.port_file + ".tmp";
    std::FILE* f = std::fopen(tmp.c_str(), "w");
    if (f == nullptr || std::fprintf(f, "%d\n", port_) < 0 || std::fclose(f) != 0 ||
        std::rename(tmp.c_str(), config_.port_file.c_str()) != 0) {
      spdlog::critical("cannot write the port file {}", config_.port_file);
      health_service_->Shutdown();
      server_->Shutdown();
      return 1;
    }
  }
  if (unix_socket_) {
    spdlog::info(
        "drumsimd {} listening on {} (mode 0660; NOT_SERVING until the store is recovered)",
        engine::BuildVersion(), config_.listen);
  } else {
    spdlog::info("drumsimd {} listening on {}:{} (NOT_SERVING until the store is recovered)",
                 engine::BuildVersion(), host, port_);
  }
  return 0;
}

int Daemon::Recover() {
  if (config_.startup_delay_ms > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(config_.startup_delay_ms));
  }
  StatusOr<std::unique_ptr<storage::RunStore>> opened = storage::RunStore::Open(config_.store);
  if (!opened.ok()) {
    spdlog::critical("cannot open the store {}: {}", config_.store, opened.status().ToString());
    health_service_->Shutdown();
    server_->Shutdown();
    return 1;
  }
  store_ = std::move(*opened);
  // A full disk does not stop the daemon: it serves reads, refuses writes
  // (RESOURCE_EXHAUSTED naming the disk), and recovers and starts the executor
  // once space returns (retried in WaitForDrainSignal).
  StatusOr<storage::RequeueReport> requeued = store_->RequeueInterrupted(config_.max_interruptions);
  const bool disk_full =
      !requeued.ok() && requeued.status().code() == StatusCode::kResourceExhausted;
  if (!requeued.ok() && !disk_full) {
    spdlog::critical("cannot requeue interrupted runs in {}: {}", config_.store,
                     requeued.status().ToString());
    health_service_->Shutdown();
    server_->Shutdown();
    return 1;
  }
  if (disk_full) {
    spdlog::error(
        "cannot requeue interrupted runs in {}: {}; serving reads only (writes answer "
        "RESOURCE_EXHAUSTED) until space returns, then the runs start",
        config_.store, requeued.status().ToString());
  } else {
    requeued_ = std::move(*requeued);
    LogRequeueReport(*requeued_, config_.max_interruptions);
  }
  RemoveStaleCheckpoints(store_.get(), config_.checkpoints);
  if (const int code = StartMetrics(); code != 0) return code;
  std::error_code ec;
  std::filesystem::create_directories(config_.bed_cache, ec);
  if (ec) spdlog::warn("cannot create the bed cache {}: {}", config_.bed_cache, ec.message());
  // Every run, sweep points included, shares the one bed cache: the points of a
  // sweep with the same filling settle one bed (the engine's cache key excludes
  // Omega and the vibration).
  bed_cache_dir_ = ec ? std::string() : config_.bed_cache;
  return 0;
}

// --metrics-listen: the Prometheus page, reading the store at each scrape.
int Daemon::StartMetrics() {
  metrics_.emplace();
  if (config_.metrics_listen.empty()) return 0;
  storage::RunStore* const metrics_store = store_.get();
  const DaemonConfig& config = config_;
  Status m = metrics_->Start(
      config_.metrics_listen, config_.tls_cert, config_.tls_key,
      [metrics_store, &config]() -> StatusOr<StoreGauges> {
        StatusOr<std::map<storage::RunState, int64_t>> counts = metrics_store->CountRunsByState();
        if (!counts.ok()) return counts.status();
        StoreGauges g;
        for (storage::RunState st : {storage::RunState::kQueued, storage::RunState::kRunning,
                                     storage::RunState::kSucceeded, storage::RunState::kFailed,
                                     storage::RunState::kCancelled}) {
          std::string name = storage::RunStateName(st);
          std::transform(name.begin(), name.end(), name.begin(), ::tolower);
          g.runs_by_state[name] = counts->count(st) ? counts->at(st) : 0;
        }
        g.executor = config.executor;
        for (const char* suffix : {"", "-wal", "-shm"}) {
          std::error_code size_ec;
          const auto size = std::filesystem::file_size(config.store + suffix, size_ec);
          if (!size_ec) g.store_bytes += static_cast<int64_t>(size);
        }
        return g;
      });
  if (!m.ok()) {
    spdlog::critical("--metrics-listen: {}", m.message());
    health_service_->Shutdown();
    server_->Shutdown();
    return 1;
  }
  spdlog::info("metrics at {}://{}/metrics", config_.tls_cert.empty() ? "http" : "https",
               config_.metrics_listen.substr(0, config_.metrics_listen.rfind(':')) + ":" +
                   std::to_string(metrics_->port()));
  return 0;
}

// What both executors call when a run changes state: the sweep coordinator
// looks at the run's sweep.
std::function<void(const storage::RunRecord&)> Daemon::RunChanged() {
  SweepCoordinator* const sweeps = &*sweeps_;
  return [sweeps](const storage::RunRecord& run) { sweeps->NotifyRunChanged(run.sweep_id); };
}

WorkerPool::Options Daemon::PoolOptions() {
  WorkerPool::Options o;
  o.workers = config_.workers;
  o.threads_per_run = config_.threads_per_run;
  o.bed_cache_dir = bed_cache_dir_;
  o.snapshot_root = config_.snapshots;
  o.checkpoint_dir = config_.checkpoints;
  o.checkpoint_interval = config_.checkpoint_interval;
  o.reuse_results = config_.reuse_results;
  o.cost_limits = config_.limits.cost;  // also refused at CreateRun
  o.name_prefix = HostName() + "/worker";
  o.on_run_changed = RunChanged();
  o.worker_command = worker_binary_;
  o.worker_address = worker_address_;
  o.sessions = &worker_sessions_;
  if (config_.executor == "slurm") o.workers = 0;  // no local executor threads at all
  return o;
}

int Daemon::StartExecutor() {
  hub_.emplace(store_.get());
  sweep_watch_.emplace(store_.get());
  // Fits and sweep states are made on the coordinator's thread; its first pass
  // re-checks every unfinished sweep (forcings that finished while we were down).
  SweepWatchHub* const sweep_watch = &*sweep_watch_;
  sweeps_.emplace(store_.get(), SweepCoordinator::Options(),
                  [sweep_watch](const std::string& id) { sweep_watch->Poke(id); });
  pool_.emplace(store_.get(), &*hub_, PoolOptions());
  const bool slurm = config_.executor == "slurm";
  if (slurm) {
    if (const int code = StartSlurm(); code != 0) return code;
  } else {
    StartLocal();
  }
  health_service_->SetServing(true);
  spdlog::info(
      "SERVING: store {}, {} {}, queue limit {}, bed cache {}, snapshots {}, "
      "checkpoints {} (every {} s)",
      config_.store, slurm ? "executor" : std::to_string(config_.workers),
      slurm ? "slurm" : "workers", config_.queue_limit, bed_cache_dir_, config_.snapshots,
      config_.checkpoints, config_.checkpoint_interval);
  return 0;
}

// --executor slurm (server/exec/slurm/slurm_executor.h): one batch job per run, whose
// worker calls back on the advertised address (the main listener).
int Daemon::StartSlurm() {
  SlurmExecutor::Options so;
  so.worker_command = worker_binary_;
  so.advertise = config_.advertise.empty() ? worker_listen_.substr(0, worker_listen_.rfind(':')) +
                                                 ":" + std::to_string(worker_port_)
                                           : config_.advertise;
  // With TLS the jobs verify the daemon with its certificate (as their CA),
  // copied 0600 into the shared directory.
  if (!config_.tls_cert.empty()) {
    so.worker_ca_file = config_.shared_dir + "/daemon-ca.pem";
    if (Status copied = CopyPrivateFile(config_.tls_cert, so.worker_ca_file); !copied.ok()) {
      spdlog::critical("cannot pass the daemon's certificate to the jobs: {}", copied.message());
      worker_server_->Shutdown();
      server_->Shutdown();
      return 1;
    }
  }
  so.shared_dir = config_.shared_dir;
  so.bed_cache_dir = bed_cache_dir_;
  so.snapshot_root = config_.snapshots;
  so.checkpoint_dir = config_.checkpoints;
  so.checkpoint_interval = config_.checkpoint_interval;
  so.cost_limits = config_.limits.cost;
  so.threads_per_run = config_.threads_per_run;
  so.partition = config_.slurm_partition;
  so.account = config_.slurm_account;
  std::istringstream extra(config_.slurm_extra_args);
  for (std::string word; extra >> word;) so.extra_args.push_back(word);
  so.time_minutes = config_.slurm_time_minutes;
  so.max_concurrent = config_.slurm_max_concurrent;
  so.max_interruptions = config_.max_interruptions;
  so.poll_interval = config_.slurm_poll_interval;
  so.on_run_changed = RunChanged();
  so.sessions = &worker_sessions_;
  slurm_executor_ = std::make_unique<SlurmExecutor>(store_.get(), &*hub_, so);
  executor_ = slurm_executor_.get();
  service_->Attach(store_.get(), &*hub_, slurm_executor_.get(), &*sweeps_, &*sweep_watch_);
  sweeps_->Start();
  if (requeued_) slurm_executor_->Start(*requeued_);
  spdlog::info("executor slurm: jobs call back on {}, shared directory {}", so.advertise,
               so.shared_dir);
  return 0;
}

void Daemon::StartLocal() {
  // Runs a Slurm daemon left pending on this store have no job any more.
  StatusOr<std::vector<storage::RunRecord>> in_slurm = store_->ListSlurmRuns();
  for (const storage::RunRecord& r :
       in_slurm.ok() ? *in_slurm : std::vector<storage::RunRecord>()) {
    if (store_->EndSlurmJob(r.id, false, "", 0).ok()) {
      spdlog::warn(
          "run {}: forgot its Slurm job {} (executor local; the job is not cancelled here)", r.id,
          r.slurm_job_id);
    }
  }
  executor_ = &*pool_;
  service_->Attach(store_.get(), &*hub_, &*pool_, &*sweeps_, &*sweep_watch_);
  sweeps_->Start();
  if (requeued_) pool_->Start();
}

int Daemon::WaitForDrainSignal() {
  const sigset_t signals = DrainSignals();
  bool recovered = requeued_.has_value();
  while (true) {
    const timespec one_second{1, 0};
    const int sig = sigtimedwait(&signals, nullptr, &one_second);
    if (sig == SIGHUP) {
      ReloadTokens(config_, auth_.get());
      continue;
    }
    if (sig > 0) return sig;
    if (recovered) continue;
    StatusOr<storage::RequeueReport> again = store_->RequeueInterrupted(config_.max_interruptions);
    if (!again.ok()) continue;
    recovered = true;
    spdlog::info("the store's disk has space again: interrupted runs requeued, executor started");
    LogRequeueReport(*again, config_.max_interruptions);
    if (slurm_executor_) {
      slurm_executor_->Start(*again);
    } else {
      pool_->Start();
    }
  }
}

void Daemon::Drain(int sig) {
  // The door closes before the sign flips: once StopAccepting returns, the
  // creates in flight have committed and every later one is refused, and no
  // executor takes another run. The attempts running go on until the drain proper.
  service_->StopAccepting();
  pool_->StopClaiming();
  if (slurm_executor_) slurm_executor_->StopSubmitting();
  spdlog::info("{} received: draining (NOT_SERVING): new runs refused, no run started from now",
               sig == SIGTERM ? "SIGTERM" : "SIGINT");
  health_service_->SetServing(false);
  if (config_.drain_grace_ms > 0) {
    // Load balancers and health watchers see NOT_SERVING (new runs are already
    // refused) while the engines still run; then they checkpoint and stop.
    spdlog::info("draining: NOT_SERVING for {} ms before stopping the engines",
                 config_.drain_grace_ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(config_.drain_grace_ms));
  }
  hub_->Shutdown();
  sweep_watch_->Shutdown();
  if (slurm_executor_) slurm_executor_->Drain();
  pool_->Drain();
  sweeps_->Stop();
  health_service_->Shutdown();  // ends open health watches
  unix_listener_.Stop();
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::milliseconds(static_cast<int64_t>(config_.drain_timeout * 1000)));
  server_->Wait();
  server_.reset();
  worker_server_->Shutdown(std::chrono::system_clock::now());
  worker_server_->Wait();
  worker_server_.reset();
  spdlog::info("drained; exiting");
}

}  // namespace

int RunDaemon(const DaemonConfig& config) {
  Daemon daemon(config);
  for (int (Daemon::*phase)() :
       {&Daemon::Prepare, &Daemon::Listen, &Daemon::Recover, &Daemon::StartExecutor}) {
    if (const int code = (daemon.*phase)(); code != 0) return code;
  }
  daemon.Drain(daemon.WaitForDrainSignal());
  return 0;
}

int DaemonMain(int argc, char** argv) {
  // `drumsimd worker ...`: one engine process for the daemon's executor.
  if (argc > 1 && std::string(argv[1]) == "worker") {
    return WorkerMain(std::vector<std::string>(argv + 2, argv + argc));
  }
  // Block the drain signals before any thread exists, so every thread inherits
  // the mask and RunDaemon's sigwait receives them.
  const sigset_t signals = DrainSignals();
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  DaemonArgs args = ParseDaemonArgs(std::vector<std::string>(argv, argv + argc));
  if (args.exit_now) {
    std::fputs(args.message.c_str(), args.exit_code == 0 ? stdout : stderr);
    return args.exit_code;
  }
  if (!args.warning.empty()) std::fprintf(stderr, "drumsimd: warning: %s\n", args.warning.c_str());
  if (args.print_config) {
    std::fputs(args.config_toml.c_str(), stdout);
    return 0;
  }
  return RunDaemon(args.config);
}

}  // namespace drum::server
