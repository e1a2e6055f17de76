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
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <system_error>
#include <thread>
#include <vector>

#include "server/api/drum_service_impl.h"
#include "server/api/health_service.h"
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

// SIGTERM and SIGINT drain; SIGHUP reloads the tokens file.
sigset_t DrainSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  return set;
}

// SIGHUP: the tokens file again; a bad file keeps the old table (and says why).
void ReloadTokens(const DaemonConfig& config, Authorizer* auth) {
  if (auth == nullptr || config.tokens.empty()) {
    spdlog::info("SIGHUP received: no --tokens, nothing to reload");
    return;
  }
  const Status s = auth->Reload(config.tokens);
  if (s.ok()) {
    spdlog::info("SIGHUP received: reloaded {}: {} users", config.tokens, auth->users());
  } else {
    spdlog::error("SIGHUP received: kept the previous tokens: {}", s.message());
  }
}

// Linking grpc++_reflection registers its plugin with every ServerBuilder (a
// static initializer), so without --reflection the daemon removes it again.
class WithoutReflection final : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments* /*args*/) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    std::erase_if(*plugins, [](const std::unique_ptr<grpc::ServerBuilderPlugin>& p) {
      return p->name() == "proto_server_reflection";
    });
  }
};

// Checkpoints of runs that will not run again (finished, cancelled or failed
// while the daemon was down, or deleted) are removed; a QUEUED run keeps its own.
void RemoveStaleCheckpoints(storage::RunStore* store, const std::string& dir) {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::filesystem::path& p = entry.path();
    if (p.extension() != ".ckpt" && p.extension() != ".tmp") continue;
    const std::string id =
        p.stem().extension() == ".ckpt" ? p.stem().stem().string() : p.stem().string();
    StatusOr<storage::RunRecord> run = store->GetRun(id);
    if (p.extension() == ".ckpt" && run.ok() && run->state == storage::RunState::kQueued) continue;
    std::error_code rm;
    std::filesystem::remove(p, rm);
    spdlog::info("removed stale checkpoint {}", p.string());
  }
}

// A private directory for the daemon's worker socket (mode 0700: only the
// daemon's user can reach the socket; a worker also needs its attempt's
// secret). Removed, with the socket, when the daemon exits.
class PrivateDir {
 public:
  PrivateDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "drumsimd-XXXXXX").string();
    if (mkdtemp(tmpl.data()) != nullptr) path_ = tmpl;
  }
  ~PrivateDir() {
    std::error_code ec;
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

// This executable (the worker processes are `<it> worker ...`).
std::string SelfExecutable() {
  std::error_code ec;
  std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

// The whole of a PEM file; false if it cannot be read or is empty.
bool ReadPem(const std::string& path, std::string* out) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream text;
  text << in.rdbuf();
  *out = text.str();
  return !out->empty();
}

// OK if drumsimd may write the store `path` (and its -wal, -shm and lock files
// beside it). A store whose owner-write bit is off, or on a read-only mount,
// is FAILED_PRECONDITION "store is read-only" naming the mode or the error: the
// daemon never changes a read-only store's mode and never writes to it.
Status CheckStoreWritable(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) {
    char mode[8];
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777));
    if ((st.st_mode & S_IWUSR) == 0) {
      return Status::FailedPrecondition("store is read-only: " + path + " has mode " + mode +
                                        "; drumsimd writes its store (chmod u+w to serve it)");
    }
    if (::access(path.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
      return Status::FailedPrecondition("store is read-only: " + path + ": " +
                                        std::strerror(errno));
    }
  }
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  const std::string dir_name = dir.empty() ? "." : dir.string();
  if (::access(dir_name.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
    return Status::FailedPrecondition("store is read-only: its directory " + dir_name +
                                      " is not writable (" + std::strerror(errno) +
                                      "); drumsimd needs it for the -wal, -shm and lock files");
  }
  return Status::Ok();
}

