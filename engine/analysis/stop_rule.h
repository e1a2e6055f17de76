// The rule by which a run with time.stop = "decided" ends as soon as its regime
// and Delta K_min are settled (docs/analysis.md, "Decided stops").
//
// The run driver re-analyses the samples so far as if the run ended now (the
// steady window is the same fraction of the time so far as of a whole run) and
// asks DecideRegime for a verdict:
//  - discrete: the window holds at least `decided_gaps` gaps between
//    avalanches, and both return tests call it discrete (regime and
//    regime_strict): the stick-slip cycle has repeated often enough to average
//    its gap minima;
//  - continuous: the window spans at least `flow_window_turns` drum turns and no
//    gap in it returns (by either test), both regimes continuous: the flow has
//    not re-stuck for that long;
//  - slipping: the window spans at least `flow_window_turns` turns and the bed
//    does not co-rotate in it (Regime::kSlipping);
//  - otherwise undecided: the run goes on, never past its length.
// A pure function of the analysis: the same samples give the same verdict, so
// the stop step is as deterministic as the samples.
#ifndef DRUM_ENGINE_ANALYSIS_STOP_RULE_H_
#define DRUM_ENGINE_ANALYSIS_STOP_RULE_H_

#include "engine/analysis/run_analysis.h"

namespace drum::analysis {

struct StopRuleParams {
  double decided_gaps = 6;          // scene key time.decided_gaps
  double flow_window_turns = 0.25;  // scene key time.decided_flow_turns
};

enum class StopVerdict { kUndecided, kDiscrete, kContinuous, kSlipping };
const char* StopVerdictName(StopVerdict v);  // "undecided", "discrete", ...

// `a`: AnalyzeRun of the samples so far; window_turns: drum turns the steady
// window spans (Omega x its length / 2 pi).
StopVerdict DecideRegime(const RunAnalysis& a, double window_turns, const StopRuleParams& params);

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_STOP_RULE_H_
