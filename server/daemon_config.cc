// Over 600 lines: drumsimd's settings in one place: the flags, the TOML config (CLI11)
// and the deprecated JSON reader, validation and the printed config share the
// one option table, so a key is added in one file.
#include "server/daemon_config.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "base/nearest_name.h"
#include "engine/run_driver.h"

namespace drum::server {

namespace {

const char* const kLogLevels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};

Status KeyError(const std::string& key, const char* expected, const nlohmann::json& v) {
  return Status::InvalidArgument("config key \"" + key + "\": expected " + expected + ", got " +
                                 v.dump());
}

// The listen flags that decide who may call (docs/security.md).
Status ValidateSecurity(const DaemonConfig& c) {
  const bool unix_socket = IsUnixAddress(c.listen);
  if (unix_socket && c.listen.size() == 5) {
    return Status::InvalidArgument(
        "listen: \"unix:\" needs a socket path, e.g. unix:/run/drumsim/drumsimd.sock");
  }
  if (c.tls_cert.empty() != c.tls_key.empty()) {
    return Status::InvalidArgument(
        "tls_cert / tls_key: give both (--tls-cert FILE --tls-key FILE) or neither");
  }
  const bool tls = !c.tls_cert.empty();
  if (!c.tls_client_ca.empty() && !tls) {
    return Status::InvalidArgument(
        "tls_client_ca: needs --tls-cert and --tls-key (mutual TLS is TLS)");
  }
  if (tls && unix_socket) {
    return Status::InvalidArgument("tls_cert: TLS is for TCP listeners; listen " + c.listen +
                                   " is a unix socket, which uses local credentials (its file mode "
                                   "0660 decides who connects)");
  }
  if (!c.tokens.empty() && !tls && !unix_socket) {
    return Status::InvalidArgument(
        "tokens: gRPC sends bearer tokens only over TLS or a unix socket; listen " + c.listen +
        " is plain TCP: add --tls-cert/--tls-key or listen on unix:PATH");
  }
  if (!IsLoopbackAddress(c.listen) && !(tls && !c.tokens.empty()) && !c.insecure) {
    return Status::InvalidArgument(
        "listen " + c.listen +
        ": not a loopback address (127.0.0.0/8, ::1, localhost, unix:); "
        "anyone on the network could call it: serving beyond this host needs both TLS "
        "(--tls-cert, --tls-key) and --tokens, or --insecure to accept that risk");
  }
  return Status::Ok();
}

}  // namespace

bool IsUnixAddress(const std::string& listen) { return listen.rfind("unix:", 0) == 0; }

bool IsLoopbackAddress(const std::string& listen) {
  if (IsUnixAddress(listen)) return true;
  std::string host = listen;
  for (const char* scheme : {"ipv4:", "ipv6:", "dns:"}) {
    if (host.rfind(scheme, 0) == 0) host = host.substr(std::strlen(scheme));
  }
  const size_t colon = host.rfind(':');
  if (host.empty() || host.front() != '[') {
    if (colon != std::string::npos) host = host.substr(0, colon);
  } else {
    const size_t close = host.find(']');
    if (close == std::string::npos) return false;
    host = host.substr(1, close - 1);
  }
  if (host == "localhost" || host == "::1") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  return false;
}

std::string DefaultStorePath() {
  std::filesystem::path base;
  const char* xdg = std::getenv("XDG_DATA_HOME");
  if (xdg != nullptr && *xdg != '\0') {
    base = xdg;
  } else {
    const char* home = std::getenv("HOME");
    base =
        std::filesystem::path(home != nullptr && *home != '\0' ? home : ".") / ".local" / "share";
  }
  return (base / "drumsim" / "drumsim.db").string();
}

