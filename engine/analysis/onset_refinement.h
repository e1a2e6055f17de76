// The onset of continuous flow searched by bisection (drumsim sweep submit
// --refine onset; docs/analysis.md, "The refined onset"). Pure functions of
// finished results, so the speeds a sweep runs next, and the onset it reports,
// depend only on which results are in, never on the order they came in.
//
// One chain per (forcing, seed): its points are drum speeds with a regime by one
// test (the strict return test of the runs, or any other the caller chooses).
//
//  - Onset of one seed. Over the chain's classified points sorted by speed
//    (continuous or discrete; a failed, cancelled or unclassified point is listed
//    and otherwise ignored), the onset is the lowest speed from which the seed
//    flows continuously at that and every higher speed. Its bracket is (the
//    highest discrete speed, that speed]: outcome kBetween, omega = the bracket's
//    midpoint. Every speed continuous: kAlways (onset <= the lowest speed). The
//    highest speed discrete: kNever (onset > the highest speed).
//  - Intermittency. A continuous speed below the bracket (the regime flips back
//    to discrete at a higher speed; with kNever, any continuous speed) is listed
//    in intermittent_rpm: the onset is the top-most change, and the flips below
//    it are reported, not hidden.
//  - Next speed. While any point of the chain is unfinished, none. Otherwise,
//    with a kBetween bracket wider than the tolerance, its midpoint, unless the
//    chain already has a point there (a midpoint that failed or could not be
//    classified: the chain is stalled, reported so). One bisection step halves
//    the bracket, so a coarse bracket of width w needs ceil(log2(w / tolerance))
//    points to converge.
//  - Seeds combined. With S seeds that have an onset, seed s contributes the
//    interval (lo_s, hi_s] (kAlways: lo = -inf; kNever: hi = +inf). The combined
//    bracket is (lo_(m), hi_(m)], m = ceil(S/2) - 1 in ascending order: at every
//    speed >= hi_(m) at least half of the seeds are known to flow, at every speed
//    <= lo_(m) more than half are known not to. kBetween when both ends are
//    finite (omega = the midpoint), kAlways when lo_(m) is -inf, kNever when
//    hi_(m) is +inf. The spread lists the lowest lo and the highest hi.
#ifndef DRUM_ENGINE_ANALYSIS_ONSET_REFINEMENT_H_
#define DRUM_ENGINE_ANALYSIS_ONSET_REFINEMENT_H_

#include <optional>
#include <string>
#include <vector>

namespace drum::analysis {

// The regime of one point by the chosen test; kUnclassified for a point that
// did not succeed or whose test gave no answer (e.g. a slipping bed).
enum class PointRegime { kDiscrete, kContinuous, kUnclassified };
// "discrete", "continuous", "" (unclassified).
PointRegime PointRegimeFromName(const std::string& name);

struct ChainPoint {
  double omega_rpm = 0;
  bool finished = false;                            // terminal (SUCCEEDED, FAILED or CANCELLED)
  PointRegime regime = PointRegime::kUnclassified;  // meaningful when finished
};

enum class OnsetOutcome { kBetween, kAlways, kNever, kNoData };
// "between", "always", "never", "no_data".
const char* OnsetOutcomeName(OnsetOutcome o);

struct OnsetBracket {
  OnsetOutcome outcome = OnsetOutcome::kNoData;
  // rpm. kBetween: the bracket (low, high] and its midpoint. kAlways: high =
  // the lowest speed, low = -inf, omega = high. kNever: low = the highest
  // speed, high = +inf, omega = low.
  double omega_rpm = 0, low_rpm = 0, high_rpm = 0;
};

struct ChainOnset {
  OnsetBracket onset;
  std::vector<double> intermittent_rpm;  // continuous speeds below the bracket, ascending
  std::vector<double> unclassified_rpm;  // finished points without a regime, ascending
  bool pending = false;                  // some point of the chain is unfinished
  bool converged = false;                // kBetween and high - low <= the tolerance
  bool stalled = false;            // the next midpoint already has a point that gave no regime
  std::optional<double> next_rpm;  // the speed to run next (see the header comment)
};

// One chain's onset and next speed. `tolerance_rpm` > 0.
ChainOnset RefineChain(const std::vector<ChainPoint>& points, double tolerance_rpm);

struct CombinedOnset {
  OnsetBracket onset;
  int seeds = 0;                                   // chains that have an onset (not kNoData)
  double spread_low_rpm = 0, spread_high_rpm = 0;  // lowest lo, highest hi over those chains
};

// The seeds' onsets combined (see the header comment); kNoData without any.
CombinedOnset CombineChains(const std::vector<OnsetBracket>& chains);

// "3.81 (3.75, 3.88]", "<= 1.5 (always)", "> 7 (never)", "no data".
std::string FormatOnsetBracket(const OnsetBracket& onset);

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_ONSET_REFINEMENT_H_
