// drumsim run | scene defaults|check | bench: the local, daemon-less path through the
// engine. Errors and exit codes: client/cli_errors.h.
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>

#include "client/bench_precision.h"
#include "client/cli_errors.h"
#include "client/commands.h"
#include "client/live_view.h"
#include "client/sample_csv.h"
#include "client/scene_input.h"
#include "convert/summary_conversion.h"
#include "engine/contact_probe.h"
#include "engine/cost_limits.h"
#include "engine/filling.h"
#include "engine/particle_csv.h"
#include "engine/run_scene.h"
#include "engine/scene.h"
#include "engine/simulation.h"

namespace drum::client {

namespace {

std::atomic<bool> g_interrupted{false};
std::atomic<bool> g_checkpoint_and_stop{false};
bool g_checkpointing = false;  // set before the handler is installed
void OnSigint(int) {
  if (g_checkpointing) g_checkpoint_and_stop.store(true, std::memory_order_relaxed);
  g_interrupted.store(true, std::memory_order_release);
}

struct RunArgs {
  std::string scene_file;
  std::vector<std::string> overrides;
  std::string preset;  // "" or "study" (LoadSceneJson)
  std::string out_dir = "drumsim-out";
  std::string bed_cache = DefaultBedCache();
  bool no_cache = false;
  bool dt_study = false;
  std::string checkpoint;                 // resume from / write checkpoints to this file
  double checkpoint_interval = 60;        // wall s between periodic checkpoints
  int threads = 1;                        // threads sharing each step (same bits for any)
  std::string snapshot_format = "ascii";  // ParaView snapshots: ascii | binary
  bool no_snapshot_drum = false;          // no drum part beside the grains
  // drumsimd's defaults (engine/cost_limits.h); --max-* flags raise them.
  engine::CostLimits limits;
};

Status WriteOutputs(const RunArgs& args, const engine::Scene& scene,
                    const engine::RunOutcome& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(args.out_dir, ec);
  if (ec) return FileError("--out " + args.out_dir + ": " + ec.message());
  {
    std::ofstream f(args.out_dir + "/samples.csv");
    f << SampleCsvHeader() << '\n';
    for (const auto& s : out.samples) f << SampleRow(s) << '\n';
    if (!f) return FileError("cannot write " + args.out_dir + "/samples.csv");
  }
  if (Status st = engine::WriteParticlesCsv(args.out_dir + "/particles.csv", out.final_state);
      !st.ok()) {
    return FileError(st.message());
  }
  // drum.v1.RunSummary (convert/summary_conversion.h), plus the run's own fields
  // (Run.state, failure_reason and the resolved scene in the service).
  nlohmann::json j = SummaryToJson(SummaryToProto(scene, out.summary));
  j["status"] = out.status.ok() ? "SUCCEEDED" : StatusCodeName(out.status.code());
  if (!out.status.ok()) j["failure_reason"] = out.status.message();
  j["scene"] = engine::SceneToJson(scene);
  std::ofstream f(args.out_dir + "/summary.json");
  f << j.dump(2) << '\n';
  if (!f) return FileError("cannot write " + args.out_dir + "/summary.json");
  return Status::Ok();
}

int RunDtStudy(const engine::Scene& scene, const std::string& bed_cache);

int RunLocal(const RunArgs& args) {
  StatusOr<nlohmann::json> sj = LoadSceneJson(args.scene_file, args.overrides, args.preset);
  if (!sj.ok()) {
    return Fail(sj.status());
  }
  StatusOr<engine::Scene> scene = engine::SceneFromJson(*sj);
  if (!scene.ok()) {
    return FailUsage("invalid scene: " + scene.status().message());
  }
  if (Status cost = engine::CheckSceneCost(*scene, args.limits, "drumsim run"); !cost.ok()) {
    return Fail(cost);  // RESOURCE_EXHAUSTED: refused, exit 6
  }
  if (args.dt_study) return RunDtStudy(*scene, args.bed_cache);
  const bool tty = isatty(STDERR_FILENO);
  engine::RunOptions opts;
  opts.bed_cache_dir = args.no_cache ? "" : args.bed_cache;
  opts.snapshot_dir = args.out_dir + "/snapshots";
  opts.snapshot_format =
      args.snapshot_format == "binary" ? engine::VtkFormat::kBinary : engine::VtkFormat::kAscii;
  opts.snapshot_drum = !args.no_snapshot_drum;
  opts.threads = args.threads;
  opts.progress_interval = tty ? 0.25 : 2.0;
  opts.checkpoint_path = args.checkpoint;
  opts.checkpoint_interval = args.checkpoint_interval;
  engine::RunCallbacks cb;
  cb.cancel = &g_interrupted;
  g_checkpointing = !args.checkpoint.empty();
  cb.checkpoint_and_stop = &g_checkpoint_and_stop;
  std::signal(SIGINT, OnSigint);
  std::signal(SIGTERM, OnSigint);
  // The live view `drumsim watch` draws too (client/live_view.h), on stderr.
  LiveView view(stderr, tty, "drumsim run", scene->RunDuration(), /*headers=*/true);
  cb.on_sample = [&view](const engine::Sample& s) { view.OnSample(s); };
  cb.on_progress = [&view](const engine::Progress& p) { view.OnProgress(p); };
  std::fprintf(
      stderr,
      "drumsim run: %lld particles, Omega = %.3g rpm, A = %.3g um, f = %g Hz, dt = %g s, %.3g s\n",
      static_cast<long long>(scene->ParticleCount()), scene->OmegaRpm(),
      scene->vibration_amplitude * 1e6, scene->vibration_frequency, scene->dt,
      scene->RunDuration());
  engine::RunOutcome out = engine::RunScene(*scene, opts, cb);
  view.Finish();
  if (out.summary.resumed_from_step > 0) {
    std::fprintf(stderr, "drumsim run: resumed from checkpoint %s at step %lld\n",
                 args.checkpoint.c_str(), static_cast<long long>(out.summary.resumed_from_step));
  }
  for (const auto& w : out.summary.warnings) std::fprintf(stderr, "warning: %s\n", w.c_str());
  if (out.status.code() == StatusCode::kInvalidArgument) {
    return FailUsage("invalid scene: " + out.status.message());
  }
  Status written = WriteOutputs(args, *scene, out);
  if (!written.ok()) {
    return Fail(written);
  }
  if (!out.status.ok()) {
    std::cerr << "drumsim run: run "
              << (out.status.code() == StatusCode::kCancelled ? "CANCELLED" : "FAILED") << ": "
              << out.status.message() << '\n';
    if (out.summary.checkpointed_at_stop) {
      std::cerr << "drumsim run: checkpoint written to " << args.checkpoint
                << "; the same command continues the run from there\n";
    }
    return out.status.code() == StatusCode::kCancelled ? 4 : 3;
  }
  if (!args.checkpoint.empty()) {
    std::error_code ec;
    std::filesystem::remove(args.checkpoint, ec);  // the run is complete
  }
  std::fprintf(
      stderr,
      "drumsim run: SUCCEEDED: %lld steps in %.2f s (%.3g particle-steps/s), Delta K_min = %s J; "
      "outputs in %s\n",
      static_cast<long long>(out.summary.steps), out.summary.wall_seconds,
      out.summary.particle_steps_per_second,
      out.summary.delta_k_min_valid ? engine::FormatNumber(out.summary.delta_k_min).c_str() : "n/a",
      args.out_dir.c_str());
  return 0;
}

// The paper's scene, or a larger drum of the same shape and fill.
engine::Scene BenchScene(int64_t particles) {
  engine::Scene s = engine::PaperScene();
  const double scale = std::cbrt(static_cast<double>(particles) / s.particle_count);
  s.particle_count = particles;
  s.drum_diameter *= scale;
  s.drum_length *= scale;
  return s;
}

// The paper's drum k = round(particles / 4500) times longer, with the paper's
// settled bed repeated k times along the axis and then put in the filling's
// cell order, as a settled bed of that drum would be: large beds without
// settling them (a 320000-grain bed would take hours to settle). k = 1 is the
// paper's scene. `mirrored`: every other copy is the bed's mirror image in the
// plane of a cap (x -> -x; velocities and spins mirrored with it), so at each
// seam two mirror images of the layer that rested on a cap face each other
// and press on each other as the cap pressed on them; otherwise the copies
// are translated, and at a seam one copy's cap layer faces the other's
// opposite cap layer, two packings that do not fit.
StatusOr<engine::Scene> LongBenchScene(int64_t particles, const std::string& bed_cache,
                                       bool mirrored) {
  const engine::Scene paper = engine::PaperScene();
  const int64_t k = std::max<int64_t>(
      1, std::llround(static_cast<double>(particles) / static_cast<double>(paper.particle_count)));
  engine::RunOptions opts;
  opts.bed_cache_dir = bed_cache;
  StatusOr<std::vector<engine::ParticleState>> bed = engine::SettledBed(paper, opts);
  if (!bed.ok()) return bed.status();
  engine::Scene s = paper;
  s.drum_length = paper.drum_length * static_cast<double>(k);
  std::vector<engine::ParticleState> tiled;
  tiled.reserve(bed->size() * k);
  for (int64_t c = 0; c < k; ++c) {
    const double shift =
        (static_cast<double>(c) - 0.5 * static_cast<double>(k - 1)) * paper.drum_length;
    const bool mirror = mirrored && c % 2 == 1;
    for (engine::ParticleState p : *bed) {
      if (mirror) {
        // A reflection x -> -x: positions and velocities flip x; an angular
        // velocity (a pseudovector) keeps x and flips y and z.
        p.position.x = -p.position.x;
        p.velocity.x = -p.velocity.x;
        p.angular_velocity.y = -p.angular_velocity.y;
        p.angular_velocity.z = -p.angular_velocity.z;
      }
      p.position.x += shift;
      tiled.push_back(p);
    }
  }
  s.particle_count = static_cast<int64_t>(tiled.size());
  engine::Simulation sorter(s);
  sorter.SetState(tiled);
  sorter.SortByCell();
  for (const engine::ParticleState& p : sorter.State())
    s.explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
  return s;
}

struct BenchArgs {
  std::vector<int64_t> particles{4500};
  std::vector<int> threads{1};
  std::vector<std::string> precisions{"double"};
  std::vector<double> reorder_intervals{engine::Scene().reorder_interval};
  std::vector<double> skin_fractions{engine::Scene().skin_fraction};
  std::vector<std::string> tilings{"mirrored"};  // --shape long only
  std::string shape = "scaled";
  bool shuffle = false;
  int64_t steps = 20000;
  std::string bed_cache = DefaultBedCache();
  std::string json_out;
  int load = 0;                   // busy competing processes while the rows run
  int team_backoff_period = 0;    // RunOptions::team_backoff_period (a measurement aid)
  bool no_team_governor = false;  // RunOptions::team_governed = false
};

// K processes that each keep one core busy (a loop of arithmetic), as another
// engineer's build or another run on the same machine would, until Stop()
// kills them. Bounded twice: each dies with its parent (PR_SET_PDEATHSIG) and
// after `max_seconds` (alarm) even if nobody stops it. Started before the
// engine starts any thread (fork of a single-threaded process).
class BusyLoad {
 public:
  BusyLoad(int processes, unsigned max_seconds) {
    const pid_t parent = getpid();
    for (int k = 0; k < processes; ++k) {
      const pid_t pid = fork();
      if (pid == 0) {
        prctl(PR_SET_PDEATHSIG, SIGKILL);
        if (getppid() != parent) _exit(0);  // the parent died before prctl
        alarm(max_seconds);
        volatile double x = 1.0;
        while (true) x = x * 1.0000001 + 1e-9;
      }
      if (pid > 0) children_.push_back(pid);
    }
  }
  ~BusyLoad() { Stop(); }
  BusyLoad(const BusyLoad&) = delete;
  BusyLoad& operator=(const BusyLoad&) = delete;
  int size() const { return static_cast<int>(children_.size()); }
  void Stop() {
    for (pid_t pid : children_) kill(pid, SIGKILL);
    for (pid_t pid : children_) waitpid(pid, nullptr, 0);
    children_.clear();
  }