void ResolveDefaults(DaemonConfig* c) {
  if (c->store.empty()) c->store = DefaultStorePath();
  if (c->workers == 0) {  // one per core, or per threads-per-run cores
    const unsigned n = std::thread::hardware_concurrency();
    c->workers = std::max(1, (n == 0 ? 1 : static_cast<int>(n)) / std::max(1, c->threads_per_run));
  }
  // With Slurm the jobs read and write beds, checkpoints and snapshots, so by
  // default they live in the shared directory.
  const std::filesystem::path base = c->executor == "slurm" && !c->shared_dir.empty()
                                         ? std::filesystem::path(c->shared_dir)
                                         : std::filesystem::path(c->store).parent_path();
  if (c->bed_cache.empty()) c->bed_cache = (base / "beds").string();
  if (c->snapshots.empty()) c->snapshots = (base / "snapshots").string();
  if (c->checkpoints.empty()) c->checkpoints = (base / "checkpoints").string();
}

Status ApplyConfigJson(const nlohmann::json& j, DaemonConfig* c) {
  if (!j.is_object()) return Status::InvalidArgument("config: expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const nlohmann::json& v = it.value();
    auto string_key = [&](std::string* out) {
      if (!v.is_string()) return KeyError(k, "a string", v);
      *out = v.get<std::string>();
      return Status::Ok();
    };
    if (k == "listen") {
      DRUM_RETURN_IF_ERROR(string_key(&c->listen));
    } else if (k == "store") {
      DRUM_RETURN_IF_ERROR(string_key(&c->store));
    } else if (k == "bed_cache") {
      DRUM_RETURN_IF_ERROR(string_key(&c->bed_cache));
    } else if (k == "snapshots") {
      DRUM_RETURN_IF_ERROR(string_key(&c->snapshots));
    } else if (k == "checkpoints") {
      DRUM_RETURN_IF_ERROR(string_key(&c->checkpoints));
    } else if (k == "checkpoint_interval") {
      if (!v.is_number()) return KeyError(k, "a number of seconds", v);
      c->checkpoint_interval = v.get<double>();
    } else if (k == "max_interruptions") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->max_interruptions = v.get<int>();
    } else if (k == "port_file") {
      DRUM_RETURN_IF_ERROR(string_key(&c->port_file));
    } else if (k == "log_level") {
      DRUM_RETURN_IF_ERROR(string_key(&c->log_level));
    } else if (k == "workers") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->workers = v.get<int>();
    } else if (k == "threads_per_run") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->threads_per_run = v.get<int>();
    } else if (k == "queue_limit") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->queue_limit = v.get<int64_t>();
    } else if (k == "startup_delay_ms") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->startup_delay_ms = v.get<int64_t>();
    } else if (k == "drain_grace_ms") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->drain_grace_ms = v.get<int64_t>();
    } else if (k == "max_streams_per_client") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->max_streams_per_client = v.get<int64_t>();
    } else if (k == "drain_timeout") {
      if (!v.is_number()) return KeyError(k, "a number of seconds", v);
      c->drain_timeout = v.get<double>();
    } else if (k == "reuse_results") {
      if (!v.is_boolean()) return KeyError(k, "true or false", v);
      c->reuse_results = v.get<bool>();
    } else if (k == "tls_cert") {
      DRUM_RETURN_IF_ERROR(string_key(&c->tls_cert));
    } else if (k == "tls_key") {
      DRUM_RETURN_IF_ERROR(string_key(&c->tls_key));
    } else if (k == "tls_client_ca") {
      DRUM_RETURN_IF_ERROR(string_key(&c->tls_client_ca));
    } else if (k == "tokens") {
      DRUM_RETURN_IF_ERROR(string_key(&c->tokens));
    } else if (k == "insecure") {
      if (!v.is_boolean()) return KeyError(k, "true or false", v);
      c->insecure = v.get<bool>();
    } else if (k == "reflection") {
      if (!v.is_boolean()) return KeyError(k, "true or false", v);
      c->reflection = v.get<bool>();
    } else if (k == "executor") {
      DRUM_RETURN_IF_ERROR(string_key(&c->executor));
    } else if (k == "advertise") {
      DRUM_RETURN_IF_ERROR(string_key(&c->advertise));
    } else if (k == "worker_listen") {
      DRUM_RETURN_IF_ERROR(string_key(&c->worker_listen));
    } else if (k == "shared_dir") {
      DRUM_RETURN_IF_ERROR(string_key(&c->shared_dir));
    } else if (k == "slurm_partition") {
      DRUM_RETURN_IF_ERROR(string_key(&c->slurm_partition));
    } else if (k == "slurm_account") {
      DRUM_RETURN_IF_ERROR(string_key(&c->slurm_account));
    } else if (k == "slurm_extra_args") {
      DRUM_RETURN_IF_ERROR(string_key(&c->slurm_extra_args));
    } else if (k == "slurm_max_concurrent") {
      if (!v.is_number_integer()) return KeyError(k, "an integer", v);
      c->slurm_max_concurrent = v.get<int>();
    } else if (k == "slurm_time") {
      if (!v.is_number_integer()) return KeyError(k, "an integer number of minutes", v);
      c->slurm_time_minutes = v.get<int64_t>();
    } else if (k == "slurm_poll_interval") {
      if (!v.is_number()) return KeyError(k, "a number of seconds", v);
      c->slurm_poll_interval = v.get<double>();
    } else if (Status limit; ApplyLimitConfigKey(k, v, &c->limits, &limit)) {
      DRUM_RETURN_IF_ERROR(limit);  // max_* keys: server/daemon_limits.h
    } else {
      return Status::InvalidArgument("config key \"" + k + "\": unknown");
    }
  }
  return Status::Ok();
}

