#include "engine/analysis/stop_rule.h"

namespace drum::analysis {

const char* StopVerdictName(StopVerdict v) {
  switch (v) {
    case StopVerdict::kUndecided:
      return "undecided";
    case StopVerdict::kDiscrete:
      return "discrete";
    case StopVerdict::kContinuous:
      return "continuous";
    case StopVerdict::kSlipping:
      return "slipping";
  }
  return "undecided";
}

StopVerdict DecideRegime(const RunAnalysis& a, double window_turns, const StopRuleParams& params) {
  if (!a.valid) return StopVerdict::kUndecided;
  const bool long_enough = window_turns >= params.flow_window_turns;
  if (a.regime == Regime::kSlipping) {
    return long_enough ? StopVerdict::kSlipping : StopVerdict::kUndecided;
  }
  if (a.regime == Regime::kDiscrete && a.regime_strict == Regime::kDiscrete &&
      a.gaps >= params.decided_gaps) {
    return StopVerdict::kDiscrete;
  }
  if (a.regime == Regime::kContinuous && a.regime_strict == Regime::kContinuous &&
      a.gaps_returned == 0 && a.gaps_returned_strict == 0 && long_enough) {
    return StopVerdict::kContinuous;
  }
  return StopVerdict::kUndecided;
}

}  // namespace drum::analysis
