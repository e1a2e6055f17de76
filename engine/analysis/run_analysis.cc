#include "engine/analysis/run_analysis.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <sstream>

namespace drum::analysis {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}  // namespace

const char* RegimeName(Regime r) {
  switch (r) {
    case Regime::kDiscrete:
      return "discrete";
    case Regime::kContinuous:
      return "continuous";
    case Regime::kSlipping:
      return "slipping";
  }
  return "continuous";
}

const char* DeltaKMinDefinitionName(DeltaKMinDefinition d) {
  switch (d) {
    case DeltaKMinDefinition::kLowest:
      return "lowest";
    case DeltaKMinDefinition::kGapMean:
      return "gap_mean";
    case DeltaKMinDefinition::kGapMedian:
      return "gap_median";
  }
  return "gap_mean";
}

bool ParseDeltaKMinDefinition(const std::string& name, DeltaKMinDefinition* out) {
  for (DeltaKMinDefinition d : {DeltaKMinDefinition::kLowest, DeltaKMinDefinition::kGapMean,
                                DeltaKMinDefinition::kGapMedian}) {
    if (name == DeltaKMinDefinitionName(d)) {
      *out = d;
      return true;
    }
  }
  return false;
}

namespace {

// The inputs AnalyzeRun accepts: a window inside [0, 1], a positive energy scale, a
// finite or unknown (NaN) floor, samples finite and in time order.
Status CheckAnalysisInputs(const std::vector<engine::Sample>& samples, double window_start,
                           double window_end, double energy_scale_j, double vibration_floor_j) {
  if (!std::isfinite(window_start) || !std::isfinite(window_end) || window_start < 0 ||
      window_end > 1 || window_start >= window_end) {
    std::ostringstream os;
    os << "steady window [" << window_start << ", " << window_end
       << "] is invalid (allowed: fractions of the run with 0 <= start < end <= 1)";
    return Status::InvalidArgument(os.str());
  }
  if (!std::isfinite(energy_scale_j) || energy_scale_j <= 0) {
    std::ostringstream os;
    os << "energy scale " << energy_scale_j << " J is invalid (allowed: finite, > 0)";
    return Status::InvalidArgument(os.str());
  }
  if (std::isinf(vibration_floor_j)) {
    return Status::InvalidArgument(
        "vibration floor is infinite (allowed: finite J, or NaN for unknown)");
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    const engine::Sample& s = samples[i];
    if (!std::isfinite(s.time) || !std::isfinite(s.kinetic_translational) ||
        !std::isfinite(s.kinetic_rigid)) {
      return Status::InvalidArgument("sample " + std::to_string(i) +
                                     " has a non-finite time or kinetic energy");
    }
    if (i > 0 && s.time < samples[i - 1].time) {
      return Status::InvalidArgument("sample " + std::to_string(i) +
                                     " has a time earlier than the previous sample");
    }
  }
  return Status::Ok();
}

// Delta K_min by the scene's definition, from the statistics set so far.
void ChooseDeltaKMin(DeltaKMinDefinition definition, RunAnalysis* out) {
  switch (definition) {
    case DeltaKMinDefinition::kLowest:
      out->delta_k_min = out->delta_k_min_lowest;
      break;
    case DeltaKMinDefinition::kGapMean:
      out->delta_k_min = out->delta_k_min_gap_mean;
      break;
    case DeltaKMinDefinition::kGapMedian:
      out->delta_k_min = out->delta_k_min_gap_median;
      break;
  }
}

// The peak of each excursion of `e` above `enter` that ends below `leave`.
std::vector<size_t> FindPeaks(const std::vector<double>& e, double enter, double leave) {
  std::vector<size_t> peaks;
  bool inside = false;
  for (size_t j = 0; j < e.size(); ++j) {
    if (!inside) {
      if (e[j] > enter) {
        inside = true;
        peaks.push_back(j);
      }
    } else {
      if (e[j] > e[peaks.back()]) peaks.back() = j;
      if (e[j] < leave) inside = false;
    }
  }
  return peaks;
}

// The return test on every gap between consecutive peaks, the regimes it decides,
// and the gap statistics of Delta K_min.
void TestGaps(const std::vector<double>& e, const std::vector<size_t>& peaks, double return_level,
              double strict_level, const RegimeCriteria& criteria, RunAnalysis* out) {
  for (size_t p = 0; p + 1 < peaks.size(); ++p) {
    double gap_min = std::numeric_limits<double>::infinity();
    for (size_t j = peaks[p] + 1; j < peaks[p + 1]; ++j) gap_min = std::min(gap_min, e[j]);
    ++out->gaps;
    out->gap_minima.push_back(gap_min);
    if (gap_min <= return_level) ++out->gaps_returned;
    if (gap_min <= strict_level) ++out->gaps_returned_strict;
  }
  if (peaks.size() >= 2) {
    auto discrete = [&](int returned) {
      return out->gaps > 0 && returned >= criteria.min_return_fraction * out->gaps - 1e-12;
    };
    out->regime = discrete(out->gaps_returned) ? Regime::kDiscrete : Regime::kContinuous;
    out->regime_strict =
        discrete(out->gaps_returned_strict) ? Regime::kDiscrete : Regime::kContinuous;
  }
  if (!out->gap_minima.empty()) {
    double sum = 0;
    for (double g : out->gap_minima) sum += g;
    out->delta_k_min_gap_mean = sum / static_cast<double>(out->gap_minima.size());
    std::vector<double> sorted = out->gap_minima;
    std::sort(sorted.begin(), sorted.end());
    const size_t n = sorted.size();
    out->delta_k_min_gap_median =
        n % 2 == 1 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
    ChooseDeltaKMin(criteria.delta_k_min_definition, out);
  }
}

// Onsets, ends and the surface angles around each avalanche (the angles only
// for a discrete run).
void FindAvalanches(const std::vector<engine::Sample>& samples, const std::vector<size_t>& idx,
                    const std::vector<double>& e, const std::vector<size_t>& peaks, double base,
                    RunAnalysis* out) {
  const size_t m = e.size();
  double sum_before = 0, sum_after = 0;
  int n_angles = 0;
  for (size_t peak : peaks) {
    Avalanche av;
    av.peak_time = samples[idx[peak]].time;
    av.peak_excess = e[peak];
    av.onset_time = av.end_time = kNaN;
    long onset = -1, end = -1;
    for (long j = static_cast<long>(peak) - 1; j >= 0; --j) {
      if (e[j] <= base) {
        onset = j;
        break;
      }
    }
    for (size_t j = peak + 1; j < m; ++j) {
      if (e[j] <= base) {
        end = static_cast<long>(j);
        break;
      }
    }
    if (onset >= 0) av.onset_time = samples[idx[onset]].time;
    if (end >= 0) av.end_time = samples[idx[end]].time;
    if (onset >= 0 && end >= 0) {
      const double before = samples[idx[onset]].surface_angle;
      const double after = samples[idx[end]].surface_angle;
      if (std::isfinite(before) && std::isfinite(after)) {
        sum_before += before;
        sum_after += after;
        ++n_angles;
      }
    }
    out->avalanches.push_back(av);
  }
  if (out->regime == Regime::kDiscrete && n_angles > 0) {
    out->angles_valid = true;
    out->surface_angle_before = sum_before / n_angles;
    out->surface_angle_after = sum_after / n_angles;
  }
}

StatusOr<RunAnalysis> AnalyzeWindow(const std::vector<engine::Sample>& samples, double window_start,
                                    double window_end, double energy_scale_j,
                                    const RegimeCriteria& criteria, double vibration_floor_j) {
  DRUM_RETURN_IF_ERROR(
      CheckAnalysisInputs(samples, window_start, window_end, energy_scale_j, vibration_floor_j));
  RunAnalysis out;
  out.vibration_floor_measured = !std::isnan(vibration_floor_j);
  out.vibration_floor = out.vibration_floor_measured ? vibration_floor_j : 0.0;
  out.delta_k_min = out.delta_k_min_time = out.excess_max = kNaN;
  out.delta_k_min_lowest = out.delta_k_min_gap_mean = out.delta_k_min_gap_median = kNaN;
  out.mean_avalanche_period = out.surface_angle_before = out.surface_angle_after = kNaN;
  if (samples.empty()) return out;
  const double duration = samples.back().time;
  out.window_start_s = window_start * duration;
  out.window_end_s = window_end * duration;
  const double tol = 1e-12 * std::max(1.0, std::abs(duration));
  std::vector<size_t> idx;
  for (size_t i = 0; i < samples.size(); ++i) {
    if (samples[i].time >= out.window_start_s - tol && samples[i].time <= out.window_end_s + tol) {
      idx.push_back(i);
    }
  }
  out.window_samples = static_cast<int>(idx.size());
  if (idx.empty()) return out;
  out.valid = true;

  const size_t m = idx.size();
  std::vector<double> e(m);
  size_t j_min = 0, j_max = 0;
  for (size_t j = 0; j < m; ++j) {
    const engine::Sample& s = samples[idx[j]];
    e[j] = s.kinetic_translational - s.kinetic_rigid;
    if (e[j] < e[j_min]) j_min = j;
    if (e[j] > e[j_max]) j_max = j;
  }
  const double e_min = e[j_min], e_max = e[j_max];
  out.delta_k_min_lowest = e_min;
  out.delta_k_min_time = samples[idx[j_min]].time;
  out.excess_max = e_max;
  // Without gaps the window has one minimum; the gap statistics are set below when
  // there are gaps.
  out.delta_k_min_gap_mean = out.delta_k_min_gap_median = e_min;
  ChooseDeltaKMin(criteria.delta_k_min_definition, &out);
  const double range = e_max - e_min;
  // "Back to K_rigid": the level a gap between avalanches must reach. A window with
  // fewer than two excursions is judged by whether the bed co-rotates anywhere in it
  // (a build-up longer than the window, or one avalanche and its build-up).
  const double return_level =
      std::max(criteria.return_abs * energy_scale_j, criteria.return_rel * e_max);
  out.regime = e_min <= return_level ? Regime::kDiscrete : Regime::kContinuous;
  // The strict test: within strict_return energy scales of the vibration floor.
  const double strict_level = out.vibration_floor + criteria.strict_return * energy_scale_j;
  out.regime_strict = e_min <= strict_level ? Regime::kDiscrete : Regime::kContinuous;
  if (!(range >= criteria.min_excursion * energy_scale_j) || range <= 0) return out;

  // Excursions with hysteresis; remember each one's peak.
  const double enter = e_min + criteria.peak_level * range;
  const double leave = e_min + criteria.exit_level * range;
  const double base = e_min + criteria.base_level * range;
  const std::vector<size_t> peaks = FindPeaks(e, enter, leave);
  out.avalanche_count = static_cast<int>(peaks.size());
  if (peaks.size() >= 2) {
    out.mean_avalanche_period =
        (samples[idx[peaks.back()]].time - samples[idx[peaks.front()]].time) /
        static_cast<double>(peaks.size() - 1);
  }

  TestGaps(e, peaks, return_level, strict_level, criteria, &out);

  FindAvalanches(samples, idx, e, peaks, base, &out);
  return out;
}

// The median of K / K_rigid over the window's samples with K_rigid > 0; NaN if none.
double MedianRigidRatio(const std::vector<engine::Sample>& samples, const RunAnalysis& a) {
  const double tol = 1e-12 * std::max(1.0, std::abs(a.window_end_s));
  std::vector<double> ratios;
  for (const engine::Sample& s : samples) {
    if (s.time < a.window_start_s - tol || s.time > a.window_end_s + tol) continue;
    if (s.kinetic_rigid > 0) ratios.push_back(s.kinetic_translational / s.kinetic_rigid);
  }
  if (ratios.empty()) return kNaN;
  std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
  return ratios[ratios.size() / 2];
}

}  // namespace