namespace {

// The settings other than the limits (server/daemon_limits.h adds those).
nlohmann::json ConfigToJsonWithoutLimits(const DaemonConfig& c) {
  return {{"listen", c.listen},
          {"store", c.store},
          {"workers", c.workers},
          {"threads_per_run", c.threads_per_run},
          {"queue_limit", c.queue_limit},
          {"bed_cache", c.bed_cache},
          {"snapshots", c.snapshots},
          {"checkpoints", c.checkpoints},
          {"checkpoint_interval", c.checkpoint_interval},
          {"max_interruptions", c.max_interruptions},
          {"reuse_results", c.reuse_results},
          {"reflection", c.reflection},
          {"log_level", c.log_level},
          {"drain_timeout", c.drain_timeout},
          {"startup_delay_ms", c.startup_delay_ms},
          {"drain_grace_ms", c.drain_grace_ms},
          {"max_streams_per_client", c.max_streams_per_client},
          {"port_file", c.port_file},
          {"tls_cert", c.tls_cert},
          {"tls_key", c.tls_key},
          {"tls_client_ca", c.tls_client_ca},
          {"tokens", c.tokens},
          {"insecure", c.insecure},
          {"executor", c.executor},
          {"advertise", c.advertise},
          {"worker_listen", c.worker_listen},
          {"shared_dir", c.shared_dir},
          {"slurm_partition", c.slurm_partition},
          {"slurm_account", c.slurm_account},
          {"slurm_max_concurrent", c.slurm_max_concurrent},
          {"slurm_extra_args", c.slurm_extra_args},
          {"slurm_time", c.slurm_time_minutes},
          {"slurm_poll_interval", c.slurm_poll_interval}};
}

}  // namespace

nlohmann::json ConfigToJson(const DaemonConfig& c) {
  nlohmann::json j = ConfigToJsonWithoutLimits(c);
  AddLimitsToJson(c.limits, &j);
  return j;
}

