// Helpers shared by drumsim's drumsimd client commands (service_commands.cc,
// sweep_commands.cc, plot run/sweep): a run state's exit code and name, the
// common --server/--timeout/TLS/token options. Errors and exit codes:
// client/cli_errors.h.
#ifndef DRUM_CLIENT_SERVICE_CLI_H_
#define DRUM_CLIENT_SERVICE_CLI_H_

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include "base/status.h"
#include "client/cli_errors.h"
#include "client/drum_client.h"
#include "drum/v1/drum_service.pb.h"

namespace drum::client {

// Registers `sweep submit|get|list|watch|cancel|refit` (client/sweep_commands.cc).
void AddSweepCommands(CLI::App& app, int* exit_code);

// Registers `token create` (client/token_commands.cc).
void AddTokenCommands(CLI::App& app, int* exit_code);

// Streams a run's stored samples, in index order, to `on_sample`; returns the
// run's final record (or the stream's error: NOT_FOUND for an unknown id).
StatusOr<drum::v1::Run> ReadStoredSamples(
    DrumClient& client, const std::string& id,
    const std::function<void(const drum::v1::Sample&)>& on_sample);

// A run's stored samples as the CSV `drumsim export` prints (header row, every
// sample in index order; the columns of samples.csv, then run_id and
// build_version, the same on every row) to `out`; returns the run's final record.
StatusOr<drum::v1::Run> WriteStoredSamplesCsv(DrumClient& client, const std::string& id,
                                              std::FILE* out);

inline int ExitCodeForRun(drum::v1::RunState state) {
  switch (state) {
    case drum::v1::RUN_STATE_SUCCEEDED:
      return kExitOk;
    case drum::v1::RUN_STATE_FAILED:
      return kExitRunFailed;
    case drum::v1::RUN_STATE_CANCELLED:
      return kExitRunCancelled;
    default:
      return kExitConnection;
  }
}

// SUCCEEDED, FAILED or CANCELLED: the run (or sweep) will not change again.
inline bool IsTerminalState(drum::v1::RunState state) {
  return state == drum::v1::RUN_STATE_SUCCEEDED || state == drum::v1::RUN_STATE_FAILED ||
         state == drum::v1::RUN_STATE_CANCELLED;
}

// "SUCCEEDED" for RUN_STATE_SUCCEEDED.
inline std::string StateName(drum::v1::RunState state) {
  std::string name = drum::v1::RunState_Name(state);
  const std::string prefix = "RUN_STATE_";
  return name.rfind(prefix, 0) == 0 ? name.substr(prefix.size()) : name;
}

// --timeout: finite seconds in (0, 1e6] (nan, inf or a huge value would overflow
// the deadline and end every call at once); a violation is a usage error (exit 2)
// naming the value and range.
inline CLI::Validator TimeoutSeconds() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        size_t used = 0;
        try {
          v = std::stod(text, &used);
        } catch (const std::exception&) {
          used = 0;
        }
        if (used != text.size() || !(v > 0 && v <= 1e6)) {
          return "value " + text.substr(0, 64) + " is out of range; allowed (0, 1e6] s";
        }
        return std::string();
      },
      "SECONDS in (0, 1e6]");
}

// $NAME if set and non-empty, else "".
inline std::string EnvOr(const char* name) {
  const char* v = std::getenv(name);
  return v != nullptr ? v : "";
}

// The options every client subcommand takes; flags win over the environment.
// The token is --token, else $DRUMSIM_TOKEN, else the token file
// (DefaultTokenFilePath()), which is read only when the connection can carry
// it (TLS or unix:), so a token file never breaks plain loopback use; an
// explicit token over plain TCP is refused by DrumClient with a clear error.
struct Common {
  std::string server;
  double timeout = 10;
  std::string ca, cert, key, token;
  DrumClient::Options ClientOptions() const {
    DrumClient::Options o;
    o.server = server.empty() ? DefaultServerAddress() : server;
    NoteServerAddress(o.server, !server.empty()                    ? "--server"
                                : !EnvOr("DRUMSIM_SERVER").empty() ? "$DRUMSIM_SERVER"
                                                                   : "the default");
    o.timeout_seconds = timeout;
    o.ca_file = ca.empty() ? EnvOr("DRUMSIM_CA") : ca;
    o.cert_file = cert.empty() ? EnvOr("DRUMSIM_CERT") : cert;
    o.key_file = key.empty() ? EnvOr("DRUMSIM_KEY") : key;
    o.token = token.empty() ? EnvOr("DRUMSIM_TOKEN") : token;
    if (o.token.empty() && (!o.ca_file.empty() || o.server.rfind("unix:", 0) == 0)) {
      std::string warning;
      o.token = ReadTokenFile(DefaultTokenFilePath(), &warning);
      if (!warning.empty()) std::fprintf(stderr, "drumsim: warning: %s\n", warning.c_str());
    }
    return o;
  }
};

// `request_timeout` false: the command defines its own --timeout (`wait`).
inline void AddCommon(CLI::App* sub, const std::shared_ptr<Common>& c,
                      bool request_timeout = true) {
  sub->add_option("--server", c->server,
                  "drumsimd address (default: $DRUMSIM_SERVER, else 127.0.0.1:50051)");
  if (request_timeout) {
    sub->add_option("--timeout", c->timeout, "deadline of each request in seconds (default 10)")
        ->check(TimeoutSeconds());
  }
  sub->add_option("--ca", c->ca,
                  "PEM CA file: connect with TLS, verifying drumsimd (default: $DRUMSIM_CA)");
  sub->add_option("--cert", c->cert,
                  "PEM client certificate for mutual TLS (default: $DRUMSIM_CERT)");
  sub->add_option("--key", c->key, "PEM private key of --cert (default: $DRUMSIM_KEY)");
  sub->add_option(
      "--token", c->token,
      "bearer token (default: $DRUMSIM_TOKEN, else ${XDG_CONFIG_HOME:-~/.config}/drumsim/token "
      "over TLS or unix:); needs --ca or a unix: --server");
}

}  // namespace drum::client

#endif  // DRUM_CLIENT_SERVICE_CLI_H_
