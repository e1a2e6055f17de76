#include "engine/run_driver.h"

#include <fcntl.h>
#include <sys/file.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <optional>
#include <thread>

#include "drum_build_version.h"  // generated: DRUM_BUILD_VERSION
#include "engine/analysis/run_analysis.h"
#include "engine/checkpoint.h"
#include "engine/contact_params.h"
#include "engine/filling.h"
#include "engine/simulation.h"
#include "engine/vibration_probe.h"
#include "engine/vtk_writer.h"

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

// The bed's observables now, as a Sample: the kMean fields of kSampleFields
// (the others are left as they are).
Sample MeanFieldsNow(const Energies& e) {
  Sample s;
  s.kinetic_translational = e.kinetic_translational;
  s.kinetic_rotational = e.kinetic_rotational;
  s.kinetic_rigid = e.kinetic_rigid;
  s.potential = e.potential;
  s.com_x = e.center_of_mass.x;
  s.com_y = e.center_of_mass.y;
  s.com_z = e.center_of_mass.z;
  return s;
}

// The kEnd fields of kSampleFields, computed once per sample at the
// interval's end (not in the step loop).
void SetEndFields(const Simulation& sim, Sample* s) {
  s->surface_angle = sim.SurfaceAngle();
  const ContactObservables c = sim.ComputeContactObservables();
  const double n = static_cast<double>(sim.particle_count());
  s->elastic_energy = c.elastic_energy;
  s->contacts_per_particle = n > 0 ? 2.0 * static_cast<double>(c.pair_contacts) / n : 0.0;
  s->wall_contacts_per_particle = n > 0 ? static_cast<double>(c.wall_contacts) / n : 0.0;
}

