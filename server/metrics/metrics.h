// drumsimd's Prometheus metrics (`drumsimd --metrics-listen HOST:PORT`,
// docs/service.md "Metrics"): the text exposition format at /metrics, names by
// Prometheus' conventions (prefix drumsim_, counters end in _total, durations
// in _seconds).
//
// DaemonMetrics holds what the daemon's parts count as it happens (RPCs by
// method and code and their latency, open streams, worker processes, samples
// stored, particle-steps); the store's state (runs by state, the queue, the
// running attempts, the store's size) is read at each scrape by the collector
// the daemon gives MetricsServer.
//
// Thread-safety: DaemonMetrics is safe from any thread (one mutex for the
// labelled series, atomics for the plain counters); MetricsServer serves on its
// own threads and calls the collector from them.
#ifndef DRUM_SERVER_METRICS_METRICS_H_
#define DRUM_SERVER_METRICS_METRICS_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <utility>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"

namespace httplib {
class Server;
}

namespace drum::server {

class DaemonMetrics {
 public:
  // The daemon's one instance.
  static DaemonMetrics& Get();

  // An RPC's status was sent: `method` is the short name ("CreateRun"), `code`
  // gRPC's code name ("OK", "NOT_FOUND").
  void RpcFinished(std::string_view method, std::string_view code, double seconds);
  // A server-streaming or bidirectional call opened / closed.
  void StreamOpened(std::string_view method);
  void StreamClosed(std::string_view method);
  void WorkerStarted() { workers_started_.fetch_add(1, std::memory_order_relaxed); }
  // A worker process that could not start, or ended by a signal or a non-zero code.
  void WorkerFailed() { workers_failed_.fetch_add(1, std::memory_order_relaxed); }
  void SamplesStored(int64_t n) { samples_stored_.fetch_add(n, std::memory_order_relaxed); }
  void ParticleSteps(int64_t n) { particle_steps_.fetch_add(n, std::memory_order_relaxed); }

  // The counted series in the exposition format.
  std::string Render();

  // The upper bounds (s) of the latency histogram's buckets (+Inf implied).
  static const std::vector<double>& LatencyBuckets();

 private:
  struct Histogram {
    std::vector<int64_t> buckets;  // cumulative counts are formed when rendering
    int64_t count = 0;
    double sum = 0;
  };
  Mutex mu_;
  std::map<std::pair<std::string, std::string>, int64_t> rpcs_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, Histogram> latency_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int64_t> open_streams_ ABSL_GUARDED_BY(mu_);
  std::atomic<int64_t> workers_started_{0}, workers_failed_{0};
  std::atomic<int64_t> samples_stored_{0}, particle_steps_{0};
};

// What a scrape reads from the store.
struct StoreGauges {
  std::map<std::string, int64_t> runs_by_state;  // "queued", "running", ... (every state)
  std::string executor;                          // "local" or "slurm"
  int64_t store_bytes = 0;                       // the SQLite file with its -wal and -shm
};
// The gauges in the exposition format.
std::string RenderStoreGauges(const StoreGauges& gauges);

// Serves GET /metrics on `listen` (HOST:PORT; HTTPS with a certificate and key),
// each answer RenderStoreGauges(collect()) + DaemonMetrics::Get().Render().
class MetricsServer {
 public:
  using Collector = std::function<StatusOr<StoreGauges>()>;
  MetricsServer();
  ~MetricsServer();  // stops serving
  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;

  // UNAVAILABLE if it cannot listen there, INVALID_ARGUMENT for a malformed
  // address or an unusable certificate.
  Status Start(const std::string& listen, const std::string& tls_cert, const std::string& tls_key,
               Collector collect);
  int port() const { return port_; }

 private:
  std::unique_ptr<httplib::Server> server_;
  std::thread thread_;
  int port_ = 0;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_METRICS_METRICS_H_
