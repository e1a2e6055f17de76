// drumsimd's settings: one table of options (DaemonOptions) that the parser
// (flags and the TOML config, CLI11), --help, --print-config and the range
// checks read, so an option is a DaemonConfig member and one row.
#include "server/daemon/daemon_config.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <tuple>
#include <type_traits>
#include <utility>
#include <variant>

#include "base/nearest_name.h"
#include "engine/run_scene.h"

namespace drum::server {

namespace {

const char* const kLogLevels[] = {"trace", "debug", "info", "warn", "error", "critical", "off"};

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
  if (!c.metrics_listen.empty() && !IsLoopbackAddress(c.metrics_listen) && !tls && !c.insecure) {
    return Status::InvalidArgument(
        "metrics_listen " + c.metrics_listen +
        ": not a loopback address; the metrics page beyond this host needs TLS (--tls-cert, "
        "--tls-key, which it shares with the gRPC listener), or --insecure");
  }
  if (IsUnixAddress(c.metrics_listen)) {
    return Status::InvalidArgument("metrics_listen: needs HOST:PORT (HTTP), not a unix socket");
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

namespace {

constexpr double kNoMax = std::numeric_limits<double>::infinity();

// Where an option's value lives in DaemonConfig (DRUM_OPTION_FIELD below).
using OptionField =
    std::variant<std::string& (*)(DaemonConfig&), int& (*)(DaemonConfig&),
                 int64_t& (*)(DaemonConfig&), double& (*)(DaemonConfig&), bool& (*)(DaemonConfig&)>;
#define DRUM_OPTION_FIELD(member) \
  [](DaemonConfig & c) -> auto& { return c.member; }

// One daemon option. The flag is "--" + name and the TOML key is name; the
// default is the DaemonConfig member's initial value (or default_text, for a
// default resolved at start-up); numbers must lie in [min, max], integers be
// integral; help is --help's and --print-config's description.
struct DaemonOption {
  const char* name;
  OptionField field;
  double min, max;           // numbers only
  const char* default_text;  // "" = print the member's initial value
  const char* help;
  bool inverted = false;  // a flag that sets its bool member to false (--no-reuse-results)
};

// Over 80 lines: a table, one row per option. The one table of drumsimd's
// options: the parser, --help, --print-config, the
// range checks and ci/check-docs-cli.sh (against docs/service.md) all read it. A
// new option: a DaemonConfig member and one row here.
const std::vector<DaemonOption>& DaemonOptions() {
  static const std::vector<DaemonOption> options = {
      {"listen", DRUM_OPTION_FIELD(listen), 0, 0, "",
       "address to listen on: HOST:PORT (port 0 picks a free one) or unix:PATH"},
      {"store", DRUM_OPTION_FIELD(store), 0, 0,
       "${XDG_DATA_HOME:-$HOME/.local/share}/drumsim/drumsim.db", "SQLite store"},
      {"workers", DRUM_OPTION_FIELD(workers), 0, kMaxWorkers,
       "0: one per core, or per threads-per-run cores",
       "runs executing at once (worker processes)"},
      {"threads-per-run", DRUM_OPTION_FIELD(threads_per_run), 1, 256, "",
       "engine threads sharing each run's steps (same results for any count); local executor: "
       "workers x threads-per-run at most the cores; slurm: sbatch --cpus-per-task"},
      {"queue-limit", DRUM_OPTION_FIELD(queue_limit), 0, kNoMax, "",
       "queued runs at most; CreateRun beyond: RESOURCE_EXHAUSTED; 0 = none"},
      {"bed-cache", DRUM_OPTION_FIELD(bed_cache), 0, 0, "beds/ next to the store",
       "settled-bed cache directory"},
      {"snapshots", DRUM_OPTION_FIELD(snapshots), 0, 0, "snapshots/ next to the store",
       "ParaView snapshots of runs with output.snapshot_interval > 0, in DIR/<run id>/"},
      {"checkpoints", DRUM_OPTION_FIELD(checkpoints), 0, 0, "checkpoints/ next to the store",
       "engine checkpoints of running runs, DIR/<run id>.ckpt: a drained or crashed run resumes "
       "from its last one"},
      {"checkpoint-interval", DRUM_OPTION_FIELD(checkpoint_interval), 0, kNoMax, "",
       "wall seconds between a run's periodic checkpoints; 0 = only at a drain"},
      {"max-interruptions", DRUM_OPTION_FIELD(max_interruptions), 0, kNoMax, "",
       "a run RUNNING at this many daemon stops without a drain (crashes) is FAILED instead of "
       "requeued; 0 = no limit"},
      {"no-reuse-results", DRUM_OPTION_FIELD(reuse_results), 0, 0, "",
       "compute every run, even one whose resolved scene equals a run this binary already computed "
       "(by default such a run takes that run's samples and summary)",
       true},
      {"reflection", DRUM_OPTION_FIELD(reflection), 0, 0, "", "serve gRPC server reflection"},
      {"log-level", DRUM_OPTION_FIELD(log_level), 0, 0, "",
       "trace, debug, info, warn, error, critical or off"},
      {"drain-timeout", DRUM_OPTION_FIELD(drain_timeout), 0, kNoMax, "",
       "seconds in-flight calls get at shutdown"},
      {"startup-delay-ms", DRUM_OPTION_FIELD(startup_delay_ms), 0, kNoMax, "",
       "wait this long before opening the store (for testing health checks)"},
      {"drain-grace-ms", DRUM_OPTION_FIELD(drain_grace_ms), 0, kNoMax, "",
       "at SIGTERM, report NOT_SERVING (and refuse new runs) this long before stopping the "
       "engines, so load balancers move away first"},
      {"max-streams-per-client", DRUM_OPTION_FIELD(max_streams_per_client), 0, 100000, "",
       "open WatchRun, WatchSweep and health Watch streams one client (user, or host) may hold at "
       "once; 0 = no limit"},
      {"port-file", DRUM_OPTION_FIELD(port_file), 0, 0, "",
       "write the bound port to this file once listening (with --listen HOST:0)"},
      {"tls-cert", DRUM_OPTION_FIELD(tls_cert), 0, 0, "",
       "PEM server certificate (chain): serve TLS (docs/security.md)"},
      {"tls-key", DRUM_OPTION_FIELD(tls_key), 0, 0, "", "PEM private key of --tls-cert"},
      {"tls-client-ca", DRUM_OPTION_FIELD(tls_client_ca), 0, 0, "",
       "PEM CA: require and verify client certificates it signed (mutual TLS)"},
      {"tokens", DRUM_OPTION_FIELD(tokens), 0, 0, "",
       "bearer-token file, lines `name role sha256hex` (drumsim token create); every call then "
       "needs a valid token (needs TLS or a unix: listener)"},
      {"insecure", DRUM_OPTION_FIELD(insecure), 0, 0, "",
       "allow listening on a non-loopback TCP address without TLS and tokens (logs a warning)"},
      {"metrics-listen", DRUM_OPTION_FIELD(metrics_listen), 0, 0, "",
       "serve Prometheus metrics at http(s)://HOST:PORT/metrics (off by default; e.g. "
       "127.0.0.1:9464)"},
      {"executor", DRUM_OPTION_FIELD(executor), 0, 0, "",
       "where runs execute: local (worker processes here) or slurm (one sbatch job per run)"},
      {"advertise", DRUM_OPTION_FIELD(advertise), 0, 0, "--worker-listen, only if loopback",
       "with --executor slurm: HOST:PORT the jobs call back on (the worker listener's)"},
      {"worker-listen", DRUM_OPTION_FIELD(worker_listen), 0, 0,
       "with --executor slurm: --listen's host, a free port",
       "HOST:PORT of the listener remote (Slurm) workers call back on, with the daemon's TLS"},
      {"shared-dir", DRUM_OPTION_FIELD(shared_dir), 0, 0, "",
       "with --executor slurm: directory shared with the compute nodes (beds, checkpoints, "
       "snapshots, secrets, job logs)"},
      {"slurm-partition", DRUM_OPTION_FIELD(slurm_partition), 0, 0, "", "sbatch --partition"},
      {"slurm-account", DRUM_OPTION_FIELD(slurm_account), 0, 0, "", "sbatch --account"},
      {"slurm-max-concurrent", DRUM_OPTION_FIELD(slurm_max_concurrent), 0, 1000000, "",
       "runs in Slurm (pending or running) at once; 0 = no limit"},
      {"slurm-extra-args", DRUM_OPTION_FIELD(slurm_extra_args), 0, 0, "",
       "more sbatch arguments, split on whitespace"},
      {"slurm-time", DRUM_OPTION_FIELD(slurm_time_minutes), 0, 525600, "",
       "sbatch --time in minutes; 0 = 3 x the run's particle-steps at 1e7 per second, at least 5"},
      {"slurm-poll-interval", DRUM_OPTION_FIELD(slurm_poll_interval), 0.1, 3600, "",
       "seconds between squeue calls"},
      {"max-particle-steps", DRUM_OPTION_FIELD(limits.cost.max_particle_steps), 1, kNoMax, "",
       "particles x steps of one run, settling included"},
      {"max-samples", DRUM_OPTION_FIELD(limits.cost.max_samples), 1, kNoMax, "",
       "samples of one run"},
      {"max-snapshots", DRUM_OPTION_FIELD(limits.cost.max_snapshots), 0, kNoMax, "",
       "ParaView snapshots of one run"},
      {"max-grid-bytes", DRUM_OPTION_FIELD(limits.cost.max_grid_bytes), 1, kNoMax, "",
       "bytes of one run's neighbour grid"},
      {"max-explicit-particles", DRUM_OPTION_FIELD(limits.cost.max_explicit_particles), 1, kNoMax,
       "", "particles.explicit entries of one scene"},
      {"max-json-depth", DRUM_OPTION_FIELD(limits.cost.max_json_depth), 4, 1000, "",
       "nesting depth of scene_json"},
      {"max-request-bytes", DRUM_OPTION_FIELD(limits.max_request_bytes), 1024, INT32_MAX, "",
       "bytes of one request message"},
  };
  return options;
}

bool IsNumber(const OptionField& f) {
  return !std::holds_alternative<std::string& (*)(DaemonConfig&)>(f) &&
         !std::holds_alternative<bool& (*)(DaemonConfig&)>(f);
}

// The option's value in `c` as a double (numbers only).
double NumberOf(const DaemonOption& o, DaemonConfig& c) {
  return std::visit(
      [&c](auto field) -> double {
        using T = std::remove_reference_t<decltype(field(c))>;
        if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
          return static_cast<double>(field(c));
        } else {
          return 0;
        }
      },
      o.field);
}

// The option's value in `c` as TOML (a bare number or boolean, a quoted string).
std::string TomlValueOf(const DaemonOption& o, DaemonConfig& c) {
  return std::visit(
      [&](auto field) -> std::string {
        const auto& v = field(c);
        using T = std::remove_cvref_t<decltype(v)>;
        if constexpr (std::is_same_v<T, bool>) {
          return (o.inverted ? !v : v) ? "true" : "false";
        } else if constexpr (std::is_same_v<T, std::string>) {
          return nlohmann::json(v).dump();  // JSON's string escapes are TOML's
        } else if constexpr (std::is_same_v<T, double>) {
          return nlohmann::json(v).dump();  // keeps a decimal point: 60.0
        } else {
          return std::to_string(v);
        }
      },
      o.field);
}

std::string FormatBound(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}

// An integer option's text: an integer, or a number such as 1e13 that is integral
// and fits an int64. False otherwise.
bool ParseInteger(const std::string& text, int64_t* out) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const long long n = std::strtoll(begin, &end, 10);
  if (errno == 0 && end != begin && *end == '\0') {
    *out = n;
    return true;
  }
  const double d = std::strtod(begin, &end);
  if (end == begin || *end != '\0' || !(d >= -9.2e18 && d <= 9.2e18) ||
      d != static_cast<double>(static_cast<int64_t>(d))) {
    return false;
  }
  *out = static_cast<int64_t>(d);
  return true;
}

// The help text: the row's help and its default.
std::string HelpOf(const DaemonOption& o) {
  DaemonConfig defaults;
  std::string d = o.default_text;
  if (d.empty() && !o.inverted) {
    d = TomlValueOf(o, defaults);
    if (d == "\"\"") d = "none";
  }
  return d.empty() ? o.help : std::string(o.help) + " (default " + d + ")";
}

// Registers `o` on `app`, writing into *config (the defaults already there);
// *inverted receives an inverted flag's value. Returns the option.
CLI::Option* AddOption(CLI::App& app, const DaemonOption& o, DaemonConfig* config, bool* inverted) {
  const std::string flag = std::string("--") + o.name;
  const std::string help = HelpOf(o);
  return std::visit(
      [&](auto field) -> CLI::Option* {
        auto& v = field(*config);
        using T = std::remove_reference_t<decltype(v)>;
        if constexpr (std::is_same_v<T, bool>) {
          return o.inverted ? app.add_flag(flag, *inverted, help) : app.add_flag(flag, v, help);
        } else if constexpr (std::is_same_v<T, int> || std::is_same_v<T, int64_t>) {
          return app
              .add_option_function<std::string>(
                  flag,
                  [&v, flag](const std::string& text) {
                    int64_t n = 0;
                    if (!ParseInteger(text, &n) ||
                        (std::is_same_v<T, int> && (n < INT32_MIN || n > INT32_MAX))) {
                      throw CLI::ValidationError(flag, "expected an integer, got " + text);
                    }
                    v = static_cast<T>(n);
                  },
                  help)
              ->type_name("INT");
        } else {
          return app.add_option(flag, v, help);
        }
      },
      o.field);
}

}  // namespace

Status ValidateConfig(const DaemonConfig& config) {
  DaemonConfig c = config;
  for (const DaemonOption& o : DaemonOptions()) {
    if (!IsNumber(o.field)) continue;
    const double v = NumberOf(o, c);
    if (!(v >= o.min && v <= o.max)) {
      const std::string allowed = o.max == kNoMax
                                      ? ">= " + FormatBound(o.min)
                                      : "[" + FormatBound(o.min) + ", " + FormatBound(o.max) + "]";
      return Status::InvalidArgument(std::string(o.name) + ": value " + FormatBound(v) +
                                     " is out of range; allowed " + allowed);
    }
  }
  if (c.listen.empty()) return Status::InvalidArgument("listen: must not be empty");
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
  if (c.executor != "local" && c.executor != "slurm") {
    return Status::InvalidArgument("executor: \"" + c.executor.substr(0, 200) +
                                   "\" is not one of local, slurm");
  }
  if (c.executor == "slurm") {
    if (c.shared_dir.empty()) {
      return Status::InvalidArgument(
          "shared-dir: required with executor slurm (--shared-dir DIR: a directory the compute "
          "nodes see at the same path, for beds, checkpoints and the jobs' secrets)");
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
  DRUM_RETURN_IF_ERROR(ValidateListen(c.listen));
  DRUM_RETURN_IF_ERROR(ValidateSecurity(c));
  for (const char* level : kLogLevels) {
    if (c.log_level == level) return Status::Ok();
  }
  return Status::InvalidArgument("log-level: \"" + c.log_level +
                                 "\" is not one of trace, debug, info, warn, error, critical, off");
}

std::string ConfigToToml(const DaemonConfig& config) {
  DaemonConfig c = config;
  std::ostringstream os;
  os << "# drumsimd config (TOML). Keys are drumsimd's flag names without the leading\n"
        "# dashes; a flag given on the command line wins over its key here.\n"
        "# Written by `drumsimd --print-config` (build "
     << engine::BuildVersion() << ").\n";
  for (const DaemonOption& o : DaemonOptions()) {
    os << "\n# " << HelpOf(o) << "\n" << o.name << " = " << TomlValueOf(o, c) << "\n";
  }
  return os.str();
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

// The refusal of an unknown flag, a stray argument or an unknown config key,
// with the nearest known name.
Status RefuseExtra(const CLI::App& app, const std::string& extra, const std::string& config_file) {
  std::vector<std::string> keys;
  for (const CLI::Option* opt : app.get_options()) {
    if (!opt->get_lnames().empty()) keys.push_back(opt->get_lnames().front());
  }
  if (extra.rfind("--", 0) == 0) {  // from the command line
    std::vector<std::string> flags;
    for (const std::string& k : keys) flags.push_back("--" + k);
    const std::string flag = extra.substr(0, extra.find('='));
    return Status::InvalidArgument("unknown flag " + flag + DidYouMean(flag, flags) +
                                   " (drumsimd --help lists them)");
  }
  if (extra.rfind("-", 0) == 0 || config_file.empty()) {
    return Status::InvalidArgument("unexpected argument \"" + extra +
                                   "\" (drumsimd --help lists the flags)");
  }
  return Status::InvalidArgument("--config " + config_file + ": unknown key \"" + extra + "\"" +
                                 DidYouMean(extra, keys) +
                                 "; the keys are drumsimd's flag names without '--'");
}

}  // namespace

DaemonArgs ParseDaemonArgs(const std::vector<std::string>& args) {
  DaemonArgs out;
  auto fail = [&out](const Status& s) {
    out.exit_now = true;
    out.exit_code = 2;
    out.message = "drumsimd: " + s.message() + "\n";
    return out;
  };
  const std::string config_file = ConfigFileArgument(args);
  if (!config_file.empty() && FileLooksLikeJson(config_file)) {
    return fail(Status::InvalidArgument(
        "--config " + config_file +
        ": a JSON config file is not read; write it as TOML, one `key = value` per line with "
        "the flag names without '--' as keys (`queue-limit = 1000`, `listen = "
        "\"127.0.0.1:50051\"`); `drumsimd --print-config` prints every key"));
  }

  CLI::App app{"drumsimd: the drumsim simulation service (docs/service.md)", "drumsimd"};
  app.set_version_flag("--version", std::string("drumsimd ") + engine::BuildVersion());
  app.set_config("--config", "",
                 "TOML config file: keys are the flag names without '--' (drumsimd "
                 "--print-config writes one); flags given here win over it");
  DaemonConfig config;
  // Inverted flags parse into these (a deque: the references stay valid).
  std::deque<bool> inverted_values;
  std::vector<std::tuple<const DaemonOption*, CLI::Option*, bool*>> inverted;
  for (const DaemonOption& o : DaemonOptions()) {
    bool* slot = &inverted_values.emplace_back(false);
    CLI::Option* opt = AddOption(app, o, &config, slot);
    if (o.inverted) inverted.emplace_back(&o, opt, slot);
  }
  app.add_flag("--print-config", out.print_config,
               "print the effective config as a TOML config file (every key, with its "
               "description) and exit");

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
  if (const std::vector<std::string> extras = app.remaining(); !extras.empty()) {
    return fail(RefuseExtra(app, extras.front(), config_file));
  }
  for (const auto& [o, opt, slot] : inverted) {
    if (opt->count() > 0) std::get<bool& (*)(DaemonConfig&)>(o->field)(config) = !*slot;
  }
  Status s = ValidateConfig(config);
  if (!s.ok()) return fail(s);
  ResolveDefaults(&config);
  out.config = config;
  if (out.print_config) out.config_toml = ConfigToToml(config);
  return out;
}

}  // namespace drum::server
