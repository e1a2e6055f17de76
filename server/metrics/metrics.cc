#include "server/metrics/metrics.h"

#include <httplib.h>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace drum::server {

namespace {

// A label value with \, " and newlines escaped as the format asks.
std::string Escaped(std::string_view v) {
  std::string out;
  for (char c : v) {
    if (c == '\\' || c == '"') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out;
}

std::string Number(double v) {
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void Header(std::ostringstream& os, const char* name, const char* type, const char* help) {
  os << "# HELP " << name << " " << help << "\n# TYPE " << name << " " << type << "\n";
}

}  // namespace

DaemonMetrics& DaemonMetrics::Get() {
  static DaemonMetrics* metrics = new DaemonMetrics();
  return *metrics;
}

const std::vector<double>& DaemonMetrics::LatencyBuckets() {
  static const std::vector<double> buckets = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05,
                                              0.1,    0.25,  0.5,    1,     2.5,  5,     10,
                                              30,     60,    300,    1800,  3600};
  return buckets;
}

void DaemonMetrics::RpcFinished(std::string_view method, std::string_view code, double seconds) {
  MutexLock lock(mu_);
  ++rpcs_[{std::string(method), std::string(code)}];
  Histogram& h = latency_[std::string(method)];
  const std::vector<double>& bounds = LatencyBuckets();
  if (h.buckets.empty()) h.buckets.assign(bounds.size(), 0);
  for (size_t i = 0; i < bounds.size(); ++i) {
    if (seconds <= bounds[i]) {
      ++h.buckets[i];
      break;
    }
  }
  ++h.count;
  h.sum += seconds;
}

void DaemonMetrics::StreamOpened(std::string_view method) {
  MutexLock lock(mu_);
  ++open_streams_[std::string(method)];
}

void DaemonMetrics::StreamClosed(std::string_view method) {
  MutexLock lock(mu_);
  --open_streams_[std::string(method)];
}

std::string DaemonMetrics::Render() {
  std::ostringstream os;
  MutexLock lock(mu_);
  Header(os, "drumsim_rpcs_total", "counter", "RPCs answered, by method and gRPC status code.");
  for (const auto& [key, n] : rpcs_) {
    os << "drumsim_rpcs_total{method=\"" << Escaped(key.first) << "\",code=\""
       << Escaped(key.second) << "\"} " << n << "\n";
  }
  Header(os, "drumsim_rpc_duration_seconds", "histogram",
         "Time from an RPC's start to its status, by method (streams: their whole life).");
  const std::vector<double>& bounds = LatencyBuckets();
  for (const auto& [method, h] : latency_) {
    int64_t cumulative = 0;
    for (size_t i = 0; i < bounds.size(); ++i) {
      cumulative += h.buckets[i];
      os << "drumsim_rpc_duration_seconds_bucket{method=\"" << Escaped(method) << "\",le=\""
         << Number(bounds[i]) << "\"} " << cumulative << "\n";
    }
    os << "drumsim_rpc_duration_seconds_bucket{method=\"" << Escaped(method) << "\",le=\"+Inf\"} "
       << h.count << "\n";
    os << "drumsim_rpc_duration_seconds_sum{method=\"" << Escaped(method) << "\"} " << Number(h.sum)
       << "\n";
    os << "drumsim_rpc_duration_seconds_count{method=\"" << Escaped(method) << "\"} " << h.count
       << "\n";
  }
  Header(os, "drumsim_open_streams", "gauge",
         "Streaming calls open now (WatchRun, WatchSweep, Health/Watch, workers), by method.");
  for (const auto& [method, n] : open_streams_) {
    os << "drumsim_open_streams{method=\"" << Escaped(method) << "\"} " << n << "\n";
  }
  Header(os, "drumsim_worker_processes_started_total", "counter",
         "Worker processes the local executor started.");
  os << "drumsim_worker_processes_started_total " << workers_started_.load() << "\n";
  Header(os, "drumsim_worker_processes_failed_total", "counter",
         "Worker processes that could not start or ended by a signal or a non-zero exit code.");
  os << "drumsim_worker_processes_failed_total " << workers_failed_.load() << "\n";
  Header(os, "drumsim_samples_stored_total", "counter", "Samples written to the store.");
  os << "drumsim_samples_stored_total " << samples_stored_.load() << "\n";
  Header(os, "drumsim_particle_steps_total", "counter",
         "Particle-steps (particles x settling and rotating steps) of the attempts that ended "
         "with a summary.");
  os << "drumsim_particle_steps_total " << particle_steps_.load() << "\n";
  return os.str();
}

std::string RenderStoreGauges(const StoreGauges& g) {
  std::ostringstream os;
  Header(os, "drumsim_runs", "gauge", "Runs in the store, by state.");
  for (const auto& [state, n] : g.runs_by_state) {
    os << "drumsim_runs{state=\"" << Escaped(state) << "\"} " << n << "\n";
  }
  auto count = [&](const char* state) {
    auto it = g.runs_by_state.find(state);
    return it == g.runs_by_state.end() ? int64_t{0} : it->second;
  };
  Header(os, "drumsim_queue_length", "gauge", "Runs waiting for a worker (QUEUED).");
  os << "drumsim_queue_length " << count("queued") << "\n";
  Header(os, "drumsim_running_attempts", "gauge", "Attempts running now, by executor.");
  os << "drumsim_running_attempts{executor=\"" << Escaped(g.executor) << "\"} " << count("running")
     << "\n";
  Header(os, "drumsim_store_size_bytes", "gauge",
         "Size of the SQLite store on disk (with its -wal and -shm files).");
  os << "drumsim_store_size_bytes " << g.store_bytes << "\n";
  return os.str();
}

MetricsServer::MetricsServer() = default;

MetricsServer::~MetricsServer() {
  if (server_) server_->stop();
  if (thread_.joinable()) thread_.join();
}

Status MetricsServer::Start(const std::string& listen, const std::string& tls_cert,
                            const std::string& tls_key, Collector collect) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    return Status::InvalidArgument("metrics_listen " + listen + ": expected HOST:PORT");
  }
  std::string host = listen.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') {
    host = host.substr(1, host.size() - 2);
  }
  int port = 0;
  try {
    port = std::stoi(listen.substr(colon + 1));
  } catch (const std::exception&) {
    return Status::InvalidArgument("metrics_listen " + listen + ": expected HOST:PORT");
  }
  if (!tls_cert.empty()) {
    auto tls = std::make_unique<httplib::SSLServer>(tls_cert.c_str(), tls_key.c_str());
    if (!tls->is_valid()) {
      return Status::InvalidArgument("metrics_listen: --tls-cert/--tls-key are not usable");
    }
    server_ = std::move(tls);
  } else {
    server_ = std::make_unique<httplib::Server>();
  }
  server_->new_task_queue = [] { return new httplib::ThreadPool(2); };
  server_->Get("/metrics", [collect](const httplib::Request&, httplib::Response& res) {
    StatusOr<StoreGauges> gauges = collect();
    if (!gauges.ok()) {
      res.status = 503;
      res.set_content("store: " + gauges.status().message() + "\n", "text/plain");
      return;
    }
    res.set_content(RenderStoreGauges(*gauges) + DaemonMetrics::Get().Render(),
                    "text/plain; version=0.0.4; charset=utf-8");
  });
  port_ =
      port == 0 ? server_->bind_to_any_port(host) : (server_->bind_to_port(host, port) ? port : -1);
  if (port_ <= 0) {
    return Status::Unavailable("metrics_listen " + listen + ": cannot listen there (in use?)");
  }
  thread_ = std::thread([this] { server_->listen_after_bind(); });
  return Status::Ok();
}

}  // namespace drum::server