 private:
  std::vector<pid_t> children_;
};

// Throughput of the rotating phase (settled bed, 10 rpm, A = 0.8 um, 120 Hz,
// dt = 1e-5 s): particle-steps per second and the time per step by stage.
// FNV-1a over the bytes of the final state: equal across thread counts when
// the run is bit-identical.
uint64_t StateHash(const std::vector<engine::ParticleState>& state) {
  uint64_t h = 1469598103934665603ull;
  const auto* bytes = reinterpret_cast<const unsigned char*>(state.data());
  for (size_t k = 0; k < state.size() * sizeof(engine::ParticleState); ++k) {
    h = (h ^ bytes[k]) * 1099511628211ull;
  }
  return h;
}

double Percent(long long part, long long whole) {
  return whole > 0 ? 100.0 * static_cast<double>(part) / static_cast<double>(whole) : 0.0;
}

void PrintThroughputHeader() {
  std::printf(
      "%9s %9s %7s %7s %8s %14s %9s | %8s %8s %8s %8s %8s  (ns per particle-step) %5s %9s "
      "%8s %7s %6s %6s %16s %6s %6s %6s %6s\n",
      "particles", "precision", "reorder", "threads", "steps", "p-steps/s", "ns/p-step", "neighbor",
      "pairs", "walls", "integr.", "sampling", "skin", "tiling", "rebuilds", "v_trig", "z_pair",
      "z_wall", "final-state hash", "solo%", "late%", "stalls", "alone%");
  std::printf(
      "(skin: Verlet skin / d; v_trig: mm/s, rebuilds x skin/2 over the simulated time; z_pair, "
      "z_wall: pair and wall contacts per particle at the last sample; solo%%: the team's loops "
      "the "
      "caller ran alone after a stall; late%%: shares it ran for a late helper, per team loop; "
      "alone%%: loops run alone because the team governor measured that faster)\n");
}

// The scene of one particle count and tiling, and (when a row needs it: another
// skin or --shuffle) its settled bed at the scene's own skin in *default_bed.
Status ThroughputBase(const BenchArgs& args, int64_t requested, const std::string& tiling,
                      engine::Scene* base, std::vector<engine::ParticleState>* default_bed) {
  *base = BenchScene(requested);
  if (args.shape == "long") {
    StatusOr<engine::Scene> long_scene =
        LongBenchScene(requested, args.bed_cache, tiling == "mirrored");
    if (!long_scene.ok()) return long_scene.status();
    *base = *long_scene;
  }
  // Another skin than the scene's would settle another bed (the skin is part
  // of the bed's key): every skin starts from the default skin's settled bed,
  // stored under the other skin's key in a bed cache of the bench's own.
  const bool other_skin = std::any_of(args.skin_fractions.begin(), args.skin_fractions.end(),
                                      [&](double f) { return f != base->skin_fraction; });
  if ((args.shuffle || other_skin) && base->explicit_particles.empty()) {
    engine::RunOptions opts;
    opts.bed_cache_dir = args.bed_cache;
    StatusOr<std::vector<engine::ParticleState>> bed = engine::SettledBed(*base, opts);
    if (!bed.ok()) return bed.status();
    *default_bed = std::move(*bed);
    if (args.shuffle) {
      for (const engine::ParticleState& p : *default_bed)
        base->explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
    }
  }
  if (args.shuffle) {
    // The settled bed in a random order (seeded: the same for every row), as
    // a bed is after it has flowed and mixed for long: the memory order
    // numerics.reorder_interval restores.
    std::mt19937_64 rng(20261218);
    auto& list = base->explicit_particles;
    for (size_t i = list.size(); i > 1; --i) std::swap(list[i - 1], list[rng() % i]);
  }
  return Status::Ok();
}

// One row's settings: the base scene with these numerics, run on `threads`.
struct ThroughputRow {
  std::string tiling;
  std::string precision;
  double skin = 0;
  double reorder = 0;
  int threads = 1;
};

// One row's figures as JSON (bench throughput --json).
nlohmann::json ThroughputJson(const BenchArgs& args, const ThroughputRow& row, int64_t n,
                              const engine::RunSummary& sm, double trigger_speed,
                              const engine::Sample& last, uint64_t hash, int load) {
  const double ps = static_cast<double>(n) * sm.steps;
  auto ns = [&](double seconds) { return 1e9 * seconds / ps; };
  return nlohmann::json{{"particles", n},
                        {"precision", row.precision},
                        {"reorder_interval", row.reorder},
                        {"shape", args.shape},
                        {"tiling", row.tiling},
                        {"skin_fraction", row.skin},
                        {"threads", row.threads},
                        {"steps", sm.steps},
                        {"particle_steps_per_second", ps / sm.wall_seconds},
                        {"ns_per_particle_step", ns(sm.wall_seconds)},
                        {"stages_ns",
                         {{"neighbor_search", ns(sm.profile.neighbor_search)},
                          {"pair_forces", ns(sm.profile.pair_forces)},
                          {"wall_forces", ns(sm.profile.wall_forces)},
                          {"integration", ns(sm.profile.integration)},
                          {"sampling", ns(sm.profile.sampling)}}},
                        {"rebuilds", sm.profile.rebuilds},
                        {"rebuild_trigger_speed_m_s", trigger_speed},
                        {"contacts_per_particle", last.contacts_per_particle},
                        {"wall_contacts_per_particle", last.wall_contacts_per_particle},
                        {"final_state_fnv1a", hash},
                        {"bed_from_cache", sm.bed_from_cache},
                        {"team",
                         {{"loops", sm.profile.team_loops},
                          {"shares_taken_over", sm.profile.team_taken_over},
                          {"stalls", sm.profile.team_stalls},
                          {"solo_loops", sm.profile.team_solo_loops},
                          {"alone_loops", sm.profile.team_alone_loops},
                          {"governed", !args.no_team_governor}}},
                        {"load", load}};
}

// Runs one row, prints its line and returns its JSON figures.
StatusOr<nlohmann::json> RunThroughputRow(const BenchArgs& args, const engine::Scene& base,
                                          const std::vector<engine::ParticleState>& default_bed,
                                          const ThroughputRow& row, int load) {
  const int64_t n = base.ParticleCount();
  engine::Scene s = base;
  s.skin_fraction = row.skin;
  s.precision = row.precision == "mixed" ? engine::Precision::kMixed : engine::Precision::kDouble;
  s.reorder_interval = row.reorder;
  s.vibration_floor_time = 0;  // the floor probe is analysis, not the timed loop
  s.duration = args.steps * s.dt;
  s.sample_interval = 0.01;
  engine::RunOptions opts;
  opts.bed_cache_dir = args.bed_cache;
  std::string skin_cache;
  if (s.explicit_particles.empty() && row.skin != base.skin_fraction) {
    char dir[] = "/tmp/drumsim-bench-skin-XXXXXX";
    if (mkdtemp(dir) == nullptr) return Status::Internal("mkdtemp failed");
    skin_cache = dir;
    Status saved = engine::SaveBed(skin_cache + "/bed-" + engine::BedCacheKey(s) + ".bin",
                                   default_bed, engine::BuildVersion());
    if (!saved.ok()) return saved;
    opts.bed_cache_dir = skin_cache;
  }
  opts.threads = row.threads;
  opts.team_backoff_period = args.team_backoff_period;
  opts.team_governed = !args.no_team_governor;
  // The last sample's contacts per particle: the work per particle of the
  // pair and wall stages, which differs between drums.
  engine::Sample last;
  engine::RunCallbacks cb;
  cb.on_sample = [&last](const engine::Sample& sample) { last = sample; };
  engine::RunOutcome out = engine::RunScene(s, opts, cb);
  if (!skin_cache.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(skin_cache, ec);
  }
  if (!out.status.ok()) return out.status;
  const auto& sm = out.summary;
  const double ps = static_cast<double>(n) * sm.steps;
  auto ns = [&](double seconds) { return 1e9 * seconds / ps; };
  const uint64_t hash = StateHash(out.final_state);
  // A rebuild follows a displacement of skin/2, so rebuilds x skin/2 over the
  // simulated time is the mean speed of the grain that set them off.
  const double trigger_speed = sm.profile.rebuilds * 0.5 * row.skin * s.particle_diameter /
                               (static_cast<double>(sm.steps) * s.dt);
  std::printf(
      "%9lld %9s %7.0f %7d %8lld %14.4g %9.1f | %8.1f %8.1f %8.1f %8.1f %8.1f %23s "
      "%5.3g %9s %8lld %7.1f %6.2f %6.2f %016llx %6.1f %6.1f %6lld %6.1f\n",
      static_cast<long long>(n), row.precision.c_str(), row.reorder, row.threads,
      static_cast<long long>(sm.steps), ps / sm.wall_seconds, ns(sm.wall_seconds),
      ns(sm.profile.neighbor_search), ns(sm.profile.pair_forces), ns(sm.profile.wall_forces),
      ns(sm.profile.integration), ns(sm.profile.sampling), "", row.skin, row.tiling.c_str(),
      static_cast<long long>(sm.profile.rebuilds), 1e3 * trigger_speed, last.contacts_per_particle,
      last.wall_contacts_per_particle, static_cast<unsigned long long>(hash),
      Percent(sm.profile.team_solo_loops, sm.profile.team_loops),
      Percent(sm.profile.team_taken_over, sm.profile.team_loops), sm.profile.team_stalls,
      Percent(sm.profile.team_alone_loops, sm.profile.team_loops));
  std::fflush(stdout);
  return ThroughputJson(args, row, n, sm, trigger_speed, last, hash, load);
}

// Each thread count against one thread on the same rows (the point of --load).
void PrintThreadSpeedups(const nlohmann::json& all, int load) {
  for (const auto& row : all) {
    if (row["threads"] == 1) continue;
    for (const auto& one : all) {
      if (one["threads"] == 1 && one["particles"] == row["particles"] &&
          one["precision"] == row["precision"] &&
          one["reorder_interval"] == row["reorder_interval"] &&
          one["skin_fraction"] == row["skin_fraction"] && one["tiling"] == row["tiling"]) {
        std::printf("%9lld %9s %d threads / 1 thread: %.2fx (load %d)\n",
                    static_cast<long long>(row["particles"].get<int64_t>()),
                    row["precision"].get<std::string>().c_str(), row["threads"].get<int>(),
                    row["particle_steps_per_second"].get<double>() /
                        one["particle_steps_per_second"].get<double>(),
                    load);
      }
    }
  }
}

int BenchThroughput(const BenchArgs& args) {
  nlohmann::json all = nlohmann::json::array();
  BusyLoad load(args.load, /*max_seconds=*/3600);
  if (args.load > 0) {
    std::printf("load: %d busy competing process(es) on this process's CPUs while the rows run\n",
                load.size());
  }
  PrintThroughputHeader();
  // Only the long drums are tiled; a scaled drum's row says "-".
  const std::vector<std::string> no_tiling{"-"};
  const std::vector<std::string>& tilings = args.shape == "long" ? args.tilings : no_tiling;
  for (int64_t requested : args.particles)
    for (const std::string& tiling : tilings) {
      engine::Scene base;
      std::vector<engine::ParticleState> default_bed;
      Status prepared = ThroughputBase(args, requested, tiling, &base, &default_bed);
      if (!prepared.ok()) return Fail(prepared);
      for (const std::string& precision : args.precisions)
        for (double skin : args.skin_fractions)
          for (double reorder : args.reorder_intervals)
            for (int threads : args.threads) {
              StatusOr<nlohmann::json> row =
                  RunThroughputRow(args, base, default_bed,
                                   {tiling, precision, skin, reorder, threads}, load.size());
              if (!row.ok()) return Fail(row.status());
              all.push_back(*std::move(row));
            }
    }
  load.Stop();
  PrintThreadSpeedups(all, args.load);
  if (!args.json_out.empty()) {
    std::ofstream f(args.json_out);
    f << all.dump(2) << '\n';
  }
  return 0;
}

// Mean restitution of a head-on pair collision at dt over 16 uniform contact
// phases (engine/contact_probe.h; speed 0.1 m/s each).
double MeasuredRestitution(const engine::Scene& base, double dt) {
  engine::Scene s = base;
  s.dt = dt;
  return engine::MeasurePhaseAveragedRestitution(s, 0.1, 16).mean;
}

struct AccuracyArgs {
  std::string scene_file;
  std::vector<std::string> overrides;
  std::vector<double> ratios{20, 50, 100};
  double finest_ratio = 200;
  std::string bed_cache = DefaultBedCache();
  bool precision = false;  // the mixed-precision rows instead of the dt study
  PrecisionStudyArgs precision_args;
};

// One row of the dt study: the run at dt = t_c/ratio from the settled bed.
struct DtStudyRow {
  double ratio, dt, wall, e, dkm;
  bool ok;
  std::string error;
};

// The scene at dt = t_c/ratio, started from the settled bed's particles.
engine::Scene DtStudyScene(const engine::Scene& scene,
                           const std::vector<engine::ParticleState>& bed, double ratio) {
  engine::Scene s = scene;
  s.dt = s.collision_time / ratio;
  s.explicit_particles.clear();
  for (const auto& p : bed)
    s.explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
  s.duration = scene.RunDuration();
  return s;
}

DtStudyRow RunDtStudyRow(const engine::Scene& scene, const std::vector<engine::ParticleState>& bed,
                         double ratio) {
  engine::Scene s = DtStudyScene(scene, bed, ratio);
  DtStudyRow row{ratio, s.dt, 0, 0, 0, false, ""};
  Status valid = engine::ValidateScene(s);
  if (!valid.ok()) {
    row.error = valid.message();
    return row;
  }
  row.e = MeasuredRestitution(s, s.dt);
  engine::RunOutcome out = engine::RunScene(s, {}, {});
  row.wall = out.summary.cpu_seconds;
  row.ok = out.status.ok() && out.summary.delta_k_min_valid;
  row.dkm = out.summary.delta_k_min;
  if (!out.status.ok()) row.error = out.status.ToString();
  std::fprintf(stderr, "  dt = t_c/%g done in %.1f CPU s\n", ratio, row.wall);
  return row;
}

// The chaotic noise floor: the paper's dt again with one grain moved by
// 1e-9 d. A flowing bed amplifies that; Delta K_min differences below this
// row's are not a time-step effect.
DtStudyRow RunNoiseFloorRow(const engine::Scene& scene,
                            const std::vector<engine::ParticleState>& bed) {
  engine::Scene s = DtStudyScene(scene, bed, 50);
  s.explicit_particles[0].position.x += 1e-9 * s.particle_diameter;
  engine::RunOutcome out = engine::RunScene(s, {}, {});
  DtStudyRow row{50,
                 s.dt,
                 out.summary.cpu_seconds,
                 MeasuredRestitution(s, s.dt),
                 out.summary.delta_k_min,
                 out.status.ok() && out.summary.delta_k_min_valid,
                 out.status.ok() ? "" : out.status.ToString()};
  std::fprintf(stderr, "  noise floor (t_c/50, one grain moved by 1e-9 d) done in %.1f s\n",
               row.wall);
  return row;
}

// The table: every row against the last (the finest dt); the noise floor row
// just before it.
void PrintDtStudyTable(const engine::Scene& scene, const std::vector<DtStudyRow>& rows) {
  const DtStudyRow& ref = rows.back();
  const double mgd = scene.ParticleMass() * engine::Norm(scene.gravity) * scene.particle_diameter;
  std::printf(
      "| dt | dt (s) | CPU time (s) | speed vs finest | restitution (exact %.3f) | error vs finest "
      "| Delta K_min (J) | error vs finest (J) | error / (m g d) |\n",
      scene.restitution);
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  // (m g d = one grain falling one diameter: the natural scale of Delta K_min.)
  for (const DtStudyRow& r : rows) {
    if (!r.error.empty() && !r.ok) {
      std::printf("| t_c/%g | %.3g | - | - | - | - | - | - | %s |\n", r.ratio, r.dt,
                  r.error.c_str());
      continue;
    }
    const bool floor_row = &r == &rows[rows.size() - 2];
    std::printf("| t_c/%g%s | %.3g | %.1f | %.1fx | %.5f | %+.5f | %.4g | %+.3g | %+.3g |\n",
                r.ratio,
                &r == &ref  ? " (finest)"
                : floor_row ? ", one grain moved 1e-9 d (chaos floor)"
                            : "",
                r.dt, r.wall, ref.wall / std::max(r.wall, 1e-9), r.e, r.e - ref.e, r.dkm,
                r.dkm - ref.dkm, mgd > 0 ? (r.dkm - ref.dkm) / mgd : 0.0);
  }
}

// Speed against error: the same settled bed run at dt = t_c/ratio; wall time,
// restitution error and Delta K_min error against the finest dt.
int DtStudy(const engine::Scene& scene, const AccuracyArgs& args) {
  // One bed for every dt: settled once at the scene's dt, then started from
  // explicit particles, so only the time step differs between the runs.
  engine::Scene bed_scene = scene;
  bed_scene.duration = bed_scene.dt;
  bed_scene.sample_interval = bed_scene.dt;
  engine::RunOptions opts;
  opts.bed_cache_dir = args.bed_cache;
  engine::RunOutcome bed = engine::RunScene(bed_scene, opts, {});
  if (!bed.status.ok()) {
    return Fail(Status(bed.status.code(), "settling failed: " + bed.status.message()));
  }
  std::vector<double> ratios = args.ratios;
  ratios.push_back(args.finest_ratio);
  std::vector<DtStudyRow> rows;
  std::fprintf(stderr,
               "dt study: %lld particles, Omega %.3g rpm, A %.3g um, %.3g s of rotation per dt\n",
               static_cast<long long>(scene.ParticleCount()), scene.OmegaRpm(),
               scene.vibration_amplitude * 1e6, scene.RunDuration());
  for (double ratio : ratios) rows.push_back(RunDtStudyRow(scene, bed.final_state, ratio));
  rows.insert(rows.end() - 1, RunNoiseFloorRow(scene, bed.final_state));
  PrintDtStudyTable(scene, rows);
  return 0;
}

int RunDtStudy(const engine::Scene& scene, const std::string& bed_cache) {
  AccuracyArgs acc;
  acc.bed_cache = bed_cache;
  return DtStudy(scene, acc);
}

int RunAccuracy(const AccuracyArgs& args) {
  StatusOr<nlohmann::json> sj = LoadSceneJson(args.scene_file, args.overrides);
  if (!sj.ok()) {
    return Fail(sj.status());
  }
  // Default: a 1000-grain drum of the paper's shape and fill, 2 s at 10 rpm.
  nlohmann::json base = engine::SceneToJson(BenchScene(1000));
  base["time"]["duration"] = 2.0;
  base.merge_patch(*sj);
  StatusOr<engine::Scene> scene = engine::SceneFromJson(base);
  if (!scene.ok()) {
    return FailUsage("invalid scene: " + scene.status().message());
  }
  if (args.precision) {
    PrecisionStudyArgs p = args.precision_args;
    p.bed_cache = args.bed_cache;
    return RunPrecisionStudy(*scene, p);
  }
  return DtStudy(*scene, args);
}

// The same cost bounds as drumsimd (docs/service.md, "Limits"), here raisable.
// Integers, also written as 1e13 (parsed as a double, which must be integral).
void AddLimitFlags(CLI::App* run, engine::CostLimits* limits) {
  auto add_limit = [run](const std::string& flag, int64_t* target, int64_t min,
                         const std::string& help) {
    run->add_option_function<double>(
        flag,
        [flag, target, min](const double& v) {
          if (!(v >= static_cast<double>(min) && v <= 9.2e18) || v != std::floor(v)) {
            throw CLI::ValidationError(flag, "value " + engine::FormatNumber(v) +
                                                 " is out of range; allowed integers in [" +
                                                 std::to_string(min) + ", 9.2e18]");
          }
          *target = static_cast<int64_t>(v);
        },
        help);
  };
  add_limit("--max-particle-steps", &limits->max_particle_steps, 1,
            "Refuse runs of more particles x steps, settling included (default 1e13)");
  add_limit("--max-samples", &limits->max_samples, 1, "Refuse runs of more samples (default 1e6)");
  add_limit("--max-snapshots", &limits->max_snapshots, 0,
            "Refuse runs of more ParaView snapshots (default 10000)");
  add_limit("--max-grid-bytes", &limits->max_grid_bytes, 1,
            "Refuse scenes whose neighbour grid needs more bytes (default 268435456 = 256 MiB)");
  add_limit("--max-explicit-particles", &limits->max_explicit_particles, 1,
            "Refuse scenes with more particles.explicit entries (default 1e6)");
}

void AddRunCommand(CLI::App& app, int* exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* run = app.add_subcommand(
      "run", "Run a scene locally, without a daemon (no --scene: the paper's scene)");
  run->add_option("--scene", args->scene_file,
                  "Scene JSON file (docs/scene.md); missing keys take the paper's defaults");
  run->add_option("--set", args->overrides,
                  "Override a scene key: key.path=value (SI units; drum.omega_rpm in rpm)")
      ->take_all()
      ->allow_extra_args(false);
  run->add_option("--preset", args->preset, kScenePresetHelp)->check(CLI::IsMember({"study"}));
  run->add_option("--out", args->out_dir,
                  "Output directory (samples.csv, summary.json, particles.csv, snapshots/)");
  run->add_option("--bed-cache", args->bed_cache, "Directory of cached settled beds");
  run->add_option("--threads", args->threads,
                  "Threads sharing each step of the rotating phase (default 1); any count gives "
                  "the same results, bit for bit (a run option, not a scene key)")
      ->check(CLI::Range(1, 256));
  run->add_option("--snapshot-format", args->snapshot_format,
                  "ParaView snapshots (output.snapshot_interval > 0): ascii (default) or binary "
                  "(VTK appended raw data: smaller, faster to load)")
      ->check(CLI::IsMember({"ascii", "binary"}));
  run->add_flag("--no-snapshot-drum", args->no_snapshot_drum,
                "Snapshots without the drum part (cylinder and caps at each snapshot's phase)");
  run->add_flag("--no-bed-cache", args->no_cache, "Neither read nor write the settled-bed cache");
  run->add_option(
      "--checkpoint", args->checkpoint,
      "Checkpoint file: resume from it when it holds this scene's checkpoint (same binary), "
      "write one every --checkpoint-interval and on Ctrl-C/SIGTERM; removed when the run succeeds");
  run->add_option(
         "--checkpoint-interval", args->checkpoint_interval,
         "Wall seconds between periodic checkpoints (default 60; 0: only on Ctrl-C/SIGTERM)")
      ->check(CLI::NonNegativeNumber);
  run->add_flag("--dt-study", args->dt_study,
                "Instead of one run: the speed-against-error table of this scene at dt = t_c/20, "
                "/50, /100 vs t_c/200");
  AddLimitFlags(run, &args->limits);
  run->callback([args, exit_code] { *exit_code = RunLocal(*args); });
}

void AddBenchThroughputCommand(CLI::App* bench, int* exit_code) {
  auto bench_args = std::make_shared<BenchArgs>();
  CLI::App* throughput = bench->add_subcommand(
      "throughput",
      "Paper scene (settled, 10 rpm, A = 0.8 um, 120 Hz, dt = 1e-5 s): particle-steps/s by stage");
  throughput
      ->add_option("--particles", bench_args->particles,
                   "Particle counts (drums of the paper's shape and fill); default 4500")
      ->take_all();
  throughput->add_option("--steps", bench_args->steps, "Timed steps per size (default 20000)");
  throughput
      ->add_option("--threads", bench_args->threads,
                   "Thread counts per size (default 1); the final-state hash shows the runs agree")
      ->take_all()
      ->check(CLI::Range(1, 256));
  throughput
      ->add_option("--reorder-interval", bench_args->reorder_intervals,
                   "numerics.reorder_interval values (steps; 0 = never; default the scene's 10000)")
      ->take_all()
      ->check(CLI::Range(0.0, 1e9));
  throughput
      ->add_option("--shape", bench_args->shape,
                   "scaled (default): drums of the paper's shape and fill, settled (cached); "
                   "long: the paper's drum round(N/4500) times longer with its settled bed "
                   "repeated along the axis (no settling; for N up to 320000)")
      ->check(CLI::IsMember({"scaled", "long"}));
  throughput
      ->add_option("--skin-fraction", bench_args->skin_fractions,
                   "numerics.skin_fraction values (Verlet skin / d; default the scene's 0.1); "
                   "every skin starts from the default skin's settled bed")
      ->take_all()
      ->check(CLI::Range(0.01, 1.0));
  throughput
      ->add_option("--tiling", bench_args->tilings,
                   "--shape long: how the copies of the bed are laid along the axis: mirrored "
                   "(default: every other copy mirrored, so the copies meet as mirror images), "
                   "translated, or both")
      ->take_all()
      ->check(CLI::IsMember({"mirrored", "translated"}));
  throughput->add_flag("--shuffle", bench_args->shuffle,
                       "Start from the settled bed in a random memory order (as after long "
                       "flow), the order --reorder-interval restores");
  throughput
      ->add_option("--precision", bench_args->precisions,
                   "numerics.precision values per size: double (default), mixed, or both")
      ->take_all()
      ->check(CLI::IsMember({"double", "mixed"}));
  throughput
      ->add_option("--load", bench_args->load,
                   "Busy competing processes (one core each) while the rows run, ended by the "
                   "bench (default 0)")
      ->check(CLI::Range(0, 64));
  throughput
      ->add_option("--team-backoff-period", bench_args->team_backoff_period,
                   "The thread team backs off (runs alone, as after a stall) every this many "
                   "loops: 1 = the caller always runs alone beside sleeping helpers, which "
                   "measures what the team's one-thread mode costs (default 0: only after stalls)")
      ->check(CLI::Range(0, 1000000));
  throughput->add_flag("--no-team-governor", bench_args->no_team_governor,
                       "Always run the steps on the whole team: the governor that runs them on "
                       "one thread when that measures faster is off (engine/team_governor.h)");
  throughput->add_option("--bed-cache", bench_args->bed_cache, "Directory of cached settled beds");
  throughput->add_option("--json", bench_args->json_out,
                         "Also write the figures as JSON to this file");
  throughput->callback([bench_args, exit_code] { *exit_code = BenchThroughput(*bench_args); });
}

void AddBenchAccuracyCommand(CLI::App* bench, int* exit_code) {
  auto acc_args = std::make_shared<AccuracyArgs>();
  CLI::App* accuracy = bench->add_subcommand("accuracy",
                                             "Speed against error: wall time, restitution and "
                                             "Delta K_min at dt = t_c/20, /50, /100 vs t_c/200");
  accuracy->add_option("--scene", acc_args->scene_file,
                       "Scene JSON (default: 1000 grains, paper shape, 2 s at 10 rpm)");
  accuracy->add_option("--set", acc_args->overrides, "Override: key.path=value");
  accuracy->add_option("--ratios", acc_args->ratios, "t_c/dt values to compare (default 20 50 100)")
      ->take_all();
  accuracy->add_option("--finest", acc_args->finest_ratio,
                       "t_c/dt of the reference run (default 200)");
  accuracy->add_flag("--precision", acc_args->precision,
                     "Instead of the dt study: numerics.precision = mixed against double "
                     "(restitution by phase, a resting bed's drift, Delta K_min over seeds, "
                     "the stability hard cases)");
  accuracy
      ->add_option("--seeds", acc_args->precision_args.seeds,
                   "With --precision: filled beds for the Delta K_min rows (default 3)")
      ->check(CLI::Range(2, 100));
  accuracy
      ->add_option("--drift-time", acc_args->precision_args.drift_time,
                   "With --precision: seconds of the resting bed's run (default 10)")
      ->check(CLI::Range(1.0, 1000.0));
  accuracy->callback([acc_args, exit_code] { *exit_code = RunAccuracy(*acc_args); });
}

void AddSceneCommands(CLI::App& app, int* exit_code) {
  CLI::App* scene = app.add_subcommand("scene", "Scene utilities");
  scene->require_subcommand(1);
  CLI::App* defaults = scene->add_subcommand("defaults", "Print the paper's scene as JSON");
  defaults->callback([exit_code] {
    std::cout << engine::SceneToJson(engine::PaperScene()).dump(2) << '\n';
    *exit_code = 0;
  });
  auto check_args = std::make_shared<RunArgs>();
  CLI::App* check = scene->add_subcommand("check", "Validate a scene and print it fully resolved");
  check->add_option("--scene", check_args->scene_file, "Scene JSON file");
  check->add_option("--set", check_args->overrides, "Override: key.path=value")->take_all();
  check->callback([check_args, exit_code] {
    StatusOr<nlohmann::json> sj = LoadSceneJson(check_args->scene_file, check_args->overrides);
    if (!sj.ok()) {
      *exit_code = Fail(sj.status());
      return;
    }
    StatusOr<engine::Scene> s = engine::SceneFromJson(*sj);
    if (!s.ok()) {
      *exit_code = FailUsage("invalid scene: " + s.status().message());
      return;
    }
    std::cout << engine::SceneToJson(*s).dump(2) << '\n';
    *exit_code = 0;
  });
}

}  // namespace

void AddRunCommands(CLI::App& app, int* exit_code) {
  AddRunCommand(app, exit_code);
  CLI::App* bench =
      app.add_subcommand("bench", "Engine benchmarks (print figures; never pass or fail)");
  bench->require_subcommand(1);
  AddBenchThroughputCommand(bench, exit_code);
  AddBenchAccuracyCommand(bench, exit_code);
  AddBenchPriceCommand(bench, exit_code);
  AddSceneCommands(app, exit_code);
}

}  // namespace drum::client