StatusOr<RunAnalysis> AnalyzeRun(const std::vector<engine::Sample>& samples, double window_start,
                                 double window_end, double energy_scale_j,
                                 const RegimeCriteria& criteria, double vibration_floor_j) {
  StatusOr<RunAnalysis> analyzed =
      AnalyzeWindow(samples, window_start, window_end, energy_scale_j, criteria, vibration_floor_j);
  if (!analyzed.ok() || !analyzed->valid) return analyzed;
  RunAnalysis& out = *analyzed;
  out.median_rigid_ratio = MedianRigidRatio(samples, out);
  const double window_turns =
      criteria.omega * (out.window_end_s - out.window_start_s) / (2 * std::numbers::pi);
  const bool long_enough = !(criteria.omega > 0) || window_turns >= criteria.slipping_min_turns;
  if (long_enough && out.median_rigid_ratio < criteria.slipping_ratio) {
    // The bed does not co-rotate: the wall slides under it. No avalanche cycle,
    // so no Delta K_min and no angles.
    out.regime = out.regime_strict = Regime::kSlipping;
    out.delta_k_min = out.delta_k_min_lowest = out.delta_k_min_time = kNaN;
    out.delta_k_min_gap_mean = out.delta_k_min_gap_median = kNaN;
    out.angles_valid = false;
    out.surface_angle_before = out.surface_angle_after = kNaN;
  }
  return out;
}

}  // namespace drum::analysis
