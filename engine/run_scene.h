// RunScene: the whole life of one run: fill (or load a cached settled bed, or
// place explicit particles), settle, then the rotating phase with sampling.
//
// Thread safety: RunScene is reentrant; each call owns its Simulation. The
// callbacks run on the calling thread, synchronously, between steps: keep them
// short (the service copies the sample into a queue and returns).
#ifndef DRUM_ENGINE_RUN_SCENE_H_
#define DRUM_ENGINE_RUN_SCENE_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "base/status.h"
#include "engine/analysis/run_analysis.h"
#include "engine/analysis/stop_rule.h"
#include "engine/cost_limits.h"
#include "engine/particle_state.h"
#include "engine/sample.h"
#include "engine/scene.h"
#include "engine/step_profile.h"
#include "engine/vec3.h"
#include "engine/vtk_writer.h"

namespace drum::engine {

struct Progress {
  const char* phase = "";  // "settling" or "running"
  double sim_time = 0;     // s into the phase
  double end_time = 0;     // s, the phase's planned length (settling: its maximum)
  int64_t step = 0;        // steps into the phase
  double steps_per_second = 0;
  double eta_seconds = 0;  // wall seconds left in the run; while settling an upper
                           // bound (settling to its limit, then the rotating phase)
};

struct RunOptions {
  std::string bed_cache_dir;  // where settled beds are kept; empty: no cache
  std::string snapshot_dir;   // ParaView .vtp/.pvd output; empty: none
  // The snapshots' encoding, and whether a drum part (cylinder and caps at each
  // snapshot's phase) goes beside the grains (engine/vtk_writer.h).
  VtkFormat snapshot_format = VtkFormat::kAscii;
  bool snapshot_drum = true;
  // Threads sharing each step of the rotating phase (Simulation::SetThreads);
  // any count gives the same samples, bit for bit. Settling runs on one.
  int threads = 1;
  // For tests: the team runs alone for 16 loops every this many (0: only
  // after a stall), which any thread count must survive with the same bits.
  int team_backoff_period = 0;
  // Whether the team's TeamGovernor may run steps on the caller alone when
  // that measures faster (engine/team_governor.h); off: always the team.
  bool team_governed = true;
  // For tests: Simulation::SetChunkedTeamContacts (0: the default).
  int64_t team_chunked_contacts = 0;
  double progress_interval = 0.5;  // wall seconds between on_progress calls
  bool keep_samples = true;        // collect samples into RunOutcome::samples
  // Checkpoints (engine/checkpoint.h). With a path, RunScene resumes from the
  // file when it holds a valid checkpoint of this scene and build (else starts
  // from the beginning, with a warning unless there was no file), writes a
  // checkpoint every checkpoint_interval wall seconds of the rotating phase
  // (0: none) and one when RunCallbacks::checkpoint_and_stop asks for it. The
  // file is left in place at the end: the caller removes it.
  std::string checkpoint_path;
  double checkpoint_interval = 0;  // wall s
  // When set, RunScene refuses (RESOURCE_EXHAUSTED, CheckSceneCost) a scene over
  // these limits before allocating anything: the last line of defence for a
  // scene that reached a worker without the service's check (e.g. stored before
  // the limits existed, and requeued at every start).
  std::optional<CostLimits> cost_limits;
};

struct RunCallbacks {
  std::function<void(const Sample&)> on_sample;      // each finished sample
  std::function<void(const Progress&)> on_progress;  // throttled by progress_interval
  const std::atomic<bool>* cancel = nullptr;         // set true to stop within one step
  // Set before `cancel` (cancel stored with memory_order_release): in the
  // rotating phase the stop then writes a checkpoint first (summary
  // checkpointed_at_stop); while settling there is nothing to checkpoint and
  // the run just stops. The outcome is CANCELLED either way.
  const std::atomic<bool>* checkpoint_and_stop = nullptr;
  // Called on the run's thread just before a checkpoint is written, so the
  // caller can make every sample emitted so far durable (the service flushes
  // its sample batch); returning false skips this checkpoint.
  std::function<bool()> before_checkpoint;
};

struct RunSummary {
  int64_t settle_steps = 0;
  int64_t steps = 0;  // rotating-phase steps
  // Why the rotating phase ended: "length" (time.turns / time.duration reached)
  // or "decided" (time.stop = "decided": the regime was settled first, as
  // stop_verdict says); stop_time is the simulated time of the last step (s,
  // from the end of settling).
  std::string stop_reason = "length";
  std::string stop_verdict;
  double stop_time = 0;
  double settle_wall_seconds = 0;
  double wall_seconds = 0;               // rotating phase
  double cpu_seconds = 0;                // rotating phase, this thread's CPU time
  double particle_steps_per_second = 0;  // rotating phase
  double delta_k_min = 0;                // J, the window's statistic analysis.delta_k_min names
  bool delta_k_min_valid = false;        // false when the window holds no sample
  // The vibration floor (engine/vibration_probe.h): J, the mean K - K_rigid of the
  // level bed in a resting drum under the run's forcing; 0 without vibration.
  // Unmeasured (NaN, vibration_floor_measured false) for explicit particles or
  // analysis.vibration_floor_time = 0.
  double vibration_floor = 0;
  bool vibration_floor_measured = false;
  double vibration_response_ratio = 0;  // floor / M (2 pi f A)^2 / 4; NaN without vibration
  int64_t vibration_probe_steps = 0;
  double vibration_probe_wall_seconds = 0;
  analysis::RunAnalysis analysis;      // regime, avalanches, angles (valid: analysis.valid)
  std::string delta_k_min_definition;  // analysis.delta_k_min of the scene that made delta_k_min
  bool bed_from_cache = false;
  std::string bed_cache_file;
  int64_t resumed_from_step = 0;      // > 0: this attempt continued a checkpoint at that step
  int checkpoints_written = 0;        // by this attempt
  bool checkpointed_at_stop = false;  // checkpoint_and_stop was honoured with a checkpoint
  double dt_over_critical = 0;        // dt / dt_crit for the stiffest contact
  std::vector<std::string> warnings;  // e.g. dt near the stability limit
  StepProfile profile;                // rotating phase
};

struct RunOutcome {
  Status status;  // OK, CANCELLED, DIVERGED (reason in the message), INVALID_ARGUMENT
  RunSummary summary;
  std::vector<Sample> samples;  // when RunOptions::keep_samples
  std::vector<ParticleState> final_state;
};

RunOutcome RunScene(const Scene& scene, const RunOptions& options, const RunCallbacks& callbacks);

// The level bed a filled scene's rotating phase starts from (before any
// filling.pre_rotation_deg): the cached settled bed or a fresh filling settled
// now (and cached), as RunScene makes it; explicit particles as given. For
// tools that probe a scene's bed (`drumsim vibration-response`).
StatusOr<std::vector<ParticleState>> SettledBed(const Scene& scene, const RunOptions& options,
                                                const RunCallbacks& callbacks = {});

// The analysis constants a scene sets (analysis.strict_return_threshold,
// analysis.delta_k_min; the rest are RegimeCriteria's defaults).
analysis::RegimeCriteria AnalysisCriteria(const Scene& scene);
// AnalyzeRun of `samples` with the scene's window, energy scale (m g d) and
// criteria, and summary's vibration floor: what RunScene stores, and what
// `drumsim analyze` recomputes from a run's samples.
StatusOr<analysis::RunAnalysis> AnalyzeSamples(const Scene& scene,
                                               const std::vector<Sample>& samples,
                                               const RunSummary& summary);

// Decided stops (time.stop = "decided", engine/analysis/stop_rule.h). RunScene
// asks StopVerdictAt after every kDecidedStopCheckSamples-th sample that ends
// before the run's last step; ReplayDecidedStop asks it the same way of a
// finished run's samples, so one full-length run also tells where, and with
// what answer, the same run under time.stop = "decided" ends (its samples are
// a prefix of the full run's).
inline constexpr int64_t kDecidedStopCheckSamples = 10;

// The stop rule's verdict on `samples` (the samples so far, the last one just
// emitted), whatever scene.stop says: AnalyzeSamples of them, with the steady
// window's span in drum turns as of the last sample's time. The analysis goes
// into *analysis when it is not null; an analysis that fails is undecided.
analysis::StopVerdict StopVerdictAt(const Scene& scene, const std::vector<Sample>& samples,
                                    const RunSummary& summary,
                                    analysis::RunAnalysis* analysis = nullptr);

struct DecidedStop {
  bool decided = false;  // false: no verdict before the run's last step
  size_t samples = 0;    // the samples the decided run keeps (all of them when undecided)
  int64_t step = 0;      // the step of the last of them
  double time = 0;       // s, its time: the decided run's stop_time
  analysis::StopVerdict verdict = analysis::StopVerdict::kUndecided;
  // What the decided run reports: AnalyzeSamples of its samples.
  analysis::RunAnalysis analysis;
};

// Where a run of `scene` under time.stop = "decided" stops, replayed over
// `samples`: the samples of a run of the same scene (its vibration floor in
// `summary`), at its full length or any prefix of it. Undecided when no check
// before the scene's last step gives a verdict (then the analysis is that of
// all the samples). INVALID_ARGUMENT for no samples or an analysis that fails.
StatusOr<DecidedStop> ReplayDecidedStop(const Scene& scene, const std::vector<Sample>& samples,
                                        const RunSummary& summary);

// The summary as stored and shown (summary.json of `drumsim run`, the store's
// runs.summary_json, `drumsim get`) is drum.v1.RunSummary, converted outside
// the engine by convert/summary_conversion.h (SummaryToProto).

// The build version string stamped into summaries ("0.1.0+<git describe>").
const char* BuildVersion();

}  // namespace drum::engine

#endif  // DRUM_ENGINE_RUN_SCENE_H_
