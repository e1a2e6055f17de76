// `drumsim bench price`: what the study's full protocol costs on this machine
// and on a cluster, from throughput measured here in the same invocation
// (docs/performance.md, "What the study costs"). The protocol: the 11 forcings of the study's Table
// 2 (the
// `--preset paper` sweep's forcings a-k) at Omega = 1, 2, ..., 10 rpm, two whole
// drum turns per run at dt = 1e-5 s (the study's t_c/50), SEEDS beds, 4500
// grains; one shared settled bed per seed. Prints figures; never passes or fails.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <thread>
#include <vector>

#include "client/commands.h"
#include "client/scene_input.h"
#include "engine/run_scene.h"
#include "engine/scene.h"

namespace drum::client {

namespace {

constexpr int kStudyForcings = 11;  // Table 2, a-k
constexpr int kStudySpeeds = 10;    // 1, 2, ..., 10 rpm
constexpr double kStudyDt = 1e-5;   // s

struct PriceArgs {
  int64_t steps = 5000;  // timed steps per throughput measurement
  int seeds = 2;
  std::vector<int> cluster_cores{16, 64, 256};
  std::string bed_cache = DefaultBedCache();
};

// Particle-steps per wall second of `engines` paper-scene engines running at
// once (`threads_per_engine` threads each), summed; 0 on failure.
double MeasureThroughput(const PriceArgs& args, engine::Precision precision, int engines,
                         int threads_per_engine = 1) {
  engine::Scene s = engine::PaperScene();
  s.precision = precision;
  s.dt = kStudyDt;
  s.duration = args.steps * s.dt;
  s.sample_interval = 0.01;
  engine::RunOptions opts;
  opts.bed_cache_dir = args.bed_cache;
  opts.threads = threads_per_engine;
  // The settled bed first (cached), so the timed runs only rotate.
  if (!engine::SettledBed(s, opts).ok()) return 0;
  std::vector<double> rate(engines, 0.0);
  std::vector<std::thread> threads;
  for (int e = 0; e < engines; ++e) {
    threads.emplace_back([&, e] {
      engine::RunOutcome out = engine::RunScene(s, opts, {});
      if (out.status.ok() && out.summary.wall_seconds > 0) {
        rate[e] =
            static_cast<double>(s.particle_count) * out.summary.steps / out.summary.wall_seconds;
      }
    });
  }
  for (auto& t : threads) t.join();
  double sum = 0;
  for (double r : rate) sum += (r > 0 ? r : std::nan(""));
  return std::isfinite(sum) ? sum : 0;
}

int RunPrice(const PriceArgs& args) {
  const engine::Scene paper = engine::PaperScene();
  const double n = static_cast<double>(paper.particle_count);
  double steps_per_forcing = 0;  // two turns at each speed
  for (int rpm = 1; rpm <= kStudySpeeds; ++rpm) steps_per_forcing += 2 * 60.0 / rpm / kStudyDt;
  const double runs = static_cast<double>(kStudyForcings) * kStudySpeeds * args.seeds;
  const double rotating = n * steps_per_forcing * kStudyForcings * args.seeds;
  const double settling = n * (paper.settle_max_time / kStudyDt) * args.seeds;  // upper bound
  const double total = rotating + settling;
  std::printf(
      "The study's protocol: %d forcings x Omega = 1..%d rpm x %d seeds = %.0f runs,\n"
      "two turns each at dt = %g s, %lld grains: %.4g particle-steps rotating\n"
      "+ at most %.3g settling (one shared bed per seed) = %.4g in all\n\n",
      kStudyForcings, kStudySpeeds, args.seeds, runs, kStudyDt,
      static_cast<long long>(paper.particle_count), rotating, settling, total);
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  std::printf("measuring (paper scene, %lld steps per engine) ...\n",
              static_cast<long long>(args.steps));
  std::fflush(stdout);
  std::printf("\n%-60s %14s %10s\n", "configuration", "p-steps/s", "hours");
  for (engine::Precision precision : {engine::Precision::kDouble, engine::Precision::kMixed}) {
    const char* name = precision == engine::Precision::kDouble ? "double" : "mixed";
    const double one = MeasureThroughput(args, precision, 1);
    const double all =
        cores > 1 ? MeasureThroughput(args, precision, static_cast<int>(cores)) : one;
    const double team =
        cores > 1 ? MeasureThroughput(args, precision, 1, static_cast<int>(cores)) : one;
    if (!(one > 0) || !(all > 0) || !(team > 0)) {
      std::fprintf(stderr, "drumsim bench price: the throughput measurement failed\n");
      return 3;
    }
    char label[128];
    std::snprintf(label, sizeof label, "%s: one engine, one thread (a single worker)", name);
    std::printf("%-60s %14.4g %10.1f\n", label, one, total / one / 3600);
    std::snprintf(label, sizeof label, "%s: one engine, %u threads (--threads-per-run %u)", name,
                  cores, cores);
    std::printf("%-60s %14.4g %10.1f\n", label, team, total / team / 3600);
    std::snprintf(label, sizeof label, "%s: this machine, local pool: %u workers x 1 thread", name,
                  cores);
    std::printf("%-60s %14.4g %10.1f\n", label, all, total / all / 3600);
    for (int c : args.cluster_cores) {
      // One run per core, each at the single-engine rate measured here; the
      // runs are independent (no communication), so the pool scales until a
      // core has no run left (the last wave is counted whole).
      const double waves = std::ceil(runs / c);
      const double per_run = total / runs / one;  // s, the mean run
      std::snprintf(label, sizeof label, "%s: cluster of %d cores (1 run per core, %.0f waves)",
                    name, c, waves);
      std::printf("%-60s %14.4g %10.2f\n", label, one * std::min<double>(c, runs),
                  waves * per_run / 3600);
    }
    std::fflush(stdout);
  }
  std::printf(
      "\n(Measured in this invocation; any thread count gives the same results. Mixed:\n"
      "numerics.precision = \"mixed\", whose error against double is `drumsim bench\n"
      "accuracy --precision`. A cluster row assumes its cores run as fast as this\n"
      "machine's and counts each wave at the mean run's length.)\n");
  return 0;
}

}  // namespace

void AddBenchPriceCommand(CLI::App* bench, int* exit_code) {
  auto args = std::make_shared<PriceArgs>();
  CLI::App* price = bench->add_subcommand(
      "price",
      "What the study's full protocol (11 forcings x 1..10 rpm x seeds, two turns at dt = "
      "1e-5 s) costs here and on a cluster, from throughput measured now");
  price->add_option("--steps", args->steps, "Timed steps per measurement (default 5000)")
      ->check(CLI::Range(int64_t{100}, int64_t{10000000}));
  price->add_option("--seeds", args->seeds, "Independently filled beds per point (default 2)")
      ->check(CLI::Range(1, 100));
  price->add_option("--cluster-cores", args->cluster_cores, "Cluster sizes (default 16 64 256)")
      ->take_all()
      ->check(CLI::Range(1, 1000000));
  price->add_option("--bed-cache", args->bed_cache, "Directory of cached settled beds");
  price->callback([args, exit_code] { *exit_code = RunPrice(*args); });
}

}  // namespace drum::client