// Who may call (docs/security.md): the listener's credentials (TLS, local
// credentials for a unix: socket, else insecure) and the token table. Returns
// the exit code 2 with a message naming the flag if a file is unusable, else 0.
int SetUpCallers(const DaemonConfig& config, std::shared_ptr<grpc::ServerCredentials>* credentials,
                 std::unique_ptr<Authorizer>* auth) {
  if (!config.tokens.empty()) {
    StatusOr<TokenTable> tokens = TokenTable::Load(config.tokens);
    if (!tokens.ok()) {
      spdlog::critical("{}", tokens.status().message());
      return 2;
    }
    spdlog::info("bearer tokens required: {} users from {}", tokens->entries().size(),
                 config.tokens);
    *auth = std::make_unique<Authorizer>(std::move(*tokens));
  }
  if (IsUnixAddress(config.listen)) {
    *credentials = grpc::experimental::LocalServerCredentials(UDS);
  } else if (!config.tls_cert.empty()) {
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    if (!ReadPem(config.tls_key, &pair.private_key)) {
      spdlog::critical("--tls-key {}: cannot read the file", config.tls_key);
      return 2;
    }
    if (!ReadPem(config.tls_cert, &pair.cert_chain)) {
      spdlog::critical("--tls-cert {}: cannot read the file", config.tls_cert);
      return 2;
    }
    grpc::SslServerCredentialsOptions options(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
    if (!config.tls_client_ca.empty()) {
      if (!ReadPem(config.tls_client_ca, &options.pem_root_certs)) {
        spdlog::critical("--tls-client-ca {}: cannot read the file", config.tls_client_ca);
        return 2;
      }
      options.client_certificate_request =
          GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    options.pem_key_cert_pairs.push_back(std::move(pair));
    *credentials = grpc::SslServerCredentials(options);
    spdlog::info("TLS with {}{}", config.tls_cert,
                 config.tls_client_ca.empty()
                     ? ""
                     : ", client certificates required (" + config.tls_client_ca + ")");
  } else {
    *credentials = grpc::InsecureServerCredentials();
  }
  if (config.insecure && !IsLoopbackAddress(config.listen) &&
      (config.tls_cert.empty() || config.tokens.empty())) {
    spdlog::warn(
        "--insecure: listening on {} without {}: anyone who can reach this address can "
        "submit, read and cancel runs (docs/security.md)",
        config.listen,
        config.tls_cert.empty() && config.tokens.empty() ? "TLS or tokens"
        : config.tls_cert.empty() ? "TLS (tokens cross the network in the clear)"
                                  : "tokens");
  }
  return 0;
}

// Threads of the worker server: one per attached worker (the executor's
// concurrency) plus the unauthenticated calls it admits.
constexpr int kWorkerServerThreads = 512 + kMaxUnauthenticatedWorkStreams;

// Copies `from` to `to`, mode 0600 (replacing it).
Status CopyPrivateFile(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  if (!in) return Status::NotFound("cannot read " + from);
  std::stringstream text;
  text << in.rdbuf();
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(to).parent_path(), ec);
  const std::string tmp = to + ".tmp";
  std::filesystem::remove(tmp, ec);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0) return Status::Internal("cannot create " + tmp);
  const std::string bytes = text.str();
  const bool written =
      ::write(fd, bytes.data(), bytes.size()) == static_cast<ssize_t>(bytes.size());
  ::close(fd);
  if (!written || std::rename(tmp.c_str(), to.c_str()) != 0) {
    return Status::Internal("cannot write " + to);
  }
  return Status::Ok();
}

// One log line per run that RequeueInterrupted moved.
void LogRequeueReport(const storage::RequeueReport& report, int max_interruptions) {
  for (const std::string& id : report.requeued) {
    spdlog::info(
        "run {} QUEUED (requeued: the daemon stopped while it ran; it continues from its last "
        "checkpoint, if any, else from the beginning)",
        id);
  }
  for (const std::string& id : report.cancelled) {
    spdlog::info("run {} CANCELLED (its cancel was requested before the daemon stopped)", id);
  }
  for (const std::string& id : report.failed) {
    spdlog::warn("run {} FAILED: the daemon stopped {} times while it ran (--max-interruptions)",
                 id, max_interruptions);
  }
}

}  // namespace