Status ValidateConfig(const DaemonConfig& c) {
  if (c.listen.empty()) return Status::InvalidArgument("listen: must not be empty");
  if (c.workers < 0) return Status::InvalidArgument("workers: must be >= 0 (0 = one per core)");
  if (c.threads_per_run < 1 || c.threads_per_run > 256) {
    return Status::InvalidArgument("threads-per-run: value " + std::to_string(c.threads_per_run) +
                                   " is out of range; allowed [1, 256]");
  }
  if (c.executor == "local" && c.threads_per_run > 1 && c.workers > 0) {
    const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    if (c.workers * c.threads_per_run > cores) {
      return Status::InvalidArgument("workers x threads-per-run = " + std::to_string(c.workers) +
                                     " x " + std::to_string(c.threads_per_run) + " = " +
                                     std::to_string(c.workers * c.threads_per_run) +
                                     " exceeds this machine's " + std::to_string(cores) +
                                     " cores; allowed at most " + std::to_string(cores) +
                                     " (--workers 0 picks cores / threads-per-run)");
    }
  }
  if (c.queue_limit < 0) return Status::InvalidArgument("queue_limit: must be >= 0 (0 = no limit)");
  if (!(c.drain_timeout >= 0)) return Status::InvalidArgument("drain_timeout: must be >= 0");
  if (c.startup_delay_ms < 0) return Status::InvalidArgument("startup_delay_ms: must be >= 0");
  if (c.drain_grace_ms < 0) {
    return Status::InvalidArgument("drain_grace_ms: " + std::to_string(c.drain_grace_ms) +
                                   " is out of range; allowed >= 0");
  }
  if (c.max_streams_per_client < 0 || c.max_streams_per_client > 100000) {
    return Status::InvalidArgument(
        "max_streams_per_client: " + std::to_string(c.max_streams_per_client) +
        " is out of range; allowed [0, 100000] (0 = no limit)");
  }
  if (!(c.checkpoint_interval >= 0)) {
    return Status::InvalidArgument(
        "checkpoint_interval: " + std::to_string(c.checkpoint_interval) +
        " s is out of range; allowed >= 0 (0 = checkpoint only at a drain)");
  }
  if (c.max_interruptions < 0) {
    return Status::InvalidArgument("max_interruptions: " + std::to_string(c.max_interruptions) +
                                   " is out of range; allowed >= 0 (0 = no limit)");
  }
  if (c.executor != "local" && c.executor != "slurm") {
    return Status::InvalidArgument("executor: \"" + c.executor.substr(0, 200) +
                                   "\" is not one of local, slurm");
  }
  if (c.executor == "slurm") {
    if (c.shared_dir.empty()) {
      return Status::InvalidArgument(
          "shared_dir: required with executor slurm (--shared-dir DIR: a directory the compute "
          "nodes "
          "see at the same path, for beds, checkpoints and the jobs' secrets)");
    }
    if (c.advertise.empty() && !IsLoopbackAddress(c.listen)) {
      return Status::InvalidArgument(
          "advertise: required with executor slurm when listen (" + c.listen +
          ") is not a loopback address (--advertise HOST:PORT: the address "
          "the jobs call back on)");
    }
    // The jobs' calls carry their secrets and samples: in the clear only on
    // this host, or when asked for.
    const std::string callback = !c.advertise.empty() ? c.advertise : c.worker_listen;
    if (c.tls_cert.empty() && !c.insecure && !callback.empty() && !IsLoopbackAddress(callback)) {
      return Status::InvalidArgument(
          "advertise: " + callback.substr(0, 200) +
          " is not a loopback address and the daemon has no TLS (--tls-cert, --tls-key): the "
          "jobs would send their secrets and samples in the clear; add TLS or --insecure");
    }
  }
  if (!c.worker_listen.empty() &&
      (IsUnixAddress(c.worker_listen) || c.worker_listen.rfind(':') == std::string::npos)) {
    return Status::InvalidArgument("worker_listen: \"" + c.worker_listen.substr(0, 200) +
                                   "\" is not HOST:PORT");
  }
  if (c.slurm_max_concurrent < 0 || c.slurm_max_concurrent > 1000000) {
    return Status::InvalidArgument(
        "slurm_max_concurrent: " + std::to_string(c.slurm_max_concurrent) +
        " is out of range; allowed [0, 1000000] (0 = no limit)");
  }
  if (c.slurm_time_minutes < 0 || c.slurm_time_minutes > 525600) {
    return Status::InvalidArgument(
        "slurm_time: " + std::to_string(c.slurm_time_minutes) +
        " minutes is out of range; allowed [0, 525600] (0 = from the run's cost)");
  }
  if (!(c.slurm_poll_interval >= 0.1 && c.slurm_poll_interval <= 3600)) {
    return Status::InvalidArgument("slurm_poll_interval: " + std::to_string(c.slurm_poll_interval) +
                                   " s is out of range; allowed [0.1, 3600]");
  }
  // The port and worker ranges and the max_* limits (server/daemon_limits.h).
  DRUM_RETURN_IF_ERROR(ValidateListenAndWorkers(c.listen, c.workers));
  DRUM_RETURN_IF_ERROR(ValidateLimits(c.limits));
  DRUM_RETURN_IF_ERROR(ValidateSecurity(c));
  for (const char* level : kLogLevels) {
    if (c.log_level == level) return Status::Ok();
  }
  return Status::InvalidArgument("log_level: \"" + c.log_level +
                                 "\" is not one of trace, debug, info, warn, error, critical, off");
}

