// `drumsim bench price`: what the study's full protocol costs on this machine
// and on a cluster, from throughput measured here in the same invocation
// (docs/performance.md, "What the study costs"). The protocol: the 11 forcings of the study's Table
// 2 (the
// `--preset paper` sweep's forcings a-k) at Omega = 1, 2, ..., 10 rpm, two whole
// drum turns per run at dt = 1e-5 s (the study's t_c/50), SEEDS beds, 4500
// grains; one shared settled bed per seed. With --decided-runs it also reads a
// daemon's finished runs under `time.stop = "decided"` and its sweeps refined
// with `--refine onset`, and prices the protocol with the savings they measured.
// Prints figures; never passes or fails.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <thread>
#include <vector>

#include "client/commands.h"
#include "client/scene_input.h"
#include "client/service_cli.h"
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
  // ListRuns name filter of the decided runs to measure the stop rule's saving
  // on ("" = ask no daemon); the daemon: the service options.
  std::string decided_runs;
  std::shared_ptr<Common> service = std::make_shared<Common>();
};

// What a daemon's finished work measured: the decided stops' simulated time
// against their runs' whole length, and the refined sweeps' points against a
// uniform grid at the refinement's tolerance.
struct MeasuredSavings {
  int runs_seen = 0;          // matching the filter, any state
  int runs_finished = 0;      // SUCCEEDED with a stop reason
  int runs_decided = 0;       // of those, stopped by the rule
  double simulated = 0;       // s, at the stops
  double full_length = 0;     // s, the same runs' whole lengths
  int refined_sweeps = 0;     // finished sweeps with --refine onset
  int refined_points = 0;     // their points
  double uniform_points = 0;  // a grid at their tolerance over their speed range
  // The fraction of the rotating particle-steps the stop rule saved (0 if none measured).
  double StopSaving() const { return full_length > 0 ? 1 - simulated / full_length : 0; }
  double OnsetSaving() const {
    return uniform_points > 0 ? 1 - refined_points / uniform_points : 0;
  }
};

StatusOr<MeasuredSavings> ReadSavings(const PriceArgs& args) {
  DrumClient client(args.service->ClientOptions());
  MeasuredSavings m;
  drum::v1::ListRunsRequest request;
  request.set_name(args.decided_runs);
  request.set_view(drum::v1::RUN_VIEW_FULL);  // the scene: the run's whole length
  request.set_page_size(1000);
  for (;;) {
    StatusOr<drum::v1::ListRunsResponse> page = client.ListRuns(request);
    if (!page.ok()) return page.status();
    for (const drum::v1::Run& run : page->runs()) {
      ++m.runs_seen;
      if (run.state() != drum::v1::RUN_STATE_SUCCEEDED || run.summary().stop_reason().empty())
        continue;
      StatusOr<engine::Scene> scene = engine::SceneFromJsonText(run.scene_json());
      if (!scene.ok()) continue;
      const double length = scene->RunDuration();
      const bool decided = run.summary().stop_reason() == "decided";
      ++m.runs_finished;
      m.runs_decided += decided ? 1 : 0;
      m.full_length += length;
      m.simulated += decided ? std::min(run.summary().stop_time(), length) : length;
    }
    if (page->next_page_token().empty()) break;
    request.set_page_token(page->next_page_token());
  }
  drum::v1::ListSweepsRequest sweeps;
  sweeps.set_page_size(1000);
  for (;;) {
    StatusOr<drum::v1::ListSweepsResponse> page = client.ListSweeps(sweeps);
    if (!page.ok()) return page.status();
    for (const drum::v1::Sweep& sweep : page->sweeps()) {
      if (sweep.refine() != "onset" || sweep.refine_tolerance_rpm() <= 0) continue;
      if (!IsTerminalState(sweep.state()) || sweep.omega_rpm_size() < 2) continue;
      const auto [lo, hi] = std::minmax_element(sweep.omega_rpm().begin(), sweep.omega_rpm().end());
      const double per_chain = std::floor((*hi - *lo) / sweep.refine_tolerance_rpm()) + 1;
      ++m.refined_sweeps;
      m.refined_points += sweep.points_size();
      m.uniform_points += per_chain * sweep.forcings_size() * std::max(1, sweep.seeds());
    }
    if (page->next_page_token().empty()) break;
    sweeps.set_page_token(page->next_page_token());
  }
  return m;
}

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

// The study's protocol priced in particle-steps: two turns at each speed of each
// forcing and seed, plus (at most) one settled bed per seed.
struct ProtocolCost {
  double runs = 0;
  double rotating = 0;
  double settling = 0;
  double total() const { return rotating + settling; }
};

ProtocolCost PriceProtocol(const PriceArgs& args) {
  const engine::Scene paper = engine::PaperScene();
  const double n = static_cast<double>(paper.particle_count);
  double steps_per_forcing = 0;  // two turns at each speed
  for (int rpm = 1; rpm <= kStudySpeeds; ++rpm) steps_per_forcing += 2 * 60.0 / rpm / kStudyDt;
  ProtocolCost c;
  c.runs = static_cast<double>(kStudyForcings) * kStudySpeeds * args.seeds;
  c.rotating = n * steps_per_forcing * kStudyForcings * args.seeds;
  c.settling = n * (paper.settle_max_time / kStudyDt) * args.seeds;  // upper bound
  std::printf(
      "The study's protocol: %d forcings x Omega = 1..%d rpm x %d seeds = %.0f runs,\n"
      "two turns each at dt = %g s, %lld grains: %.4g particle-steps rotating\n"
      "+ at most %.3g settling (one shared bed per seed) = %.4g in all\n\n",
      kStudyForcings, kStudySpeeds, args.seeds, c.runs, kStudyDt,
      static_cast<long long>(paper.particle_count), c.rotating, c.settling, c.total());
  return c;
}

