// The onset of continuous flow from a seeded sweep's regimes: the speed above
// which the bed stops re-sticking between avalanches, read from the regime test
// of every seed (docs/reproduction.md, section 6). A regime-based companion to
// the hinge fit of Delta K_min, which reports where Delta K_min starts to rise
// steeply, not where the gaps stop returning to rest. Pure functions.
#ifndef DRUM_ENGINE_ANALYSIS_FLOW_ONSET_H_
#define DRUM_ENGINE_ANALYSIS_FLOW_ONSET_H_

#include <string>
#include <vector>

namespace drum::analysis {

// One sweep speed: how many seeds ran and how many the regime test called continuous.
struct SpeedRegimes {
  double omega_rpm = 0;
  int seeds = 0;
  int continuous = 0;
};

enum class FlowOnsetOutcome {
  kBetween,  // the onset lies between two measured speeds (bracket [low, high])
  kAlways,   // at least half of the seeds flow at every speed: onset <= the lowest
  kNever,    // at the highest speed fewer than half flow: onset > the highest
  kNoData,   // no speed with a seed
};

struct FlowOnset {
  FlowOnsetOutcome outcome = FlowOnsetOutcome::kNoData;
  // rpm. kBetween: the speed where the fraction of seeds flowing crosses 1/2,
  // interpolated linearly between the bracket's speeds; kAlways / kNever: the
  // lowest / highest speed measured.
  double omega_rpm = 0;
  double low_rpm = 0, high_rpm = 0;  // the bracket (kBetween)
};

// Omega_flow: the lowest measured speed from which at least half of the seeds
// flow continuously at that and every higher speed, interpolated in the
// fraction between the speed before it and it. Speeds may come in any order;
// entries of one speed are summed; speeds with no seeds are ignored.
FlowOnset FindFlowOnset(std::vector<SpeedRegimes> speeds);

// "2.75 [2.5, 3]", "<= 1.5 (always)", "> 7 (never)", "no data".
std::string FormatFlowOnset(const FlowOnset& onset);

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_FLOW_ONSET_H_
