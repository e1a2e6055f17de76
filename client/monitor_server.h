// `drumsim monitor` (docs/monitor.md): a gateway on the user's side, in the
// way of `kubectl proxy`, that talks gRPC to drumsimd and serves the browser
// the monitor's pages (client/monitor_web/, built in) and a JSON API under
// /api/v1/ (the proto's JSON mapping), with live data as Server-Sent Events.
//
// Identity: on a loopback --listen the monitor calls the daemon as the user who
// started it (--token, $DRUMSIM_TOKEN or the token file, like every command).
// With sign-in (implied by a non-loopback --listen) each browser signs in with
// its own token, which the monitor keeps in memory for that session and
// forwards on that session's calls; it never substitutes its own. A
// non-loopback --listen needs TLS (--tls-cert, --tls-key) unless --insecure.
//
// Cross-site protection: the session cookie is HttpOnly, SameSite=Strict (and
// Secure with TLS); every state-changing request (POST, DELETE) must carry the
// session's CSRF token in the X-Drumsim-CSRF header and, when the browser sends
// one, an Origin equal to the page's; on a loopback listener without sign-in
// the Host header must name a loopback host (no DNS rebinding).
#ifndef DRUM_CLIENT_MONITOR_SERVER_H_
#define DRUM_CLIENT_MONITOR_SERVER_H_

#include <string>

#include "base/status.h"
#include "client/drum_client.h"

namespace drum::client {

struct MonitorOptions {
  std::string listen = "127.0.0.1:8080";  // HOST:PORT; port 0: any free port
  std::string tls_cert, tls_key;          // PEM files: serve HTTPS
  bool insecure = false;                  // allow a non-loopback listen without TLS
  bool sign_in = false;  // every browser signs in with its token (implied off loopback)
  // The daemon and the monitor's own identity (used without sign-in; with
  // sign-in only the transport options: each session has its own token).
  DrumClient::Options client;
  std::string port_file;  // "" or a file that receives the bound port
};

// INVALID_ARGUMENT naming the flag: a malformed --listen, half of a TLS pair,
// or a non-loopback --listen without TLS and without --insecure. Sets
// options->sign_in for a non-loopback listen.
Status CheckMonitorOptions(MonitorOptions* options);

// "127.0.0.1:8080" -> true; false for other hosts (an IPv4 in 127/8, ::1 and
// localhost are loopback).
bool IsLoopbackListen(const std::string& listen);

// Serves until the process is stopped; returns only when the listener could not
// be set up (the status says why).
Status RunMonitor(const MonitorOptions& options);

}  // namespace drum::client

#endif  // DRUM_CLIENT_MONITOR_SERVER_H_