namespace {

// The FILE of the last `--config FILE` / `--config=FILE` in args ("" if none).
std::string ConfigFileArgument(const std::vector<std::string>& args) {
  std::string file;
  for (size_t k = 1; k < args.size(); ++k) {
    if (args[k] == "--config" && k + 1 < args.size()) {
      file = args[++k];
    } else if (args[k].rfind("--config=", 0) == 0) {
      file = args[k].substr(9);
    }
  }
  return file;
}

// True when the file's first non-blank character is '{' (a JSON config).
bool FileLooksLikeJson(const std::string& path) {
  std::ifstream in(path);
  char c = 0;
  while (in.get(c)) {
    if (!std::isspace(static_cast<unsigned char>(c))) return c == '{';
  }
  return false;
}

// A JSON scalar as TOML: numbers and booleans read the same, and JSON's string
// escapes are TOML's basic-string escapes.
std::string TomlValue(const nlohmann::json& v) { return v.dump(); }

// The effective config as a TOML file CLI11 reads back: one `key = value` per
// option of `app` (key: the flag name without '--'), its description above it.
std::string ConfigToToml(const CLI::App& app, const DaemonConfig& c) {
  const nlohmann::json j = ConfigToJson(c);
  std::ostringstream os;
  os << "# drumsimd config (TOML). Keys are drumsimd's flag names without the leading\n"
        "# dashes; a flag given on the command line wins over its key here.\n"
        "# Written by `drumsimd --print-config` (build "
     << engine::BuildVersion() << ").\n";
  for (const CLI::Option* opt : app.get_options()) {
    if (opt->get_lnames().empty()) continue;
    const std::string name = opt->get_lnames().front();
    if (name == "help" || name == "version" || name == "config" || name == "print-config") {
      continue;
    }
    std::string key = name;
    std::replace(key.begin(), key.end(), '-', '_');
    nlohmann::json value;
    if (name == "no-reuse-results") {
      value = !j.at("reuse_results").get<bool>();
    } else if (j.contains(key)) {
      value = j.at(key);
    } else {
      continue;  // not a setting (none today)
    }
    os << "\n# " << opt->get_description() << "\n" << name << " = " << TomlValue(value) << "\n";
  }
  return os.str();
}

}  // namespace

