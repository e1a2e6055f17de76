// The daemon's setup pieces that are not phases of their own (server/daemon/daemon.cc
// runs the phases): the signals it waits for, the token reload, the callers'
// credentials, the store's checks, the worker socket's private folder, the
// requeue report. Thread-compatible; called from the daemon's main thread.
#ifndef DRUM_SERVER_DAEMON_DAEMON_SETUP_H_
#define DRUM_SERVER_DAEMON_DAEMON_SETUP_H_

#include <grpcpp/grpcpp.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <signal.h>
#include <stdlib.h>

#include <algorithm>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "base/status.h"
#include "server/daemon/daemon_config.h"
#include "server/guard/auth.h"
#include "storage/run_store.h"

namespace drum::server {

// SIGTERM and SIGINT drain; SIGHUP reloads the tokens file.
sigset_t DrainSignals();

// SIGHUP: the tokens file again; a bad file keeps the old table (and says why).
void ReloadTokens(const DaemonConfig& config, Authorizer* auth);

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
void RemoveStaleCheckpoints(storage::RunStore* store, const std::string& dir);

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
std::string SelfExecutable();

// OK if drumsimd may write the store `path` (and its -wal, -shm and lock files
// beside it). A store whose owner-write bit is off, or on a read-only mount,
// is FAILED_PRECONDITION "store is read-only" naming the mode or the error: the
// daemon never changes a read-only store's mode and never writes to it.
Status CheckStoreWritable(const std::string& path);

// Who may call (docs/security.md): the listener's credentials (TLS, local
// credentials for a unix: socket, else insecure) and the token table. Returns
// the exit code 2 with a message naming the flag if a file is unusable, else 0.
int SetUpCallers(const DaemonConfig& config, std::shared_ptr<grpc::ServerCredentials>* credentials,
                 std::unique_ptr<Authorizer>* auth);

// Copies `from` to `to`, mode 0600 (replacing it).
Status CopyPrivateFile(const std::string& from, const std::string& to);

// One log line per run that RequeueInterrupted moved.
void LogRequeueReport(const storage::RequeueReport& report, int max_interruptions);

}  // namespace drum::server

#endif  // DRUM_SERVER_DAEMON_DAEMON_SETUP_H_
