// drumsim-service-bench: the streaming path of drumsimd under load. For each
// watcher count it submits the same run (the paper's scene, short, with a
// dense sample interval), attaches that many WatchRun streams from index 0 at
// once, and reports the samples per second delivered to all watchers and the
// run's engine throughput (worker slowdown against the run with 0 watchers).
// Prints figures; never passes or fails on time.
#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"

namespace {

using Clock = std::chrono::steady_clock;

struct Result {
  int watchers = 0;
  double engine_particle_steps_per_second = 0;
  int64_t samples_per_watcher_min = 0;
  int64_t samples_total = 0;
  double stream_seconds = 0;  // from submit to the last watcher's end
  bool identical = true;      // every watcher got the same count
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"drumsim-service-bench: WatchRun fan-out and worker slowdown"};
  std::string server = "127.0.0.1:50051";
  std::vector<int> watcher_counts{0, 1, 10, 100};
  double duration = 0.3, sample_interval = 1e-4;
  app.add_option("--server", server, "drumsimd address");
  app.add_option("--watchers", watcher_counts, "watcher counts to measure")->take_all();
  app.add_option("--duration", duration, "s of rotation per run (time.duration)");
  app.add_option("--sample-interval", sample_interval, "s (time.sample_interval)");
  CLI11_PARSE(app, argc, argv);

  drum::client::DrumClient::Options opts;
  opts.server = server;
  drum::client::DrumClient client(opts);
  const std::string scene = "{\"time\": {\"duration\": " + std::to_string(duration) +
                            ", \"sample_interval\": " + std::to_string(sample_interval) + "}}";
  // Warm-up: settles (or loads) the paper's bed so no measured run settles.
  {
    drum::v1::CreateRunRequest req;
    req.set_scene_json("{\"time\": {\"duration\": 0.001, \"sample_interval\": 0.001}}");
    auto run = client.CreateRun(req);
    if (!run.ok()) {
      std::fprintf(stderr, "CreateRun: %s\n", run.status().ToString().c_str());
      return 1;
    }
    drum::v1::WatchRunRequest w;
    w.set_run_id(run->id());
    client.WatchRun(w, [](const drum::v1::WatchRunResponse&) { return true; });
  }
  std::vector<Result> results;
  for (int watchers : watcher_counts) {
    drum::v1::CreateRunRequest req;
    req.set_scene_json(scene);
    auto run = client.CreateRun(req);
    if (!run.ok()) {
      std::fprintf(stderr, "CreateRun: %s\n", run.status().ToString().c_str());
      return 1;
    }
    const auto start = Clock::now();
    std::vector<int64_t> counts(watchers, 0);
    std::vector<uint64_t> hashes(watchers,
                                 1469598103934665603ULL);  // FNV-1a over the samples' bytes
    std::vector<std::thread> threads;
    for (int w = 0; w < watchers; ++w) {
      threads.emplace_back([&, w] {
        drum::client::DrumClient::Options o;
        o.server = server;
        drum::client::DrumClient own(o);  // one channel per watcher, like separate users
        drum::v1::WatchRunRequest wr;
        wr.set_run_id(run->id());
        own.WatchRun(wr, [&](const drum::v1::WatchRunResponse& ev) {
          if (ev.has_sample()) {
            ++counts[w];
            for (unsigned char c : ev.sample().SerializeAsString()) {
              hashes[w] ^= c;
              hashes[w] *= 1099511628211ULL;
            }
          }
          return true;
        });
      });
    }
    for (auto& t : threads) t.join();
    // With no watcher, poll until the run ends.
    drum::v1::Run final_run;
    while (true) {
      auto r = client.GetRun(run->id());
      if (!r.ok()) return 1;
      final_run = *r;
      if (final_run.state() >= drum::v1::RUN_STATE_SUCCEEDED) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    Result res;
    res.watchers = watchers;
    res.stream_seconds = std::chrono::duration<double>(Clock::now() - start).count();
    res.engine_particle_steps_per_second = final_run.summary().particle_steps_per_second();
    res.samples_per_watcher_min = watchers ? counts[0] : 0;
    for (int64_t c : counts) {
      res.samples_total += c;
      res.samples_per_watcher_min = std::min(res.samples_per_watcher_min, c);
      res.identical = res.identical && c == counts[0];
    }
    for (uint64_t h : hashes) res.identical = res.identical && h == hashes[0];
    results.push_back(res);
    std::fprintf(stderr, "  %d watchers done (%s)\n", watchers,
                 drum::v1::RunState_Name(final_run.state()).c_str());
  }
  const double base = results.empty() ? 0 : results[0].engine_particle_steps_per_second;
  std::printf(
      "| watchers | engine particle-steps/s | worker slowdown vs first row | samples delivered "
      "(all watchers) | samples/s delivered | every watcher got the identical sequence |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const Result& r : results) {
    std::printf("| %d | %.4g | %+.1f%% | %lld | %.4g | %s |\n", r.watchers,
                r.engine_particle_steps_per_second,
                base > 0 ? 100.0 * (base - r.engine_particle_steps_per_second) / base : 0.0,
                static_cast<long long>(r.samples_total), r.samples_total / r.stream_seconds,
                r.watchers == 0 ? "-" : (r.identical ? "yes" : "NO"));
  }
  return 0;
}
