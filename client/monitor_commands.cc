// `drumsim monitor` (docs/monitor.md, docs/cli.md): the browser monitor of a
// drumsimd, served by client/monitor_server.h.
#include <csignal>
#include <memory>

#include "client/commands.h"
#include "client/monitor_server.h"
#include "client/service_cli.h"

namespace drum::client {

void AddMonitorCommands(CLI::App& app, int* exit_code) {
  auto common = std::make_shared<Common>();
  auto options = std::make_shared<MonitorOptions>();
  CLI::App* sub = app.add_subcommand(
      "monitor",
      "serve a browser monitor of drumsimd (runs, live K(t), sweeps, Fig. 3b, the daemon) and "
      "its JSON API under /api/v1/");
  AddCommon(sub, common);
  sub->add_option("--listen", options->listen,
                  "HOST:PORT to serve the page on (default 127.0.0.1:8080; port 0: any free one)");
  sub->add_option("--tls-cert", options->tls_cert, "PEM certificate: serve HTTPS");
  sub->add_option("--tls-key", options->tls_key, "PEM private key of --tls-cert");
  sub->add_flag("--insecure", options->insecure,
                "allow a non-loopback --listen without TLS (browsers still sign in)");
  sub->add_flag("--sign-in", options->sign_in,
                "every browser signs in with its own drumsim token (always so off loopback)");
  sub->add_option("--port-file", options->port_file, "write the bound port to this file");
  sub->callback([common, options, exit_code] {
    options->client = common->ClientOptions();
    if (Status s = CheckMonitorOptions(options.get()); !s.ok()) {
      *exit_code = Fail(s);
      return;
    }
    std::signal(SIGPIPE, SIG_IGN);
    *exit_code = Fail(RunMonitor(*options));
  });
}

}  // namespace drum::client
