// TeamGovernor: whether a run's thread team or its calling thread alone runs
// the next steps, chosen by the wall time per step each way measured in the
// same run (a two-armed bandit over epochs of kEpochSteps steps).
//
// Why: a team of two on a machine whose second core is busy (another process,
// a Slurm job, or a host that time-shares the VM's vCPUs) loses to one thread,
// since every fork-join waits for a descheduled member; the caller alone beside
// sleeping helpers runs at one thread's speed. No signal inside the process
// says which case holds, so the governor measures: it runs the preferred way
// and, every `explore_every` epochs, one epoch the other way, and keeps the
// faster. The team is preferred only when it is kTeamMargin faster (the caller
// alone uses one core, not two). When the same way wins with a wide margin
// again, exploration halves its rate (down to one epoch in kMaxExploreEvery).
//
// Both ways give the same bits (StepThreads' shares write disjoint outputs), so
// the choice changes speed only, never results.
//
// Thread-safety: the simulation's thread only.
#ifndef DRUM_ENGINE_TEAM_GOVERNOR_H_
#define DRUM_ENGINE_TEAM_GOVERNOR_H_

#include <cstdint>

namespace drum::engine {

class TeamGovernor {
 public:
  static constexpr int kEpochSteps = 256;
  static constexpr int kMinExploreEvery = 8;   // epochs
  static constexpr int kMaxExploreEvery = 64;  // epochs
  static constexpr double kTeamMargin = 0.95;  // team time / alone time to prefer the team
  static constexpr double kWideMargin = 0.8;   // loser faster by less: explore less often

  // Whether the current step runs alone.
  bool alone() const { return alone_; }
  // The way that won the last comparison (alone() differs while exploring).
  bool prefers_alone() const { return prefer_alone_; }
  // The wall time of the step just run; may switch the way for the next one.
  void StepTook(double seconds);

  // Epochs run each way, and the switches: for benchmarks and tests.
  int64_t team_epochs() const { return team_epochs_; }
  int64_t alone_epochs() const { return alone_epochs_; }
  // The last epoch's mean wall time per step each way (0 until measured).
  double team_step_seconds() const { return last_[0]; }
  double alone_step_seconds() const { return last_[1]; }

 private:
  void EndEpoch(double mean);

  bool alone_ = false;         // this epoch's way
  bool prefer_alone_ = false;  // the way that won the last comparison
  bool exploring_ = false;     // this epoch runs the other way
  int steps_ = 0;              // of this epoch
  double sum_ = 0;             // its wall seconds
  double last_[2] = {0, 0};    // mean per step: team, alone
  int explore_every_ = kMinExploreEvery;
  // Two team epochs (the first holds the run's warm-up), then one alone.
  int epochs_to_explore_ = 2;
  int64_t team_epochs_ = 0;
  int64_t alone_epochs_ = 0;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_TEAM_GOVERNOR_H_
