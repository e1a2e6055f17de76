// Helpers shared by the server tests: temp directories, tiny scenes, and a
// drumsimd child process.
#ifndef DRUM_TESTS_SERVER_TEST_UTIL_H_
#define DRUM_TESTS_SERVER_TEST_UTIL_H_

#include <sys/types.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "client/drum_client.h"

namespace drum::server_test {

// A fresh directory under $TMPDIR (or /tmp), removed with its contents on
// destruction.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// Three particles resting at the bottom of the paper's drum: a run of
// `duration` s of simulated time, one sample per `sample_interval` s. Fast:
// about a million steps per wall second.
nlohmann::json TinyScene(double duration, double sample_interval);

// How long a wait for an event may take before the test calls it a hang: the
// deadlines in the server tests are written for an idle machine and scaled by
// this factor (4, or $DRUM_TEST_PATIENCE), since a loaded 2-core machine runs
// a tiny scene several times slower. A wait ends as soon as its event happens,
// so the factor costs time only when a test fails.
double Patience(double seconds);

// A free TCP port on 127.0.0.1 (bound and released; a tiny race is accepted).
int FreePort();

// Output (stdout + stderr) and exit code of a shell command (-1 if it did not exit).
struct CommandResult {
  int code = -1;
  std::string output;
};
CommandResult RunCommand(const std::string& cmd);

// A test PKI made with the openssl command line under <dir>/pki: a CA, a server
// certificate for 127.0.0.1 / localhost signed by it, the server's chain (its
// certificate, then the CA: what --tls-cert takes when the daemon hands the CA on
// to its jobs), a client certificate for user "alice" signed by the CA, and an
// unrelated CA. An openssl command that fails is a test failure, with its output.
struct TestPki {
  std::string ca, server_cert, server_key, server_chain, client_cert, client_key, other_ca;
};
TestPki MakeTestPki(const TempDir& dir);

// A drumsimd child process (the real binary, DRUMSIMD_PATH). Its stderr log is
// appended to <dir>/drumsimd.log.
class DaemonProcess {
 public:
  DaemonProcess(std::string dir, std::vector<std::string> extra_args);
  ~DaemonProcess();  // SIGKILLs the child if it still runs

  // Starts the child (again, after it exited) on the same store; the first start
  // listens on a port the kernel picks (read from --port-file), restarts reuse it.
  // Returns once the daemon listens (or after 20 s).
  void Start();
  // Polls the health service until SERVING; false after `seconds`.
  bool WaitServing(double seconds);

  // Before Start(): listen on `listen` instead of 127.0.0.1:0 (e.g. "unix:PATH",
  // "0.0.0.0:0"); address() is then the unix address or 127.0.0.1:<bound port>.
  void set_listen(std::string listen) { listen_ = std::move(listen); }
  // Before Start(): the store's path instead of <dir>/drumsim.db.
  void set_store(std::string store) { store_ = std::move(store); }
  // The TLS / token options WaitServing's probes use (server and timeout are
  // set by WaitServing); needed when the daemon runs with TLS or --tokens.
  void set_client_options(client::DrumClient::Options options) {
    client_options_ = std::move(options);
  }
  // Sends `sig` to the child.
  void Signal(int sig);
  // Waits up to `seconds` for the child to exit; returns its exit code, 128+signal
  // if killed, or -1 on timeout.
  int Wait(double seconds);
  bool running() const { return pid_ > 0; }
  pid_t pid() const { return pid_; }

  const std::string& address() const { return address_; }
  const std::string& store() const { return store_; }
  // The daemon's log so far (for failure messages).
  std::string Log() const;

 private:
  const std::string dir_;
  const std::vector<std::string> extra_args_;
  std::string address_;
  std::string store_;
  std::string listen_;
  client::DrumClient::Options client_options_;
  pid_t pid_ = -1;
};

}  // namespace drum::server_test

#endif  // DRUM_TESTS_SERVER_TEST_UTIL_H_