DaemonArgs ParseDaemonArgs(const std::vector<std::string>& args) {
  DaemonArgs out;
  CLI::App app{"drumsimd: the drumsim simulation service (docs/service.md)", "drumsimd"};
  app.set_version_flag("--version", std::string("drumsimd ") + engine::BuildVersion());
  DaemonConfig flags;
  // --config FILE: TOML, which CLI11 reads into the flags below (flags on the
  // command line win); a JSON file is read by ApplyConfigJson instead.
  std::string config_file = ConfigFileArgument(args);
  const bool json_config = !config_file.empty() && FileLooksLikeJson(config_file);
  if (json_config) {
    app.add_option("--config", config_file, "config file (TOML; JSON deprecated)");
  } else {
    app.set_config("--config", "",
                   "TOML config file: keys are the flag names without '--' (drumsimd "
                   "--print-config writes one); flags given here win over it");
  }
  auto* listen =
      app.add_option("--listen", flags.listen, "address to listen on (default 127.0.0.1:50051)");
  auto* store = app.add_option(
      "--store", flags.store,
      "SQLite store (default ${XDG_DATA_HOME:-$HOME/.local/share}/drumsim/drumsim.db)");
  auto* workers =
      app.add_option("--workers", flags.workers, "worker threads (default: one per core)");
  auto* threads_per_run = app.add_option(
      "--threads-per-run", flags.threads_per_run,
      "engine threads sharing each run's steps (default 1; same results for any count); local "
      "executor: workers x threads-per-run at most the cores; slurm: sbatch --cpus-per-task");
  auto* queue_limit = app.add_option(
      "--queue-limit", flags.queue_limit,
      "queued runs at most; CreateRun beyond: RESOURCE_EXHAUSTED (default 1000, 0 = none)");
  auto* bed_cache =
      app.add_option("--bed-cache", flags.bed_cache,
                     "settled-bed cache directory (default: beds/ next to the store)");
  auto* snapshots = app.add_option(
      "--snapshots", flags.snapshots,
      "ParaView snapshots of runs with output.snapshot_interval > 0, in DIR/<run id>/ "
      "(default: snapshots/ next to the store)");
  auto* checkpoints = app.add_option(
      "--checkpoints", flags.checkpoints,
      "engine checkpoints of running runs, DIR/<run id>.ckpt: a drained or crashed run resumes "
      "from its last one (default: checkpoints/ next to the store)");
  auto* checkpoint_interval = app.add_option(
      "--checkpoint-interval", flags.checkpoint_interval,
      "wall seconds between a run's periodic checkpoints (default 60; 0 = only at a drain)");
  auto* max_interruptions = app.add_option(
      "--max-interruptions", flags.max_interruptions,
      "a run RUNNING at this many daemon stops without a drain (crashes) is FAILED instead of "
      "requeued (default 3; 0 = no limit)");
  bool no_reuse = false;
  auto* no_reuse_flag = app.add_flag(
      "--no-reuse-results", no_reuse,
      "compute every run, even one whose resolved scene equals a run this binary already "
      "computed (by default such a run takes that run's samples and summary)");
  auto* reflection = app.add_flag("--reflection", flags.reflection, "serve gRPC server reflection");
  auto* log_level =
      app.add_option("--log-level", flags.log_level,
                     "trace, debug, info, warn, error, critical or off (default info)");
  auto* drain_timeout = app.add_option("--drain-timeout", flags.drain_timeout,
                                       "seconds in-flight calls get at shutdown (default 5)");
  auto* startup_delay =
      app.add_option("--startup-delay-ms", flags.startup_delay_ms,
                     "wait this long before opening the store (for testing health checks)");
  auto* drain_grace = app.add_option(
      "--drain-grace-ms", flags.drain_grace_ms,
      "at SIGTERM, report NOT_SERVING (and refuse new runs) this long before stopping the "
      "engines, so load balancers move away first (default 0)");
  auto* max_streams = app.add_option("--max-streams-per-client", flags.max_streams_per_client,
                                     "open WatchRun, WatchSweep and health Watch streams one "
                                     "client (user, or host) may hold at once; "
                                     "0 = no limit (default 256)");
  auto* port_file =
      app.add_option("--port-file", flags.port_file,
                     "write the bound port to this file once listening (with --listen HOST:0)");
  auto* tls_cert = app.add_option("--tls-cert", flags.tls_cert,
                                  "PEM server certificate (chain): serve TLS (docs/security.md)");
  auto* tls_key = app.add_option("--tls-key", flags.tls_key, "PEM private key of --tls-cert");
  auto* tls_client_ca =
      app.add_option("--tls-client-ca", flags.tls_client_ca,
                     "PEM CA: require and verify client certificates it signed (mutual TLS)");
  auto* tokens = app.add_option(
      "--tokens", flags.tokens,
      "bearer-token file, lines `name role sha256hex` (drumsim token create); every call then "
      "needs a valid token (needs TLS or a unix: listener)");
  auto* insecure = app.add_flag(
      "--insecure", flags.insecure,
      "allow listening on a non-loopback TCP address without TLS and tokens (logs a warning)");
  auto* executor =
      app.add_option("--executor", flags.executor,
                     "where runs execute: local (worker processes here, default) or slurm "
                     "(one sbatch job per run)");
  auto* advertise =
      app.add_option("--advertise", flags.advertise,
                     "with --executor slurm: HOST:PORT the jobs call back on (default: --listen, "
                     "only if loopback)");
  auto* worker_listen = app.add_option(
      "--worker-listen", flags.worker_listen,
      "HOST:PORT of the listener remote (Slurm) workers call back on, with the daemon's TLS "
      "(default with --executor slurm: --listen's host, a free port)");
  auto* shared_dir =
      app.add_option("--shared-dir", flags.shared_dir,
                     "with --executor slurm: directory shared with the compute nodes (beds, "
                     "checkpoints, snapshots, secrets, job logs)");
  auto* slurm_partition =
      app.add_option("--slurm-partition", flags.slurm_partition, "sbatch --partition");
  auto* slurm_account = app.add_option("--slurm-account", flags.slurm_account, "sbatch --account");
  auto* slurm_max_concurrent =
      app.add_option("--slurm-max-concurrent", flags.slurm_max_concurrent,
                     "runs in Slurm (pending or running) at once (default 0 = no limit)");
  auto* slurm_extra_args = app.add_option("--slurm-extra-args", flags.slurm_extra_args,
                                          "more sbatch arguments, split on whitespace");
  auto* slurm_time =
      app.add_option("--slurm-time", flags.slurm_time_minutes,
                     "sbatch --time in minutes (default 0: 3 x the run's particle-steps at "
                     "1e7 per second, at least 5)");
  auto* slurm_poll = app.add_option("--slurm-poll-interval", flags.slurm_poll_interval,
                                    "seconds between squeue calls (default 5)");
  app.add_flag("--print-config", out.print_config,
               "print the effective config as a TOML config file (every key, with its "
               "description) and exit");
  LimitFlags limit_flags;  // --max-* (server/daemon_limits.h)
  limit_flags.Add(&app);

  // Unknown TOML keys and flags are collected (not ignored, not CLI11's bare
  // "not expected") and refused below with the nearest known name.
  app.allow_config_extras(CLI::config_extras_mode::capture);
  app.allow_extras();
  std::vector<const char*> argv;
  for (const auto& a : args) argv.push_back(a.c_str());
  try {
    app.parse(static_cast<int>(argv.size()), argv.data());
  } catch (const CLI::ParseError& e) {
    std::ostringstream os;
    out.exit_code = app.exit(e, os, os) == 0 ? 0 : 2;
    out.exit_now = true;
    out.message = os.str();
    return out;
  }

  DaemonConfig config;
  auto fail = [&out](const Status& s) {
    out.exit_now = true;
    out.exit_code = 2;
    out.message = "drumsimd: " + s.message() + "\n";
    return out;
  };
  if (const std::vector<std::string> extras = app.remaining(); !extras.empty()) {
    std::vector<std::string> keys;
    for (const CLI::Option* opt : app.get_options()) {
      if (!opt->get_lnames().empty()) keys.push_back(opt->get_lnames().front());
    }
    const std::string& extra = extras.front();
    if (extra.rfind("--", 0) == 0) {  // from the command line
      std::vector<std::string> flags;
      for (const std::string& k : keys) flags.push_back("--" + k);
      const std::string flag = extra.substr(0, extra.find('='));
      return fail(Status::InvalidArgument("unknown flag " + flag + DidYouMean(flag, flags) +
                                          " (drumsimd --help lists them)"));
    }
    if (extra.rfind("-", 0) == 0 || config_file.empty()) {
      return fail(Status::InvalidArgument("unexpected argument \"" + extra +
                                          "\" (drumsimd --help lists the flags)"));
    }
    return fail(Status::InvalidArgument("--config " + config_file + ": unknown key \"" + extra +
                                        "\"" + DidYouMean(extra, keys) +
                                        "; the keys are drumsimd's flag names without '--'"));
  }
  if (json_config) {
    out.warning = "--config " + config_file +
                  ": JSON config files are deprecated and will not be read by the next "
                  "release; `drumsimd --config " +
                  config_file + " --print-config` prints it as TOML";
    std::ifstream in(config_file);
    if (!in)
      return fail(Status::InvalidArgument("--config " + config_file + ": cannot read the file"));
    std::stringstream text;
    text << in.rdbuf();
    nlohmann::json j = nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) {
      return fail(Status::InvalidArgument("--config " + config_file + ": not valid JSON"));
    }
    Status s = ApplyConfigJson(j, &config);
    if (!s.ok())
      return fail(Status::InvalidArgument("--config " + config_file + ": " + s.message()));
  }
  if (listen->count() > 0) config.listen = flags.listen;
  if (store->count() > 0) config.store = flags.store;
  if (workers->count() > 0) config.workers = flags.workers;
  if (threads_per_run->count() > 0) config.threads_per_run = flags.threads_per_run;
  if (queue_limit->count() > 0) config.queue_limit = flags.queue_limit;
  if (bed_cache->count() > 0) config.bed_cache = flags.bed_cache;
  if (snapshots->count() > 0) config.snapshots = flags.snapshots;
  if (checkpoints->count() > 0) config.checkpoints = flags.checkpoints;
  if (checkpoint_interval->count() > 0) config.checkpoint_interval = flags.checkpoint_interval;
  if (max_interruptions->count() > 0) config.max_interruptions = flags.max_interruptions;
  if (no_reuse_flag->count() > 0) config.reuse_results = !no_reuse;
  if (reflection->count() > 0) config.reflection = flags.reflection;
  if (log_level->count() > 0) config.log_level = flags.log_level;
  if (drain_timeout->count() > 0) config.drain_timeout = flags.drain_timeout;
  if (startup_delay->count() > 0) config.startup_delay_ms = flags.startup_delay_ms;
  if (drain_grace->count() > 0) config.drain_grace_ms = flags.drain_grace_ms;
  if (port_file->count() > 0) config.port_file = flags.port_file;
  if (max_streams->count() > 0) config.max_streams_per_client = flags.max_streams_per_client;
  limit_flags.ApplyGiven(&config.limits);
  if (tls_cert->count() > 0) config.tls_cert = flags.tls_cert;
  if (tls_key->count() > 0) config.tls_key = flags.tls_key;
  if (tls_client_ca->count() > 0) config.tls_client_ca = flags.tls_client_ca;
  if (tokens->count() > 0) config.tokens = flags.tokens;
  if (insecure->count() > 0) config.insecure = flags.insecure;
  if (executor->count() > 0) config.executor = flags.executor;
  if (advertise->count() > 0) config.advertise = flags.advertise;
  if (worker_listen->count() > 0) config.worker_listen = flags.worker_listen;
  if (shared_dir->count() > 0) config.shared_dir = flags.shared_dir;
  if (slurm_partition->count() > 0) config.slurm_partition = flags.slurm_partition;
  if (slurm_account->count() > 0) config.slurm_account = flags.slurm_account;
  if (slurm_max_concurrent->count() > 0) config.slurm_max_concurrent = flags.slurm_max_concurrent;
  if (slurm_extra_args->count() > 0) config.slurm_extra_args = flags.slurm_extra_args;
  if (slurm_time->count() > 0) config.slurm_time_minutes = flags.slurm_time_minutes;
  if (slurm_poll->count() > 0) config.slurm_poll_interval = flags.slurm_poll_interval;
  Status s = ValidateConfig(config);
  if (!s.ok()) return fail(s);
  ResolveDefaults(&config);
  out.config = config;
  if (out.print_config) out.config_toml = ConfigToToml(app, config);
  return out;
}

}  // namespace drum::server
