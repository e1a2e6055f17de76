// DaemonConfig: drumsimd's settings, from a TOML config file (--config, read by
// CLI11: keys are the flag names without the leading dashes, e.g.
// `queue-limit = 1000`, `no-reuse-results = false`) and command-line flags;
// flags win over the file, the file over the defaults. `drumsimd --print-config`
// prints the effective config as such a file, every key with its description
// as a comment (deploy/drumsimd.example.toml).
//
// A JSON config file (first character '{') is refused with a message that names
// the TOML form. Every option is one row of the table in daemon_config.cc
// (flag, TOML key, default, range, help).
// (docs/security.md: TLS, the unix: listener, tokens and --insecure.)
#ifndef DRUM_SERVER_DAEMON_DAEMON_CONFIG_H_
#define DRUM_SERVER_DAEMON_DAEMON_CONFIG_H_

#include <cstdint>
#include <string>
#include <vector>

#include "base/status.h"
#include "server/daemon/daemon_limits.h"

namespace drum::server {

struct DaemonConfig {
  std::string listen = "127.0.0.1:50051";  // host:port; port 0 picks a free one
  std::string store;                       // SQLite file; "" = DefaultStorePath()
  int workers = 0;                         // 0 = one per core (std::thread::hardware_concurrency)
  int threads_per_run = 1;  // engine threads per run; local: workers x threads <= cores
  int64_t queue_limit =
      1000;                 // queued runs at most (CreateRun beyond: RESOURCE_EXHAUSTED); 0 = none
  std::string bed_cache;    // settled-bed cache directory; "" = "beds" next to the store
  std::string snapshots;    // ParaView snapshots of runs that ask for them
                            // (output.snapshot_interval > 0), one folder per run id;
                            // "" = "snapshots" next to the store
  std::string checkpoints;  // engine checkpoints of running runs, <dir>/<run id>.ckpt;
                            // "" = "checkpoints" next to the store
  double checkpoint_interval =
      60;                     // wall s between a run's periodic checkpoints; 0 = only at drain
  int max_interruptions = 3;  // a run RUNNING at this many daemon crashes is FAILED; 0 = no limit
  bool reuse_results = true;  // a run identical to a computed SUCCEEDED one takes its result
  bool reflection = false;    // serve grpc.reflection.v1alpha
  std::string log_level = "info";  // trace, debug, info, warn, error, critical, off
  double drain_timeout = 5;        // s: in-flight calls get this long on shutdown
  int64_t startup_delay_ms = 0;    // wait before opening the store (tests observe NOT_SERVING)
  int64_t drain_grace_ms = 0;      // at a drain: NOT_SERVING this long before the engines stop
  std::string port_file;           // if set, the bound port is written there once listening
  int64_t max_streams_per_client = 256;  // open Watch streams per client (user or host); 0 = none

  // Cost bounds of one request (server/daemon/daemon_limits.h, docs/service.md "Limits"):
  // flags --max-particle-steps ... --max-request-bytes, keys max_particle_steps ...
  DaemonLimits limits;
  // Callers (docs/security.md, server/guard/auth.h):
  std::string tls_cert;       // PEM server certificate (chain); with tls_key: serve TLS
  std::string tls_key;        // PEM private key of tls_cert
  std::string tls_client_ca;  // PEM CA(s): clients must present a certificate it signed (mTLS)
  std::string tokens;         // bearer-token file (`name role sha256hex` lines); "" = no tokens
  bool insecure = false;      // allow a non-loopback TCP listener without TLS + tokens
  // HOST:PORT of the Prometheus /metrics page (docs/monitor.md); "" = off.
  std::string metrics_listen;
  // Executor (docs/service.md "Running on a Slurm cluster", server/exec/slurm/slurm_executor.h):
  std::string executor = "local";  // "local" (the worker pool) or "slurm" (one batch job per run)
  std::string advertise;         // address jobs call back on; "" = the worker listener's (loopback)
  std::string worker_listen;     // HOST:PORT for remote workers' WorkerService; "" = see docs
  std::string shared_dir;        // with slurm: beds, checkpoints, snapshots, secrets, job logs
  std::string slurm_partition;   // sbatch --partition ("" = the cluster's default)
  std::string slurm_account;     // sbatch --account ("" = none)
  int slurm_max_concurrent = 0;  // runs in Slurm (pending or running) at once; 0 = no limit
  std::string slurm_extra_args;  // more sbatch arguments, split on whitespace
  int64_t slurm_time_minutes = 0;  // sbatch --time; 0 = from the run's particle-steps
  double slurm_poll_interval = 5;  // s between squeue calls
};

// True for "unix:PATH" listen addresses.
bool IsUnixAddress(const std::string& listen);
// True for a TCP address on 127.0.0.0/8, ::1 or localhost (and for unix:).
bool IsLoopbackAddress(const std::string& listen);

// ${XDG_DATA_HOME:-$HOME/.local/share}/drumsim/drumsim.db.
std::string DefaultStorePath();

// Fills the "" / 0 defaults (store, workers, bed_cache, snapshots, checkpoints) in place.
void ResolveDefaults(DaemonConfig* config);

// The config as the TOML file --print-config prints and --config reads back:
// every option of the table, its help (with its default) as a comment above it.
std::string ConfigToToml(const DaemonConfig& config);

// Checks every number against its option's range (INVALID_ARGUMENT "NAME: value V
// is out of range; allowed [MIN, MAX]"), then the rules across options: a
// non-empty listen with a port in [0, 65535], a known log-level and executor,
// workers x threads-per-run within the cores (local executor), shared-dir and
// (off loopback) advertise with slurm; tls_cert and tls_key together,
// tls_client_ca only with them, no TLS on a unix: listener, tokens only over TLS
// or unix:, and a non-loopback TCP listen only with TLS and tokens or insecure.
Status ValidateConfig(const DaemonConfig& config);

// The outcome of parsing drumsimd's command line.
struct DaemonArgs {
  DaemonConfig config;        // resolved (defaults filled) when status is OK
  bool print_config = false;  // --print-config
  std::string config_toml;    // with print_config: the effective config as TOML
  std::string warning;        // to log at start-up (none today)
  bool exit_now = false;      // --help (or a parse error): exit with exit_code
  int exit_code = 0;
  std::string message;  // text to print when exit_now (help or error)
};

// Parses `args` (args[0] is the program name): defaults, then --config FILE, then
// the other flags. A bad flag or config gives exit_now with exit_code 2.
DaemonArgs ParseDaemonArgs(const std::vector<std::string>& args);

}  // namespace drum::server

#endif  // DRUM_SERVER_DAEMON_DAEMON_CONFIG_H_
