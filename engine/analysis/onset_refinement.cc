#include "engine/analysis/onset_refinement.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>

namespace drum::analysis {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

std::string Rpm(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

}  // namespace

PointRegime PointRegimeFromName(const std::string& name) {
  if (name == "discrete") return PointRegime::kDiscrete;
  if (name == "continuous") return PointRegime::kContinuous;
  return PointRegime::kUnclassified;
}

const char* OnsetOutcomeName(OnsetOutcome o) {
  switch (o) {
    case OnsetOutcome::kBetween:
      return "between";
    case OnsetOutcome::kAlways:
      return "always";
    case OnsetOutcome::kNever:
      return "never";
    case OnsetOutcome::kNoData:
      break;
  }
  return "no_data";
}

ChainOnset RefineChain(const std::vector<ChainPoint>& points, double tolerance_rpm) {
  ChainOnset out;
  // By speed, ascending. A speed run twice with different answers counts as
  // discrete (the bed re-stuck there at least once).
  std::map<double, PointRegime> classified;
  for (const ChainPoint& p : points) {
    if (!p.finished) {
      out.pending = true;
      continue;
    }
    if (p.regime == PointRegime::kUnclassified) {
      out.unclassified_rpm.push_back(p.omega_rpm);
      continue;
    }
    auto [it, inserted] = classified.emplace(p.omega_rpm, p.regime);
    if (!inserted && p.regime == PointRegime::kDiscrete) it->second = PointRegime::kDiscrete;
  }
  std::sort(out.unclassified_rpm.begin(), out.unclassified_rpm.end());
  if (!classified.empty()) {
    std::vector<double> omega;
    std::vector<bool> flows;
    for (const auto& [w, r] : classified) {
      omega.push_back(w);
      flows.push_back(r == PointRegime::kContinuous);
    }
    // k: the lowest index with every speed from it on continuous.
    size_t k = omega.size();
    while (k > 0 && flows[k - 1]) --k;
    OnsetBracket& b = out.onset;
    if (k == omega.size()) {
      b.outcome = OnsetOutcome::kNever;
      b.low_rpm = b.omega_rpm = omega.back();
      b.high_rpm = kInf;
      // Every continuous speed lies below the highest, discrete one.
      for (size_t j = 0; j < omega.size(); ++j) {
        if (flows[j]) out.intermittent_rpm.push_back(omega[j]);
      }
    } else if (k == 0) {
      b.outcome = OnsetOutcome::kAlways;
      b.high_rpm = b.omega_rpm = omega.front();
      b.low_rpm = -kInf;
    } else {
      b.outcome = OnsetOutcome::kBetween;
      b.low_rpm = omega[k - 1];
      b.high_rpm = omega[k];
      b.omega_rpm = 0.5 * (b.low_rpm + b.high_rpm);
      for (size_t j = 0; j + 1 < k; ++j) {
        if (flows[j]) out.intermittent_rpm.push_back(omega[j]);
      }
    }
  }
  const OnsetBracket& b = out.onset;
  if (b.outcome == OnsetOutcome::kBetween) {
    // A relative slack so a bracket that is the tolerance up to rounding counts as done.
    out.converged = b.high_rpm - b.low_rpm <= tolerance_rpm * (1 + 1e-9);
    if (!out.converged && !out.pending) {
      const double mid = 0.5 * (b.low_rpm + b.high_rpm);
      bool taken = false;
      // A point's speed comes back from its resolved scene (rpm -> rad/s -> rpm), so
      // "already there" allows for the last bits.
      for (const ChainPoint& p : points)
        taken = taken || std::fabs(p.omega_rpm - mid) <= 1e-9 * std::max(1.0, std::fabs(mid));
      if (taken) {
        out.stalled = true;
      } else {
        out.next_rpm = mid;
      }
    }
  }
  return out;
}

CombinedOnset CombineChains(const std::vector<OnsetBracket>& chains) {
  CombinedOnset out;
  std::vector<double> lo, hi;
  for (const OnsetBracket& c : chains) {
    if (c.outcome == OnsetOutcome::kNoData) continue;
    lo.push_back(c.low_rpm);
    hi.push_back(c.high_rpm);
  }
  out.seeds = static_cast<int>(lo.size());
  if (lo.empty()) return out;
  std::sort(lo.begin(), lo.end());
  std::sort(hi.begin(), hi.end());
  const size_t m = (lo.size() + 1) / 2 - 1;
  out.spread_low_rpm = lo.front();
  out.spread_high_rpm = hi.back();
  OnsetBracket& b = out.onset;
  b.low_rpm = lo[m];
  b.high_rpm = hi[m];
  if (std::isinf(b.high_rpm)) {
    b.outcome = OnsetOutcome::kNever;
    b.omega_rpm = b.low_rpm;
  } else if (std::isinf(b.low_rpm)) {
    b.outcome = OnsetOutcome::kAlways;
    b.omega_rpm = b.high_rpm;
  } else {
    b.outcome = OnsetOutcome::kBetween;
    b.omega_rpm = 0.5 * (b.low_rpm + b.high_rpm);
  }
  return out;
}

std::string FormatOnsetBracket(const OnsetBracket& onset) {
  switch (onset.outcome) {
    case OnsetOutcome::kBetween:
      return Rpm(onset.omega_rpm) + " (" + Rpm(onset.low_rpm) + ", " + Rpm(onset.high_rpm) + "]";
    case OnsetOutcome::kAlways:
      return "<= " + Rpm(onset.high_rpm) + " (always)";
    case OnsetOutcome::kNever:
      return "> " + Rpm(onset.low_rpm) + " (never)";
    case OnsetOutcome::kNoData:
      break;
  }
  return "no data";
}

}  // namespace drum::analysis
