#include "engine/run_scene.h"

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
#include "engine/analysis/stop_rule.h"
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
      StatusOr<std::vector<ParticleState>> cached =
          LoadBed(cache_file, scene.ParticleCount(), BuildVersion());
      if (cached.ok()) {
        *bed = std::move(*cached);
        summary->bed_from_cache = true;
        return Status::Ok();
      }
      if (cached.status().code() != StatusCode::kNotFound) {
        summary->warnings.push_back(cached.status().message() +
                                    "; the bed was settled afresh and the file replaced");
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
    Status saved = SaveBed(cache_file, *bed, BuildVersion());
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
  c.omega = std::abs(scene.omega);
  c.slipping_ratio = scene.slipping_ratio;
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

analysis::StopVerdict StopVerdictAt(const Scene& scene, const std::vector<Sample>& samples,
                                    const RunSummary& summary, analysis::RunAnalysis* analysis) {
  if (samples.empty()) return analysis::StopVerdict::kUndecided;
  StatusOr<analysis::RunAnalysis> a = AnalyzeSamples(scene, samples, summary);
  if (!a.ok()) return analysis::StopVerdict::kUndecided;
  const double window_turns = std::abs(scene.omega) *
                              (scene.steady_window_end - scene.steady_window_start) *
                              samples.back().time / (2.0 * std::numbers::pi);
  analysis::StopRuleParams params;
  params.decided_gaps = scene.decided_gaps;
  params.flow_window_turns = scene.decided_flow_turns;
  if (analysis != nullptr) *analysis = *a;
  return analysis::DecideRegime(*a, window_turns, params);
}

StatusOr<DecidedStop> ReplayDecidedStop(const Scene& scene, const std::vector<Sample>& samples,
                                        const RunSummary& summary) {
  if (samples.empty()) return Status::InvalidArgument("no samples to replay the stop rule over");
  const int64_t total_steps = std::max<int64_t>(1, std::llround(scene.RunDuration() / scene.dt));
  DecidedStop out;
  std::vector<Sample> so_far;
  so_far.reserve(samples.size());
  for (const Sample& s : samples) {
    so_far.push_back(s);
    if (static_cast<int64_t>(so_far.size()) % kDecidedStopCheckSamples != 0) continue;
    if (s.step >= total_steps) break;
    out.verdict = StopVerdictAt(scene, so_far, summary, &out.analysis);
    if (out.verdict != analysis::StopVerdict::kUndecided) {
      out.decided = true;
      out.samples = so_far.size();
      out.step = s.step;
      out.time = s.time;
      return out;
    }
  }
  StatusOr<analysis::RunAnalysis> a = AnalyzeSamples(scene, samples, summary);
  if (!a.ok()) return a.status();
  out.verdict = analysis::StopVerdict::kUndecided;
  out.analysis = *a;
  out.samples = samples.size();
  out.step = samples.back().step;
  out.time = samples.back().time;
  return out;
}

const char* BuildVersion() { return DRUM_BUILD_VERSION; }

namespace {

// One RunScene call as named steps: Check (validation, cost, the dt warning),
// Begin (a checkpoint to resume, or the settled bed, its vibration probe and the
// pre-rotation), Loop (the fixed step pipeline, with sampling, snapshots,
// checkpoints and progress between steps) and Conclude (timings and the
// analysis). Single-threaded; lives for one call.
class SceneRun {
 public:
  SceneRun(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks)
      : scene_(scene), options_(options), callbacks_(callbacks) {}

  RunOutcome Execute() {
    outcome_.status = Check();
    if (!outcome_.status.ok()) return std::move(outcome_);
    sim_.emplace(scene_);
    sim_->SetThreads(options_.threads);
    sim_->SetTeamBackOffPeriod(options_.team_backoff_period);
    sim_->SetTeamGoverned(options_.team_governed);
    sim_->SetChunkedTeamContacts(options_.team_chunked_contacts);
    outcome_.status = Begin();
    if (!outcome_.status.ok()) return std::move(outcome_);
    OpenSnapshots();
    Loop();
    Conclude();
    return std::move(outcome_);
  }

 private:
  Status Check() {
    if (Status st = ValidateScene(scene_); !st.ok()) return st;
    if (options_.cost_limits) {
      if (Status st = CheckSceneCost(scene_, *options_.cost_limits); !st.ok()) return st;
    }
    params_ = DeriveContactParams(scene_);
    summary().dt_over_critical = scene_.dt / params_.dt_critical;
    if (summary().dt_over_critical > kDtWarnFraction) {
      summary().warnings.push_back("time.dt = " + FormatNumber(scene_.dt) + " s is " +
                                   FormatNumber(summary().dt_over_critical) +
                                   " of the dense-bed stability limit (" + params_.limiting_mode +
                                   " contact); results lose accuracy near the limit");
    }
    if (scene_.stop == StopRule::kDecided && !options_.keep_samples) {
      return Status::InvalidArgument(
          "time.stop: value \"decided\" needs the run's samples (RunOptions::keep_samples)");
    }
    total_steps_ = std::max<int64_t>(1, std::llround(scene_.RunDuration() / scene_.dt));
    sample_steps_ = std::max<int64_t>(1, std::llround(scene_.sample_interval / scene_.dt));
    snapshot_steps_ = scene_.snapshot_interval > 0
                          ? std::max<int64_t>(1, std::llround(scene_.snapshot_interval / scene_.dt))
                          : 0;
    return Status::Ok();
  }

  // The state the loop starts from: a checkpoint of an earlier attempt, or a
  // fresh start from the settled bed.
  Status Begin() {
    resume_ = LoadResumePoint(scene_, options_, &*sim_, &summary());
    if (!resume_) return BeginFresh();
    RunSummary& sum = summary();
    sum.settle_steps = resume_->settle_steps;
    sum.settle_wall_seconds = resume_->settle_wall_seconds;
    sum.bed_from_cache = resume_->bed_from_cache;
    sum.warnings = resume_->warnings;  // the first attempt's, which include the dt check's
    sum.resumed_from_step = resume_->step;
    energy_limit_ = resume_->energy_limit;
    sum.vibration_floor_measured = !std::isnan(resume_->vibration_floor);
    sum.vibration_floor = sum.vibration_floor_measured ? resume_->vibration_floor : 0.0;
    acc_.sum = resume_->acc_sum;
    acc_.count = resume_->acc_count;
    sample_index_ = resume_->sample_index;
    first_step_ = resume_->step + 1;
    sampling_seconds_ = resume_->sampling_seconds;
    prior_wall_ = resume_->wall_seconds;
    prior_cpu_ = resume_->cpu_seconds;
    if (options_.keep_samples) outcome_.samples = std::move(resume_->samples);
    return Status::Ok();
  }

  Status BeginFresh() {
    std::vector<ParticleState> bed;
    if (Status st = PrepareBed(scene_, options_, callbacks_, &bed, &summary()); !st.ok()) {
      return st;
    }
    if (Status st = ProbeVibrationFloor(scene_, bed, callbacks_, &summary()); !st.ok()) return st;
    if (scene_.explicit_particles.empty() && scene_.pre_rotation_deg > 0) {
      RotateBedAboutAxis(scene_.pre_rotation_deg * std::numbers::pi / 180.0, &bed);
    }
    sim_->SetState(bed);
    const Energies initial = sim_->ComputeEnergies();
    energy_limit_ =
        scene_.max_energy_factor *
        EnergyScale(scene_, params_, initial.kinetic_translational + initial.kinetic_rotational);
    return Status::Ok();
  }

  void OpenSnapshots() {
    if (snapshot_steps_ == 0 || options_.snapshot_dir.empty()) return;
    VtkSeriesWriter::Options vtk_options;
    vtk_options.format = options_.snapshot_format;
    if (options_.snapshot_drum) vtk_options.drum = DrumWalls::FromScene(scene_);
    vtk_ = std::make_unique<VtkSeriesWriter>(options_.snapshot_dir, vtk_options);
    if (resume_) {
      vtk_->Resume(resume_->snapshots);
    } else {
      Status st = vtk_->Write(0.0, scene_.ParticleRadius(), sim_->State());
      if (!st.ok()) summary().warnings.push_back(st.message());
    }
  }

  // The fixed step pipeline; between steps: cancel, sampling, snapshots,
  // checkpoints and progress. Ends at the last step or with outcome_.status set.
  void Loop() {
    start_ = Clock::now();
    cpu_start_ = ThreadCpuSeconds();
    last_progress_ = last_checkpoint_ = start_;
    const bool checkpointing = !options_.checkpoint_path.empty();
    bool stop_with_checkpoint = false;
    for (int64_t step = first_step_; step <= total_steps_; ++step) {
      if (Status st = sim_->Step(); !st.ok()) {
        outcome_.status = st;
        return;
      }
      if (callbacks_.cancel && callbacks_.cancel->load(std::memory_order_acquire)) {
        if (checkpointing && callbacks_.checkpoint_and_stop &&
            callbacks_.checkpoint_and_stop->load(std::memory_order_relaxed)) {
          stop_with_checkpoint = true;  // after this step's sampling, below
        } else {
          outcome_.status =
              Status::Cancelled("cancelled at t = " + FormatNumber(sim_->time()) + " s");
          return;
        }
      }
      const auto s0 = Clock::now();
      acc_.Add(MeanFieldsNow(sim_->ComputeEnergies()));
      if (step % sample_steps_ == 0) {
        outcome_.status = EmitSample(step);
        if (!outcome_.status.ok()) return;
        if (step < total_steps_ && RegimeDecided()) {
          summary().stop_reason = "decided";
          return;
        }
      }
      if (vtk_ && step % snapshot_steps_ == 0) {
        Warn(vtk_->Write(sim_->time(), scene_.ParticleRadius(), sim_->State()));
      }
      const auto s1 = Clock::now();
      sampling_seconds_ += std::chrono::duration<double>(s1 - s0).count();
      if (stop_with_checkpoint && step < total_steps_) {  // at the last step: just finish
        summary().checkpointed_at_stop = WriteCheckpointAt(step);
        outcome_.status =
            Status::Cancelled("interrupted at t = " + FormatNumber(sim_->time()) + " s" +
                              (summary().checkpointed_at_stop ? " (checkpointed)" : ""));
        return;
      }
      if ((step & 255) == 0) BetweenBlocks(step, s1, checkpointing);
    }
  }

  // Under time.stop = "decided", every kDecidedStopCheckSamples samples: whether the
  // samples so far settle the regime (engine/analysis/stop_rule.h).
  bool RegimeDecided() {
    if (scene_.stop != StopRule::kDecided || sample_index_ % kDecidedStopCheckSamples != 0) {
      return false;
    }
    const analysis::StopVerdict verdict = StopVerdictAt(scene_, outcome_.samples, summary());
    if (verdict == analysis::StopVerdict::kUndecided) return false;
    summary().stop_verdict = analysis::StopVerdictName(verdict);
    return true;
  }

  // The sample that ends at `step`; DIVERGED (and no sample) if the bed blew up.
  Status EmitSample(int64_t step) {
    Sample s;
    s.index = sample_index_++;
    s.time = sim_->time();
    s.step = step;
    acc_.MeansInto(&s);
    SetEndFields(*sim_, &s);
    acc_ = SampleAccumulator();
    const double k = s.kinetic_translational + s.kinetic_rotational;
    if (!std::isfinite(k) || !std::isfinite(s.potential)) {
      return Status::Diverged("non-finite energy at t = " + FormatNumber(s.time) + " s");
    }
    if (k > energy_limit_) {
      return Status::Diverged("runaway kinetic energy " + FormatNumber(k) +
                              " J at t = " + FormatNumber(s.time) +
                              " s exceeds numerics.max_energy_factor x the bed's energy scale = " +
                              FormatNumber(energy_limit_) + " J");
    }
    if (options_.keep_samples) outcome_.samples.push_back(s);
    if (callbacks_.on_sample) callbacks_.on_sample(s);
    return Status::Ok();
  }

  // Every 256 steps: the periodic checkpoint and the progress report.
  void BetweenBlocks(int64_t step, Clock::time_point now, bool checkpointing) {
    if (checkpointing && options_.checkpoint_interval > 0 &&
        std::chrono::duration<double>(now - last_checkpoint_).count() >=
            options_.checkpoint_interval) {
      WriteCheckpointAt(step);
      last_checkpoint_ = Clock::now();
    }
    if (callbacks_.on_progress &&
        std::chrono::duration<double>(now - last_progress_).count() >= options_.progress_interval) {
      last_progress_ = now;
      const double elapsed = std::chrono::duration<double>(now - start_).count();
      Progress p;
      p.phase = "running";
      p.sim_time = sim_->time();
      p.end_time = total_steps_ * scene_.dt;
      p.step = step;
      p.steps_per_second = (step - first_step_ + 1) / std::max(elapsed, 1e-9);
      p.eta_seconds = (total_steps_ - step) / std::max(p.steps_per_second, 1e-9);
      callbacks_.on_progress(p);
    }
  }

  // Everything needed to continue after `step` (its sample emitted), as of now.
  bool WriteCheckpointAt(int64_t step) {
    if (callbacks_.before_checkpoint && !callbacks_.before_checkpoint()) return false;
    const RunSummary& sum = summary();
    RunCheckpoint c;
    c.scene_fingerprint = SceneFingerprint(scene_);
    c.step = step;
    c.sample_index = sample_index_;
    c.acc_sum = acc_.sum;
    c.acc_count = acc_.count;
    c.energy_limit = energy_limit_;
    c.vibration_floor = sum.vibration_floor_measured ? sum.vibration_floor
                                                     : std::numeric_limits<double>::quiet_NaN();
    c.wall_seconds = prior_wall_ + std::chrono::duration<double>(Clock::now() - start_).count();
    c.cpu_seconds = prior_cpu_ + ThreadCpuSeconds() - cpu_start_;
    c.sampling_seconds = sampling_seconds_;
    c.settle_steps = sum.settle_steps;
    c.settle_wall_seconds = sum.settle_wall_seconds;
    c.bed_from_cache = sum.bed_from_cache;
    c.warnings = sum.warnings;
    if (options_.keep_samples) c.samples = outcome_.samples;
    if (vtk_) c.snapshots = vtk_->entries();
    c.simulation_state = sim_->SaveState();
    Status st = WriteCheckpoint(options_.checkpoint_path, c);
    if (!st.ok()) {
      if (summary().warnings.size() < 10) summary().warnings.push_back(st.message());
      return false;
    }
    ++summary().checkpoints_written;
    return true;
  }

  // Timings, and the analysis of a run that ended well. A run that blew up
  // reports no samples and no numbers.
  void Conclude() {
    RunSummary& sum = summary();
    sum.wall_seconds = prior_wall_ + std::chrono::duration<double>(Clock::now() - start_).count();
    sum.cpu_seconds = prior_cpu_ + ThreadCpuSeconds() - cpu_start_;
    sum.steps = sim_->step_count();
    sum.stop_time = sim_->time();
    sum.profile = sim_->profile();
    sum.profile.sampling = sampling_seconds_;
    sum.particle_steps_per_second =
        sum.wall_seconds > 0
            ? sim_->particle_count() * static_cast<double>(sum.steps) / sum.wall_seconds
            : 0;
    if (outcome_.status.code() == StatusCode::kDiverged) {
      outcome_.samples.clear();
      return;
    }
    outcome_.final_state = sim_->State();
    if (!outcome_.status.ok() || !options_.keep_samples) return;
    StatusOr<analysis::RunAnalysis> a = AnalyzeSamples(scene_, outcome_.samples, sum);
    if (a.ok() && a->valid) {
      sum.analysis = *a;
      sum.delta_k_min = a->delta_k_min;
      sum.delta_k_min_valid = std::isfinite(a->delta_k_min);
      sum.delta_k_min_definition =
          analysis::DeltaKMinDefinitionName(AnalysisCriteria(scene_).delta_k_min_definition);
    }
  }

  void Warn(const Status& st) {
    if (!st.ok() && summary().warnings.size() < 10) summary().warnings.push_back(st.message());
  }
  RunSummary& summary() { return outcome_.summary; }

  const Scene& scene_;
  const RunOptions& options_;
  const RunCallbacks& callbacks_;
  RunOutcome outcome_;
  ContactParams params_;
  std::optional<Simulation> sim_;  // after Check: built from the valid scene
  std::optional<RunCheckpoint> resume_;
  std::unique_ptr<VtkSeriesWriter> vtk_;
  int64_t total_steps_ = 0, sample_steps_ = 0, snapshot_steps_ = 0;
  double energy_limit_ = 0;  // J: a sample's K above it ends the run DIVERGED
  SampleAccumulator acc_;
  int64_t sample_index_ = 0;
  int64_t first_step_ = 1;
  double sampling_seconds_ = 0, prior_wall_ = 0, prior_cpu_ = 0;  // s
  Clock::time_point start_, last_progress_, last_checkpoint_;
  double cpu_start_ = 0;  // s of thread CPU time at the loop's start
};

}  // namespace

RunOutcome RunScene(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks) {
  return SceneRun(scene, options, callbacks).Execute();
}

}  // namespace drum::engine