void PrintSavings(const PriceArgs& args, const MeasuredSavings& savings) {
  std::printf(
      "Measured on the daemon (runs named '%s'): %d runs, %d finished with a stop reason "
      "(%d decided, %d at their length)",
      args.decided_runs.c_str(), savings.runs_seen, savings.runs_finished, savings.runs_decided,
      savings.runs_finished - savings.runs_decided);
  if (savings.runs_finished > 0) {
    std::printf(
        ":\n  the stop rule simulated %.4g s of their %.4g s (whole lengths): %.1f%% of the "
        "rotating particle-steps saved\n",
        savings.simulated, savings.full_length, 100 * savings.StopSaving());
  } else {
    std::printf(":\n  no finished run yet: the stop rule's saving is not measured\n");
  }
  if (savings.refined_sweeps > 0) {
    std::printf(
        "  onset refinement: %d finished refined sweeps ran %d points against %.0f for a "
        "uniform grid at their tolerance: %.1f%% of the runs saved\n",
        savings.refined_sweeps, savings.refined_points, savings.uniform_points,
        100 * savings.OnsetSaving());
  } else {
    std::printf(
        "  onset refinement: no finished sweep with --refine onset on that daemon: its saving "
        "is not measured\n");
  }
  std::printf("\n");
}

// The rows of one precision: measured throughputs and the hours of the protocol
// at each configuration. False if a measurement failed.
bool PrintPriceRows(const PriceArgs& args, engine::Precision precision, const ProtocolCost& cost,
                    const MeasuredSavings& savings, unsigned cores) {
  const double runs = cost.runs, total = cost.total();
  // The measured fraction of the rotating phase that remains (1 without a measurement);
  // the refinement's saving is not applied: the protocol above is a full grid.
  const double kept = 1 - savings.StopSaving();
  const char* name = precision == engine::Precision::kDouble ? "double" : "mixed";
  const double one = MeasureThroughput(args, precision, 1);
  const double all = cores > 1 ? MeasureThroughput(args, precision, static_cast<int>(cores)) : one;
  const double team =
      cores > 1 ? MeasureThroughput(args, precision, 1, static_cast<int>(cores)) : one;
  if (!(one > 0) || !(all > 0) || !(team > 0)) return false;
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
    std::snprintf(label, sizeof label, "%s: cluster of %d cores (1 run per core, %.0f waves)", name,
                  c, waves);
    std::printf("%-60s %14.4g %10.2f\n", label, one * std::min<double>(c, runs),
                waves * per_run / 3600);
  }
  if (savings.runs_finished > 0) {
    const double decided_total = cost.rotating * kept + cost.settling;
    std::snprintf(label, sizeof label, "%s: local pool, decided stops (measured, %d runs)", name,
                  savings.runs_finished);
    std::printf("%-60s %14.4g %10.1f\n", label, all, decided_total / all / 3600);
    for (int c : args.cluster_cores) {
      const double waves = std::ceil(runs / c);
      std::snprintf(label, sizeof label, "%s: cluster of %d cores, decided stops (measured)", name,
                    c);
      std::printf("%-60s %14.4g %10.2f\n", label, one * std::min<double>(c, runs),
                  waves * decided_total / runs / one / 3600);
    }
  }
  std::fflush(stdout);
  return true;
}

int RunPrice(const PriceArgs& args) {
  const ProtocolCost cost = PriceProtocol(args);
  MeasuredSavings savings;
  if (!args.decided_runs.empty()) {
    StatusOr<MeasuredSavings> read = ReadSavings(args);
    if (!read.ok()) {
      std::fprintf(stderr, "drumsim bench price: reading the decided runs: %s\n",
                   read.status().ToString().c_str());
      return 3;
    }
    savings = *read;
    PrintSavings(args, savings);
  }
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  std::printf("measuring (paper scene, %lld steps per engine) ...\n",
              static_cast<long long>(args.steps));
  std::fflush(stdout);
  std::printf("\n%-60s %14s %10s\n", "configuration", "p-steps/s", "hours");
  for (engine::Precision precision : {engine::Precision::kDouble, engine::Precision::kMixed}) {
    if (!PrintPriceRows(args, precision, cost, savings, cores)) {
      std::fprintf(stderr, "drumsim bench price: the throughput measurement failed\n");
      return 3;
    }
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
  price->add_option("--decided-runs", args->decided_runs,
                    "Also read the daemon's finished runs of this name (a trailing * matches a "
                    "prefix: 'fidelity-e1-*') under time.stop = decided, and its refined sweeps, "
                    "and price the protocol with the savings they measured");
  AddCommon(price, args->service);
  price->callback([args, exit_code] { *exit_code = RunPrice(*args); });
}

}  // namespace drum::client
