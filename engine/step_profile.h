// StepProfile: wall time per stage of the step pipeline (box2d's b2Profile).
#ifndef DRUM_ENGINE_STEP_PROFILE_H_
#define DRUM_ENGINE_STEP_PROFILE_H_

namespace drum::engine {

// Seconds accumulated per stage over all steps profiled.
struct StepProfile {
  double neighbor_search = 0;  // displacement check, cell list, Verlet list, history migration
  double pair_forces = 0;      // particle-particle contacts
  double wall_forces = 0;      // cylinder and end caps
  double integration = 0;      // half kicks and drift
  double sampling = 0;         // observables and safety checks
  long long steps = 0;
  long long rebuilds = 0;
  // The thread team (StepThreads) over the same steps: loops forked, shares
  // the caller ran for a late helper, stalls, loops then run alone, and loops
  // run alone by the TeamGovernor's choice.
  long long team_loops = 0;
  long long team_taken_over = 0;
  long long team_stalls = 0;
  long long team_solo_loops = 0;
  long long team_alone_loops = 0;

  double Total() const {
    return neighbor_search + pair_forces + wall_forces + integration + sampling;
  }
  void Add(const StepProfile& o) {
    neighbor_search += o.neighbor_search;
    pair_forces += o.pair_forces;
    wall_forces += o.wall_forces;
    integration += o.integration;
    sampling += o.sampling;
    steps += o.steps;
    rebuilds += o.rebuilds;
    team_loops += o.team_loops;
    team_taken_over += o.team_taken_over;
    team_stalls += o.team_stalls;
    team_solo_loops += o.team_solo_loops;
    team_alone_loops += o.team_alone_loops;
  }
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_STEP_PROFILE_H_