int RunDaemon(const DaemonConfig& config) {
  spdlog::set_default_logger(spdlog::stderr_color_mt("drumsimd"));
  spdlog::set_level(spdlog::level::from_str(config.log_level));
  // UTC with the zone, ISO 8601: 2026-12-18T13:05:09.123Z info ...
  spdlog::set_pattern("%Y-%m-%dT%H:%M:%S.%eZ %^%l%$ %v", spdlog::pattern_time_type::utc);
  // Everything the daemon creates (store, WAL, checkpoints, beds, snapshots,
  // the socket) is its user's only unless made otherwise explicitly.
  ::umask(077);
  // A read-only store is refused before anything touches it (never chmodded).
  if (const Status writable = CheckStoreWritable(config.store); !writable.ok()) {
    spdlog::critical("cannot start: {}", writable.message());
    return 1;
  }
  // One daemon per store, before anything else touches it (storage/store_lock.h).
  StatusOr<std::unique_ptr<storage::StoreLock>> store_lock =
      storage::StoreLock::Acquire(config.store);
  if (!store_lock.ok()) {
    spdlog::critical("cannot start: {}", store_lock.status().message());
    return 1;
  }
  for (const std::string& f : {config.store, config.store + "-wal", config.store + "-shm"}) {
    // Only the group's and others' bits go; the owner's stay as they are.
    struct stat st {};
    if (::stat(f.c_str(), &st) == 0 && (st.st_mode & 077) != 0 &&
        ::chmod(f.c_str(), st.st_mode & 07700) == 0) {
      spdlog::warn("{} was readable by others (mode {:o}); now {:o}", f, st.st_mode & 0777,
                   st.st_mode & 0700);
    }
  }
  std::shared_ptr<grpc::ServerCredentials> credentials;
  UnixPeers unix_peers;              // the uids of a unix socket's peers (no --tokens)
  std::unique_ptr<Authorizer> auth;  // null: no --tokens; outlives the server below
  if (const int code = SetUpCallers(config, &credentials, &auth); code != 0) return code;
  // A unix socket without tokens: each caller is its peer's uid (SO_PEERCRED),
  // so owners apply; the daemon accepts the connections itself to read it.
  const bool callers_by_uid = IsUnixAddress(config.listen) && !auth;
  if (callers_by_uid) auth = std::make_unique<Authorizer>(&unix_peers, ::geteuid());

  // Our grpc.health.v1.Health (server/api/health_service.h) instead of gRPC's
  // default, which would report SERVING before the store has recovered.
  grpc::EnableDefaultHealthCheckService(false);
  StreamQuota stream_quota(config.max_streams_per_client, "--max-streams-per-client");
  HealthService::Options health_options;
  health_options.quota = &stream_quota;
  HealthService health_service({drum::v1::DrumService::service_full_name()}, health_options);
  if (config.reflection) grpc::reflection::InitProtoReflectionServerBuilderPlugin();

  DrumServiceImpl::Options service_options;
  service_options.queue_limit = config.queue_limit;
  service_options.stream_quota = &stream_quota;
  service_options.cost_limits = config.limits.cost;   // engine::CheckSceneCost per request
  service_options.run_files_root = config.snapshots;  // as the executors write them
  DrumServiceImpl service(service_options);
  service.SetAuthorizer(auth.get());
  health_service.SetAuthorizer(auth.get());

  // Engines run in worker processes that reach the daemon on a private unix
  // socket (server/worker/worker_main.h); a crash of one ends only its run.
  WorkerSessions worker_sessions;
  RunExecutor* executor = nullptr;  // set once the executor exists, before any worker starts
  WorkerService worker_service(&worker_sessions, [&executor](const std::string& id) {
    if (executor != nullptr) executor->Cancel(id);
  });
  PrivateDir private_dir;
  const std::string worker_binary = SelfExecutable();
  if (private_dir.path().empty() || worker_binary.empty()) {
    spdlog::critical(
        "cannot prepare the worker processes (a private directory under {}, /proc/self/exe)",
        std::filesystem::temp_directory_path().string());
    return 1;
  }
  const std::string worker_address = "unix:" + private_dir.path() + "/worker.sock";

  grpc::ServerBuilder builder;
  if (!config.reflection) builder.SetOption(std::make_unique<WithoutReflection>());
  // A second daemon on the same port must fail, not silently share the traffic.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // --max-request-bytes: larger messages get RESOURCE_EXHAUSTED before any handler.
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.limits.max_request_bytes));
  int port = 0;
  if (!callers_by_uid) builder.AddListeningPort(config.listen, credentials, &port);
  builder.RegisterService(&service);
  builder.RegisterService(&health_service);
  // Malformed requests: INVALID_ARGUMENT with a message, not gRPC's bare UNIMPLEMENTED.
  builder.experimental().SetInterceptorCreators(RequestInterceptors(
      {drum::v1::DrumService::service_full_name(), grpc::health::v1::Health::service_full_name()}));
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();

  // The worker channel: a server of its own, never the public listener. Local
  // workers reach it on the private unix socket; remote (Slurm) workers on
  // --worker-listen (with the daemon's TLS). Its threads are capped, so calls
  // that never authenticate cannot grow the daemon (server/exec/worker_service.h).
  // Without --worker-listen a Slurm daemon takes a free port on --listen's host
  // and keeps it in <shared>/worker.port, so a restart listens where the jobs
  // still running call back.
  std::string worker_listen = config.worker_listen;
  const std::string worker_port_file = config.shared_dir + "/worker.port";
  if (worker_listen.empty() && config.executor == "slurm") {
    int kept = 0;
    std::ifstream in(worker_port_file);
    if (!(in >> kept) || kept <= 0 || kept > 65535) kept = 0;
    worker_listen = config.listen.substr(0, config.listen.rfind(':')) + ":" + std::to_string(kept);
  }
  grpc::ServerBuilder worker_builder;
  worker_builder.SetOption(std::make_unique<WithoutReflection>());
  worker_builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  worker_builder.SetMaxReceiveMessageSize(static_cast<int>(config.limits.max_request_bytes));
  grpc::ResourceQuota worker_quota("drumsimd-workers");
  worker_quota.SetMaxThreads(kWorkerServerThreads);
  worker_builder.SetResourceQuota(worker_quota);
  worker_builder.AddListeningPort(worker_address, grpc::InsecureServerCredentials());
  int worker_port = 0;
  if (!worker_listen.empty())
    worker_builder.AddListeningPort(worker_listen, credentials, &worker_port);
  worker_builder.RegisterService(&worker_service);
  worker_builder.experimental().SetInterceptorCreators(
      RequestInterceptors({drum::v1::WorkerService::service_full_name()}));
  std::unique_ptr<grpc::Server> worker_server = worker_builder.BuildAndStart();
  if (!worker_server || (!worker_listen.empty() && worker_port == 0)) {
    spdlog::critical("cannot listen for workers on {}",
                     worker_listen.empty() ? worker_address : worker_listen);
    if (server) server->Shutdown();
    return 1;
  }
  if (config.worker_listen.empty() && config.executor == "slurm") {
    std::error_code dir_ec;
    std::filesystem::create_directories(config.shared_dir, dir_ec);
    std::ofstream out(worker_port_file, std::ios::trunc);
    out << worker_port << "\n";
    if (!out) spdlog::warn("cannot write {}", worker_port_file);
  }
  if (!worker_listen.empty()) {
    spdlog::info("workers call back on {}:{}{}", worker_listen.substr(0, worker_listen.rfind(':')),
                 worker_port, config.tls_cert.empty() ? "" : " (TLS)");
  }
  const bool unix_socket = IsUnixAddress(config.listen);
  UnixPeerListener unix_listener;  // stopped before the server goes (drain, or scope exit)
  if (server && callers_by_uid) {
    if (const Status bound = unix_listener.Bind(config.listen.substr(5)); !bound.ok()) {
      spdlog::critical("{}", bound.message());
      server->Shutdown();
      return 1;
    }
    unix_listener.Start(server.get(), &unix_peers);
  }
  if (!server || (port == 0 && !unix_socket)) {
    spdlog::critical("cannot listen on {}", config.listen);
    return 1;
  }
  if (unix_socket) {
    // Created 0600 under the umask; the group (e.g. the lab's) may connect.
    const std::string socket_path = config.listen.substr(5);
    if (::chmod(socket_path.c_str(), 0660) != 0) {
      spdlog::critical("cannot chmod 0660 the socket {}", socket_path);
      server->Shutdown();
      return 1;
    }
    port = 0;  // the port file gets 0: there is no port
  }
  // NOT_SERVING (the service's initial state) until the store has recovered.
  auto set_health = [&health_service](bool serving) { health_service.SetServing(serving); };
  const std::string host = config.listen.substr(0, config.listen.rfind(':'));
  if (!config.port_file.empty()) {
    // Written to a temporary name and renamed, so a reader never sees half a number.
    const std::string tmp = config.port_file + ".tmp";
    std::FILE* f = std::fopen(tmp.c_str(), "w");
    if (f == nullptr || std::fprintf(f, "%d\n", port) < 0 || std::fclose(f) != 0 ||
        std::rename(tmp.c_str(), config.port_file.c_str()) != 0) {
      spdlog::critical("cannot write the port file {}", config.port_file);
      health_service.Shutdown();
      server->Shutdown();
      return 1;
    }
  }
  if (unix_socket) {
    spdlog::info(
        "drumsimd {} listening on {} (mode 0660; NOT_SERVING until the store is recovered)",
        engine::BuildVersion(), config.listen);
  } else {
    spdlog::info("drumsimd {} listening on {}:{} (NOT_SERVING until the store is recovered)",
                 engine::BuildVersion(), host, port);
  }

  if (config.startup_delay_ms > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(config.startup_delay_ms));
  }
  StatusOr<std::unique_ptr<storage::RunStore>> opened = storage::RunStore::Open(config.store);
  if (!opened.ok()) {
    spdlog::critical("cannot open the store {}: {}", config.store, opened.status().ToString());
    health_service.Shutdown();
    server->Shutdown();
    return 1;
  }
  std::unique_ptr<storage::RunStore> store = std::move(*opened);
  // A full disk does not stop the daemon: it serves reads, refuses writes
  // (RESOURCE_EXHAUSTED naming the disk), and recovers and starts the executor
  // once space returns (retried below, in the signal loop).
  StatusOr<storage::RequeueReport> requeued = store->RequeueInterrupted(config.max_interruptions);
  const bool disk_full =
      !requeued.ok() && requeued.status().code() == StatusCode::kResourceExhausted;
  if (!requeued.ok() && !disk_full) {
    spdlog::critical("cannot requeue interrupted runs in {}: {}", config.store,
                     requeued.status().ToString());
    health_service.Shutdown();
    server->Shutdown();
    return 1;
  }
  if (disk_full) {
    spdlog::error(
        "cannot requeue interrupted runs in {}: {}; serving reads only (writes answer "
        "RESOURCE_EXHAUSTED) until space returns, then the runs start",
        config.store, requeued.status().ToString());
  } else {
    LogRequeueReport(*requeued, config.max_interruptions);
  }
  RemoveStaleCheckpoints(store.get(), config.checkpoints);
  // --metrics-listen: the Prometheus page, reading the store at each scrape.
  MetricsServer metrics;
  if (!config.metrics_listen.empty()) {
    storage::RunStore* const metrics_store = store.get();
    Status m = metrics.Start(
        config.metrics_listen, config.tls_cert, config.tls_key,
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
      health_service.Shutdown();
      server->Shutdown();
      return 1;
    }
    spdlog::info("metrics at {}://{}/metrics", config.tls_cert.empty() ? "http" : "https",
                 config.metrics_listen.substr(0, config.metrics_listen.rfind(':')) + ":" +
                     std::to_string(metrics.port()));
  }
  std::error_code ec;
  std::filesystem::create_directories(config.bed_cache, ec);
  if (ec) spdlog::warn("cannot create the bed cache {}: {}", config.bed_cache, ec.message());

  RunHub hub(store.get());
  SweepWatchHub sweep_watch(store.get());
  // Fits and sweep states are made on the coordinator's thread; its first pass
  // re-checks every unfinished sweep (forcings that finished while we were down).
  SweepCoordinator sweeps(store.get(), SweepCoordinator::Options(),
                          [&sweep_watch](const std::string& id) { sweep_watch.Poke(id); });
  WorkerPool::Options pool_options;
  pool_options.workers = config.workers;
  pool_options.threads_per_run = config.threads_per_run;
  // Every run, sweep points included, shares the one bed cache: the points of a
  // sweep with the same filling settle one bed (the engine's cache key excludes
  // Omega and the vibration).
  pool_options.bed_cache_dir = ec ? std::string() : config.bed_cache;
  pool_options.snapshot_root = config.snapshots;
  pool_options.checkpoint_dir = config.checkpoints;
  pool_options.checkpoint_interval = config.checkpoint_interval;
  pool_options.reuse_results = config.reuse_results;
  pool_options.cost_limits = config.limits.cost;  // also refused at CreateRun
  pool_options.name_prefix = HostName() + "/worker";
  pool_options.on_run_changed = [&sweeps](const storage::RunRecord& run) {
    sweeps.NotifyRunChanged(run.sweep_id);
  };
  pool_options.worker_command = worker_binary;
  pool_options.worker_address = worker_address;
  pool_options.sessions = &worker_sessions;
  const bool slurm = config.executor == "slurm";
  if (slurm) pool_options.workers = 0;  // no local executor threads at all
  WorkerPool pool(store.get(), &hub, pool_options);
  std::unique_ptr<SlurmExecutor> slurm_executor;
  if (slurm) {
    // --executor slurm (server/exec/slurm/slurm_executor.h): one batch job per run, whose
    // worker calls back on the advertised address (the main listener).
    SlurmExecutor::Options so;
    so.worker_command = worker_binary;
    so.advertise = config.advertise.empty() ? worker_listen.substr(0, worker_listen.rfind(':')) +
                                                  ":" + std::to_string(worker_port)
                                            : config.advertise;
    // With TLS the jobs verify the daemon with its certificate (as their CA),
    // copied 0600 into the shared directory.
    if (!config.tls_cert.empty()) {
      so.worker_ca_file = config.shared_dir + "/daemon-ca.pem";
      if (Status copied = CopyPrivateFile(config.tls_cert, so.worker_ca_file); !copied.ok()) {
        spdlog::critical("cannot pass the daemon's certificate to the jobs: {}", copied.message());
        worker_server->Shutdown();
        server->Shutdown();
        return 1;
      }
    }
    so.shared_dir = config.shared_dir;
    so.bed_cache_dir = pool_options.bed_cache_dir;
    so.snapshot_root = config.snapshots;
    so.checkpoint_dir = config.checkpoints;
    so.checkpoint_interval = config.checkpoint_interval;
    so.cost_limits = config.limits.cost;
    so.threads_per_run = config.threads_per_run;
    so.partition = config.slurm_partition;
    so.account = config.slurm_account;
    std::istringstream extra(config.slurm_extra_args);
    for (std::string word; extra >> word;) so.extra_args.push_back(word);
    so.time_minutes = config.slurm_time_minutes;
    so.max_concurrent = config.slurm_max_concurrent;
    so.max_interruptions = config.max_interruptions;
    so.poll_interval = config.slurm_poll_interval;
    so.on_run_changed = pool_options.on_run_changed;
    so.sessions = &worker_sessions;
    slurm_executor = std::make_unique<SlurmExecutor>(store.get(), &hub, so);
    executor = slurm_executor.get();
    service.Attach(store.get(), &hub, slurm_executor.get(), &sweeps, &sweep_watch);
    sweeps.Start();
    if (!disk_full) slurm_executor->Start(*requeued);
    spdlog::info("executor slurm: jobs call back on {}, shared directory {}", so.advertise,
                 so.shared_dir);
  } else {
    // Runs a Slurm daemon left pending on this store have no job any more.
    StatusOr<std::vector<storage::RunRecord>> in_slurm = store->ListSlurmRuns();
    for (const storage::RunRecord& r :
         in_slurm.ok() ? *in_slurm : std::vector<storage::RunRecord>()) {
      if (store->EndSlurmJob(r.id, false, "", 0).ok()) {
        spdlog::warn(
            "run {}: forgot its Slurm job {} (executor local; the job is not cancelled here)", r.id,
            r.slurm_job_id);
      }
    }
    executor = &pool;
    service.Attach(store.get(), &hub, &pool, &sweeps, &sweep_watch);
    sweeps.Start();
    if (!disk_full) pool.Start();
  }
  set_health(true);
  spdlog::info(
      "SERVING: store {}, {} {}, queue limit {}, bed cache {}, snapshots {}, "
      "checkpoints {} (every {} s)",
      config.store, slurm ? "executor" : std::to_string(config.workers),
      slurm ? "slurm" : "workers", config.queue_limit, pool_options.bed_cache_dir, config.snapshots,
      config.checkpoints, config.checkpoint_interval);

  const sigset_t signals = DrainSignals();
  int sig = 0;
  bool recovered = !disk_full;
  while (true) {
    const timespec one_second{1, 0};
    sig = sigtimedwait(&signals, nullptr, &one_second);
    if (sig == SIGHUP) {
      ReloadTokens(config, auth.get());
      continue;
    }
    if (sig > 0) break;
    if (recovered) continue;
    StatusOr<storage::RequeueReport> again = store->RequeueInterrupted(config.max_interruptions);
    if (!again.ok()) continue;
    recovered = true;
    spdlog::info("the store's disk has space again: interrupted runs requeued, executor started");
    LogRequeueReport(*again, config.max_interruptions);
    if (slurm_executor) {
      slurm_executor->Start(*again);
    } else {
      pool.Start();
    }
  }
  // The door closes before the sign flips: once StopAccepting returns, the
  // creates in flight have committed and every later one is refused, and no
  // executor takes another run. The attempts running go on until the drain proper.
  service.StopAccepting();
  pool.StopClaiming();
  if (slurm_executor) slurm_executor->StopSubmitting();
  spdlog::info("{} received: draining (NOT_SERVING): new runs refused, no run started from now",
               sig == SIGTERM ? "SIGTERM" : "SIGINT");
  set_health(false);
  if (config.drain_grace_ms > 0) {
    // Load balancers and health watchers see NOT_SERVING (new runs are already
    // refused) while the engines still run; then they checkpoint and stop.
    spdlog::info("draining: NOT_SERVING for {} ms before stopping the engines",
                 config.drain_grace_ms);
    std::this_thread::sleep_for(std::chrono::milliseconds(config.drain_grace_ms));
  }
  hub.Shutdown();
  sweep_watch.Shutdown();
  if (slurm_executor) slurm_executor->Drain();
  pool.Drain();
  sweeps.Stop();
  health_service.Shutdown();  // ends open health watches
  unix_listener.Stop();
  server->Shutdown(std::chrono::system_clock::now() +
                   std::chrono::milliseconds(static_cast<int64_t>(config.drain_timeout * 1000)));
  server->Wait();
  server.reset();
  worker_server->Shutdown(std::chrono::system_clock::now());
  worker_server->Wait();
  worker_server.reset();
  spdlog::info("drained; exiting");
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