// Running sums of the kMean fields over one sample interval (the fields of
// `sum` that are not kMean are unused).
struct SampleAccumulator {
  Sample sum = Zeroed();
  int64_t count = 0;
  static Sample Zeroed() {
    Sample s;
    for (const SampleField& f : kSampleFields) {
      if (f.kind == SampleKind::kMean) s.*f.double_member = 0;
    }
    return s;
  }
  void Add(const Sample& now) {
    for (const SampleField& f : kSampleFields) {
      if (f.kind == SampleKind::kMean) sum.*f.double_member += now.*f.double_member;
    }
    ++count;
  }
  // Sets the kMean fields of `s` to the interval's means.
  void MeansInto(Sample* s) const {
    const double inv = 1.0 / static_cast<double>(count);
    for (const SampleField& f : kSampleFields) {
      if (f.kind == SampleKind::kMean) s->*f.double_member = sum.*f.double_member * inv;
    }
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
                             : s.ParticleCount() * std::max(params.pair.k_n, params.wall.k_n) *
                                   max_overlap * max_overlap;
  const double rim_speed = s.omega * 0.5 * s.drum_diameter;
  const double vib_speed = 2 * 3.141592653589793 * s.vibration_frequency * s.vibration_amplitude;
  return total_mass *
             (Norm(s.gravity) * s.drum_diameter + rim_speed * rim_speed + vib_speed * vib_speed) +
         initial_kinetic + preload;
}

std::vector<ParticleState> ExplicitState(const Scene& s) {
  std::vector<ParticleState> out;
  for (const auto& p : s.explicit_particles)
    out.push_back({p.position, p.velocity, p.angular_velocity});
  return out;
}

// One lock per bed cache file, across threads and processes (the daemon's
// worker processes, jobs sharing a bed directory): concurrent runs that share
// a filling (the points of a sweep) settle it once; the others wait and then
// load it from the cache. An flock on "<bed file>.lock", held for the life of
// the object; a lock file that cannot be made means no lock (the run settles
// its own bed, as without a cache).
class BedLock {
 public:
  explicit BedLock(const std::string& cache_file)
      : fd_(::open((cache_file + ".lock").c_str(), O_RDWR | O_CREAT | O_CLOEXEC | O_NOFOLLOW,
                   0600)) {}
  ~BedLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the flock
  }
  BedLock(const BedLock&) = delete;
  BedLock& operator=(const BedLock&) = delete;
  // Waits for the lock, polling `cancel` every 100 ms; false if cancelled.
  bool Acquire(const std::atomic<bool>* cancel) {
    if (fd_ < 0) return true;
    while (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      if (errno != EWOULDBLOCK && errno != EINTR)
        return true;  // no locking here (e.g. a file system without it)
      if (cancel && cancel->load(std::memory_order_relaxed)) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return true;
  }

 private:
  int fd_;
};

// The bed a run starts from: explicit particles, a cached settled bed, or a
// fresh filling settled now (and cached).
Status PrepareBed(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks,
                  std::vector<ParticleState>* bed, RunSummary* summary) {
  if (!scene.explicit_particles.empty()) {
    *bed = ExplicitState(scene);
    return Status::Ok();
  }
  std::string cache_file;
  std::unique_ptr<BedLock> bed_lock;
  if (!options.bed_cache_dir.empty()) {
    cache_file = options.bed_cache_dir + "/bed-" + BedCacheKey(scene) + ".bin";
    summary->bed_cache_file = cache_file;
    bed_lock = std::make_unique<BedLock>(cache_file);
    if (!bed_lock->Acquire(callbacks.cancel)) {
      return Status::Cancelled("cancelled while waiting for the shared bed to settle");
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

// The checkpoint this run continues from, loaded into `sim`, or nothing (no
// path, no file, or one that does not fit: a warning says why and the run
// starts from the beginning).
std::optional<RunCheckpoint> LoadResumePoint(const Scene& scene, const RunOptions& options,
                                             Simulation* sim, RunSummary* summary) {
  if (options.checkpoint_path.empty()) return std::nullopt;
  StatusOr<RunCheckpoint> c = ReadCheckpoint(options.checkpoint_path, scene);
  if (!c.ok()) {
    if (c.status().code() != StatusCode::kNotFound) {
      summary->warnings.push_back(c.status().message() + "; the run started from the beginning");
    }
    return std::nullopt;
  }
  Status loaded = sim->LoadState(c->simulation_state, scene.ParticleCount());
  if (!loaded.ok()) {
    summary->warnings.push_back(loaded.message() + "; the run started from the beginning");
    return std::nullopt;
  }
  c->simulation_state.clear();
  return std::move(*c);
}

// The vibration floor of a filled bed under the scene's forcing (the probe of
// engine/vibration_probe.h on the level settled bed), into the summary: 0 by
// definition without vibration; unmeasured for explicit particles or
// analysis.vibration_floor_time = 0. A probe that fails (diverges, is
// cancelled) fails the run.
Status ProbeVibrationFloor(const Scene& scene, const std::vector<ParticleState>& bed,
                           const RunCallbacks& callbacks, RunSummary* summary) {
  if (!scene.explicit_particles.empty() || !(scene.vibration_floor_time > 0)) return Status::Ok();
  summary->vibration_floor_measured = true;
  summary->vibration_floor = 0;
  summary->vibration_response_ratio = std::numeric_limits<double>::quiet_NaN();
  if (scene.VibrationProbeSteps() == 0) return Status::Ok();
  StatusOr<VibrationResponse> r = MeasureVibrationResponse(scene, bed, callbacks.cancel);
  if (!r.ok()) return r.status();
  summary->vibration_floor = r->mean_excess;
  summary->vibration_response_ratio = r->ratio;
  summary->vibration_probe_steps = r->steps;
  summary->vibration_probe_wall_seconds = r->wall_seconds;
  return Status::Ok();
}

}  // namespace

StatusOr<std::vector<ParticleState>> SettledBed(const Scene& scene, const RunOptions& options,
                                                const RunCallbacks& callbacks) {
  DRUM_RETURN_IF_ERROR(ValidateScene(scene));
  if (options.cost_limits) DRUM_RETURN_IF_ERROR(CheckSceneCost(scene, *options.cost_limits));
  std::vector<ParticleState> bed;
  RunSummary ignored;
  DRUM_RETURN_IF_ERROR(PrepareBed(scene, options, callbacks, &bed, &ignored));
  return bed;
}

analysis::RegimeCriteria AnalysisCriteria(const Scene& scene) {
  analysis::RegimeCriteria c;
  c.strict_return = scene.strict_return_threshold;
  // SceneFromJson admits only the names ParseDeltaKMinDefinition knows.
  analysis::ParseDeltaKMinDefinition(scene.delta_k_min_definition, &c.delta_k_min_definition);
  return c;
}

StatusOr<analysis::RunAnalysis> AnalyzeSamples(const Scene& scene,
                                               const std::vector<Sample>& samples,
                                               const RunSummary& summary) {
  const double mgd = scene.ParticleMass() * Norm(scene.gravity) * scene.particle_diameter;
  return analysis::AnalyzeRun(samples, scene.steady_window_start, scene.steady_window_end,
                              mgd > 0 ? mgd : scene.ParticleMass() * 9.81 * scene.particle_diameter,
                              AnalysisCriteria(scene),
                              summary.vibration_floor_measured
                                  ? summary.vibration_floor
                                  : std::numeric_limits<double>::quiet_NaN());
}

const char* BuildVersion() { return DRUM_BUILD_VERSION; }

RunOutcome RunScene(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks) {
  RunOutcome outcome;
  RunSummary& summary = outcome.summary;
  outcome.status = ValidateScene(scene);
  if (!outcome.status.ok()) return outcome;
  if (options.cost_limits) {
    outcome.status = CheckSceneCost(scene, *options.cost_limits);
    if (!outcome.status.ok()) return outcome;
  }
  const ContactParams params = DeriveContactParams(scene);
  summary.dt_over_critical = scene.dt / params.dt_critical;
  if (summary.dt_over_critical > kDtWarnFraction) {
    summary.warnings.push_back("time.dt = " + FormatNumber(scene.dt) + " s is " +
                               FormatNumber(summary.dt_over_critical) +
                               " of the dense-bed stability limit (" + params.limiting_mode +
                               " contact); results lose accuracy near the limit");
  }

  Simulation sim(scene);
  std::optional<RunCheckpoint> resume = LoadResumePoint(scene, options, &sim, &summary);
  double energy_limit = 0;
  if (resume) {
    summary.settle_steps = resume->settle_steps;
    summary.settle_wall_seconds = resume->settle_wall_seconds;
    summary.bed_from_cache = resume->bed_from_cache;
    summary.warnings = resume->warnings;  // the first attempt's, which include the dt check's
    summary.resumed_from_step = resume->step;
    energy_limit = resume->energy_limit;
    summary.vibration_floor_measured = !std::isnan(resume->vibration_floor);
    summary.vibration_floor = summary.vibration_floor_measured ? resume->vibration_floor : 0.0;
  } else {
    std::vector<ParticleState> bed;
    outcome.status = PrepareBed(scene, options, callbacks, &bed, &summary);
    if (!outcome.status.ok()) return outcome;
    outcome.status = ProbeVibrationFloor(scene, bed, callbacks, &summary);
    if (!outcome.status.ok()) return outcome;
    if (scene.explicit_particles.empty() && scene.pre_rotation_deg > 0) {
      RotateBedAboutAxis(scene.pre_rotation_deg * std::numbers::pi / 180.0, &bed);
    }
    sim.SetState(bed);
    const Energies initial = sim.ComputeEnergies();
    energy_limit =
        scene.max_energy_factor *
        EnergyScale(scene, params, initial.kinetic_translational + initial.kinetic_rotational);
  }
  const int64_t total_steps = std::max<int64_t>(1, std::llround(scene.RunDuration() / scene.dt));
  const int64_t sample_steps = std::max<int64_t>(1, std::llround(scene.sample_interval / scene.dt));
  const int64_t snapshot_steps =
      scene.snapshot_interval > 0
          ? std::max<int64_t>(1, std::llround(scene.snapshot_interval / scene.dt))
          : 0;
  std::unique_ptr<VtkSeriesWriter> vtk;
  if (snapshot_steps > 0 && !options.snapshot_dir.empty()) {
    vtk = std::make_unique<VtkSeriesWriter>(options.snapshot_dir);
    if (resume) {
      vtk->Resume(resume->snapshots);
    } else {
      Status st = vtk->Write(0.0, scene.ParticleRadius(), sim.State(), sim.walls());
      if (!st.ok()) summary.warnings.push_back(st.message());
    }
  }

  SampleAccumulator acc;
  int64_t sample_index = 0;
  int64_t first_step = 1;
  double sampling_seconds = 0, prior_wall = 0, prior_cpu = 0;
  if (resume) {
    acc.sum = resume->acc_sum;
    acc.count = resume->acc_count;
    sample_index = resume->sample_index;
    first_step = resume->step + 1;
    sampling_seconds = resume->sampling_seconds;
    prior_wall = resume->wall_seconds;
    prior_cpu = resume->cpu_seconds;
    if (options.keep_samples) outcome.samples = std::move(resume->samples);
  }
  const auto start = Clock::now();
  const double cpu_start = ThreadCpuSeconds();
  auto last_progress = start;
  auto last_checkpoint = start;
  // Everything needed to continue after `step` (its sample emitted), as of now.
  auto write_checkpoint = [&](int64_t step) {
    if (callbacks.before_checkpoint && !callbacks.before_checkpoint()) return false;
    RunCheckpoint c;
    c.scene_fingerprint = SceneFingerprint(scene);
    c.step = step;
    c.sample_index = sample_index;
    c.acc_sum = acc.sum;
    c.acc_count = acc.count;
    c.energy_limit = energy_limit;
    c.vibration_floor = summary.vibration_floor_measured ? summary.vibration_floor
                                                         : std::numeric_limits<double>::quiet_NaN();
    c.wall_seconds = prior_wall + std::chrono::duration<double>(Clock::now() - start).count();
    c.cpu_seconds = prior_cpu + ThreadCpuSeconds() - cpu_start;
    c.sampling_seconds = sampling_seconds;
    c.settle_steps = summary.settle_steps;
    c.settle_wall_seconds = summary.settle_wall_seconds;
    c.bed_from_cache = summary.bed_from_cache;
    c.warnings = summary.warnings;
    if (options.keep_samples) c.samples = outcome.samples;
    if (vtk) c.snapshots = vtk->entries();
    c.simulation_state = sim.SaveState();
    Status st = WriteCheckpoint(options.checkpoint_path, c);
    if (!st.ok()) {
      if (summary.warnings.size() < 10) summary.warnings.push_back(st.message());
      return false;
    }
    ++summary.checkpoints_written;
    return true;
  };
  const bool checkpointing = !options.checkpoint_path.empty();
  bool stop_with_checkpoint = false;
  for (int64_t step = first_step; step <= total_steps; ++step) {
    Status st = sim.Step();
    if (!st.ok()) {
      outcome.status = st;
      break;
    }
    if (callbacks.cancel && callbacks.cancel->load(std::memory_order_acquire)) {
      if (checkpointing && callbacks.checkpoint_and_stop &&
          callbacks.checkpoint_and_stop->load(std::memory_order_relaxed)) {
        stop_with_checkpoint = true;  // after this step's sampling, below
      } else {
        outcome.status = Status::Cancelled("cancelled at t = " + FormatNumber(sim.time()) + " s");
        break;
      }
    }
    const auto s0 = Clock::now();
    acc.Add(MeanFieldsNow(sim.ComputeEnergies()));
    if (step % sample_steps == 0) {
      Sample s;
      s.index = sample_index++;
      s.time = sim.time();
      s.step = step;
      acc.MeansInto(&s);
      SetEndFields(sim, &s);
      acc = SampleAccumulator();
      const double k = s.kinetic_translational + s.kinetic_rotational;
      if (!std::isfinite(k) || !std::isfinite(s.potential)) {
        outcome.status =
            Status::Diverged("non-finite energy at t = " + FormatNumber(s.time) + " s");
        break;
      }
      if (k > energy_limit) {
        outcome.status = Status::Diverged(
            "runaway kinetic energy " + FormatNumber(k) + " J at t = " + FormatNumber(s.time) +
            " s exceeds numerics.max_energy_factor x the bed's energy scale = " +
            FormatNumber(energy_limit) + " J");
        break;
      }
      if (options.keep_samples) outcome.samples.push_back(s);
      if (callbacks.on_sample) callbacks.on_sample(s);
    }
    if (vtk && step % snapshot_steps == 0) {
      Status w = vtk->Write(sim.time(), scene.ParticleRadius(), sim.State(), sim.walls());
      if (!w.ok() && summary.warnings.size() < 10) summary.warnings.push_back(w.message());
    }
    const auto s1 = Clock::now();
    sampling_seconds += std::chrono::duration<double>(s1 - s0).count();
    if (stop_with_checkpoint && step < total_steps) {  // at the last step: just finish
      summary.checkpointed_at_stop = write_checkpoint(step);
      outcome.status = Status::Cancelled("interrupted at t = " + FormatNumber(sim.time()) + " s" +
                                         (summary.checkpointed_at_stop ? " (checkpointed)" : ""));
      break;
    }
    if ((step & 255) == 0) {
      if (checkpointing && options.checkpoint_interval > 0 &&
          std::chrono::duration<double>(s1 - last_checkpoint).count() >=
              options.checkpoint_interval) {
        write_checkpoint(step);
        last_checkpoint = Clock::now();
      }
      if (callbacks.on_progress &&
          std::chrono::duration<double>(s1 - last_progress).count() >= options.progress_interval) {
        last_progress = s1;
        const double elapsed = std::chrono::duration<double>(s1 - start).count();
        Progress p;
        p.phase = "running";
        p.sim_time = sim.time();
        p.end_time = total_steps * scene.dt;
        p.step = step;
        p.steps_per_second = (step - first_step + 1) / std::max(elapsed, 1e-9);
        p.eta_seconds = (total_steps - step) / std::max(p.steps_per_second, 1e-9);
        callbacks.on_progress(p);
      }
    }
  }
  summary.wall_seconds = prior_wall + std::chrono::duration<double>(Clock::now() - start).count();
  summary.cpu_seconds = prior_cpu + ThreadCpuSeconds() - cpu_start;
  summary.steps = sim.step_count();
  summary.profile = sim.profile();
  summary.profile.sampling = sampling_seconds;
  summary.particle_steps_per_second =
      summary.wall_seconds > 0
          ? sim.particle_count() * static_cast<double>(summary.steps) / summary.wall_seconds
          : 0;
  // Never report numbers from a run that blew up.
  if (outcome.status.code() == StatusCode::kDiverged) {
    outcome.samples.clear();
    return outcome;
  }
  outcome.final_state = sim.State();
  if (outcome.status.ok() && options.keep_samples) {
    StatusOr<analysis::RunAnalysis> a = AnalyzeSamples(scene, outcome.samples, summary);
    if (a.ok() && a->valid) {
      summary.analysis = *a;
      summary.delta_k_min = a->delta_k_min;
      summary.delta_k_min_valid = true;
      summary.delta_k_min_definition =
          analysis::DeltaKMinDefinitionName(AnalysisCriteria(scene).delta_k_min_definition);
    }
  }
  return outcome;
}

}  // namespace drum::engine
