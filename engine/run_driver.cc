#include "engine/run_driver.h"

#include <time.h>

#include <chrono>
#include <memory>
#include <cmath>
#include <numbers>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>

#include "engine/analysis/run_analysis.h"
#include "engine/contact_params.h"
#include "engine/filling.h"
#include "engine/simulation.h"
#include "engine/vtk_writer.h"

#ifndef DRUM_BUILD_VERSION
#define DRUM_BUILD_VERSION "unknown"
#endif

namespace drum::engine {

namespace {

using Clock = std::chrono::steady_clock;

double ThreadCpuSeconds() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// dt above this fraction of the dense-bed stability limit draws a warning.
constexpr double kDtWarnFraction = 0.5;

// Running sums of the observables over one sample interval.
struct SampleAccumulator {
  double kt = 0, kr = 0, krigid = 0, pot = 0;
  Vec3 com;
  int count = 0;
  void Add(const Energies& e) {
    kt += e.kinetic_translational;
    kr += e.kinetic_rotational;
    krigid += e.kinetic_rigid;
    pot += e.potential;
    com += e.center_of_mass;
    ++count;
  }
};

// The kinetic energy a sane bed cannot exceed: a fall through the whole drum,
// the wall speed at the rim and the vibration's peak speed, plus the start,
// plus the elastic energy that accepted start-up overlaps (up to
// kMaxExplicitOverlapFraction d per contact, a few contacts per particle)
// can release.
double EnergyScale(const Scene& s, const ContactParams& params, double initial_kinetic) {
  const double total_mass = s.ParticleMass() * s.ParticleCount();
  const double max_overlap = kMaxExplicitOverlapFraction * s.particle_diameter;
  const double preload = s.explicit_particles.empty()
                             ? 0
                             : s.ParticleCount() * std::max(params.pair.k_n, params.wall.k_n) * max_overlap * max_overlap;
  const double rim_speed = s.omega * 0.5 * s.drum_diameter;
  const double vib_speed = 2 * 3.141592653589793 * s.vibration_frequency * s.vibration_amplitude;
  return total_mass * (Norm(s.gravity) * s.drum_diameter + rim_speed * rim_speed + vib_speed * vib_speed) +
         initial_kinetic + preload;
}

std::vector<ParticleState> ExplicitState(const Scene& s) {
  std::vector<ParticleState> out;
  for (const auto& p : s.explicit_particles) out.push_back({p.position, p.velocity, p.angular_velocity});
  return out;
}

// One lock per bed cache file, process-wide: concurrent runs that share a
// filling (the points of a sweep on a worker pool) settle it once; the others
// wait and then load it from the cache.
std::shared_ptr<std::timed_mutex> BedLock(const std::string& cache_file) {
  static std::mutex mu;
  static std::map<std::string, std::shared_ptr<std::timed_mutex>> locks;
  std::lock_guard<std::mutex> guard(mu);
  auto& lock = locks[cache_file];
  if (!lock) lock = std::make_shared<std::timed_mutex>();
  return lock;
}

// The bed a run starts from: explicit particles, a cached settled bed, or a
// fresh filling settled now (and cached).
Status PrepareBed(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks,
                  std::vector<ParticleState>* bed, RunSummary* summary) {
  if (!scene.explicit_particles.empty()) {
    *bed = ExplicitState(scene);
    return Status::Ok();
  }
  std::string cache_file;
  std::unique_lock<std::timed_mutex> bed_guard;
  if (!options.bed_cache_dir.empty()) {
    cache_file = options.bed_cache_dir + "/bed-" + BedCacheKey(scene) + ".bin";
    summary->bed_cache_file = cache_file;
    std::shared_ptr<std::timed_mutex> lock = BedLock(cache_file);
    bed_guard = std::unique_lock<std::timed_mutex>(*lock, std::defer_lock);
    while (!bed_guard.try_lock_for(std::chrono::milliseconds(100))) {
      if (callbacks.cancel && callbacks.cancel->load(std::memory_order_relaxed)) {
        return Status::Cancelled("cancelled while waiting for the shared bed to settle");
      }
    }
    if (scene.settle_reuse) {
      StatusOr<std::vector<ParticleState>> cached = LoadBed(cache_file, scene.ParticleCount());
      if (cached.ok()) {
        *bed = std::move(*cached);
        summary->bed_from_cache = true;
        return Status::Ok();
      }
    }
  }
  StatusOr<std::vector<ParticleState>> filled = RandomFilling(scene);
  if (!filled.ok()) return filled.status();
  StatusOr<SettleResult> settled = Settle(scene, *filled, options, callbacks);
  if (!settled.ok()) return settled.status();
  summary->settle_steps = settled->steps;
  summary->settle_wall_seconds = settled->wall_seconds;
  if (!settled->at_rest) {
    summary->warnings.push_back("the bed was not at rest after filling.settle_max_time = " +
                                std::to_string(scene.settle_max_time) + " s (kinetic energy " +
                                FormatNumber(settled->final_kinetic) + " J); the run continued");
  }
  *bed = std::move(settled->bed);
  if (!cache_file.empty()) {
    Status saved = SaveBed(cache_file, *bed);
    if (!saved.ok()) summary->warnings.push_back(saved.message());
  }
  return Status::Ok();
}

}  // namespace

const char* BuildVersion() { return DRUM_BUILD_VERSION; }

nlohmann::json RunSummaryToJson(const RunSummary& s) {
  auto finite_or_null = [](bool valid, double v) {
    return valid && std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  };
  nlohmann::json j;
  j["delta_k_min"] = finite_or_null(s.delta_k_min_valid, s.delta_k_min);
  j["particle_steps_per_second"] = s.particle_steps_per_second;
  j["steps"] = s.steps;
  j["wall_seconds"] = s.wall_seconds;
  j["cpu_seconds"] = s.cpu_seconds;
  j["settle_steps"] = s.settle_steps;
  j["settle_wall_seconds"] = s.settle_wall_seconds;
  j["bed_from_cache"] = s.bed_from_cache;
  j["dt_over_critical"] = s.dt_over_critical;
  j["warnings"] = s.warnings;
  j["build_version"] = BuildVersion();
  const analysis::RunAnalysis& a = s.analysis;
  if (a.valid) {
    j["regime"] = analysis::RegimeName(a.regime);
    j["avalanche_count"] = a.avalanche_count;
    j["mean_avalanche_period"] = finite_or_null(true, a.mean_avalanche_period);
    j["surface_angle_before"] = finite_or_null(a.angles_valid, a.surface_angle_before);
    j["surface_angle_after"] = finite_or_null(a.angles_valid, a.surface_angle_after);
  }
  return j;
}

RunOutcome RunScene(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks) {
  RunOutcome outcome;
  RunSummary& summary = outcome.summary;
  outcome.status = ValidateScene(scene);
  if (!outcome.status.ok()) return outcome;
  const ContactParams params = DeriveContactParams(scene);
  summary.dt_over_critical = scene.dt / params.dt_critical;
  if (summary.dt_over_critical > kDtWarnFraction) {
    summary.warnings.push_back("time.dt = " + std::to_string(scene.dt) + " s is " +
                               std::to_string(summary.dt_over_critical) +
                               " of the dense-bed stability limit (" + params.limiting_mode +
                               " contact); results lose accuracy near the limit");
  }

  std::vector<ParticleState> bed;
  outcome.status = PrepareBed(scene, options, callbacks, &bed, &summary);
  if (!outcome.status.ok()) return outcome;
  if (scene.explicit_particles.empty() && scene.pre_rotation_deg > 0) {
    RotateBedAboutAxis(scene.pre_rotation_deg * std::numbers::pi / 180.0, &bed);
  }

  Simulation sim(scene);
  sim.SetState(bed);
  const double mgd = scene.ParticleMass() * Norm(scene.gravity) * scene.particle_diameter;
  const Energies initial = sim.ComputeEnergies();
  const double energy_limit =
      scene.max_energy_factor * EnergyScale(scene, params, initial.kinetic_translational + initial.kinetic_rotational);
  const int64_t total_steps = std::max<int64_t>(1, std::llround(scene.RunDuration() / scene.dt));
  const int64_t sample_steps = std::max<int64_t>(1, std::llround(scene.sample_interval / scene.dt));
  const int64_t snapshot_steps =
      scene.snapshot_interval > 0 ? std::max<int64_t>(1, std::llround(scene.snapshot_interval / scene.dt)) : 0;
  std::unique_ptr<VtkSeriesWriter> vtk;
  if (snapshot_steps > 0 && !options.snapshot_dir.empty()) {
    vtk = std::make_unique<VtkSeriesWriter>(options.snapshot_dir);
    Status st = vtk->Write(0.0, scene.ParticleRadius(), sim.State());
    if (!st.ok()) summary.warnings.push_back(st.message());
  }

  SampleAccumulator acc;
  int64_t sample_index = 0;
  double sampling_seconds = 0;
  const auto start = Clock::now();
  const double cpu_start = ThreadCpuSeconds();
  auto last_progress = start;
  for (int64_t step = 1; step <= total_steps; ++step) {
    Status st = sim.Step();
    if (!st.ok()) {
      outcome.status = st;
      break;
    }
    if (callbacks.cancel && callbacks.cancel->load(std::memory_order_relaxed)) {
      outcome.status = Status::Cancelled("cancelled at t = " + std::to_string(sim.time()) + " s");
      break;
    }
    const auto s0 = Clock::now();
    acc.Add(sim.ComputeEnergies());
    if (step % sample_steps == 0) {
      const double inv = 1.0 / acc.count;
      Sample s;
      s.index = sample_index++;
      s.time = sim.time();
      s.step = step;
      s.kinetic_translational = acc.kt * inv;
      s.kinetic_rotational = acc.kr * inv;
      s.kinetic_rigid = acc.krigid * inv;
      s.potential = acc.pot * inv;
      s.com_x = acc.com.x * inv;
      s.com_y = acc.com.y * inv;
      s.com_z = acc.com.z * inv;
      s.surface_angle = sim.SurfaceAngle();
      acc = SampleAccumulator();
      const double k = s.kinetic_translational + s.kinetic_rotational;
      if (!std::isfinite(k) || !std::isfinite(s.potential)) {
        outcome.status = Status::Diverged("non-finite energy at t = " + std::to_string(s.time) + " s");
        break;
      }
      if (k > energy_limit) {
        outcome.status = Status::Diverged(
            "runaway kinetic energy " + FormatNumber(k) + " J at t = " + FormatNumber(s.time) +
            " s exceeds numerics.max_energy_factor x the bed's energy scale = " + FormatNumber(energy_limit) + " J");
        break;
      }
      if (options.keep_samples) outcome.samples.push_back(s);
      if (callbacks.on_sample) callbacks.on_sample(s);
    }
    if (vtk && step % snapshot_steps == 0) {
      Status w = vtk->Write(sim.time(), scene.ParticleRadius(), sim.State());
      if (!w.ok() && summary.warnings.size() < 10) summary.warnings.push_back(w.message());
    }
    const auto s1 = Clock::now();
    sampling_seconds += std::chrono::duration<double>(s1 - s0).count();
    if (callbacks.on_progress && (step & 255) == 0 &&
        std::chrono::duration<double>(s1 - last_progress).count() >= options.progress_interval) {
      last_progress = s1;
      const double elapsed = std::chrono::duration<double>(s1 - start).count();
      Progress p;
      p.phase = "running";
      p.sim_time = sim.time();
      p.end_time = total_steps * scene.dt;
      p.step = step;
      p.steps_per_second = step / std::max(elapsed, 1e-9);
      p.eta_seconds = (total_steps - step) / std::max(p.steps_per_second, 1e-9);
      callbacks.on_progress(p);
    }
  }
  summary.wall_seconds = std::chrono::duration<double>(Clock::now() - start).count();
  summary.cpu_seconds = ThreadCpuSeconds() - cpu_start;
  summary.steps = sim.step_count();
  summary.profile = sim.profile();
  summary.profile.sampling = sampling_seconds;
  summary.particle_steps_per_second =
      summary.wall_seconds > 0 ? sim.particle_count() * static_cast<double>(summary.steps) / summary.wall_seconds : 0;
  // Never report numbers from a run that blew up.
  if (outcome.status.code() == StatusCode::kDiverged) {
    outcome.samples.clear();
    return outcome;
  }
  outcome.final_state = sim.State();
  if (outcome.status.ok() && options.keep_samples) {
    StatusOr<analysis::RunAnalysis> a =
        analysis::AnalyzeRun(outcome.samples, scene.steady_window_start, scene.steady_window_end,
                             mgd > 0 ? mgd : scene.ParticleMass() * 9.81 * scene.particle_diameter);
    if (a.ok() && a->valid) {
      summary.analysis = *a;
      summary.delta_k_min = a->delta_k_min;
      summary.delta_k_min_valid = true;
    }
  }
  return outcome;
}

}  // namespace drum::engine
