#include "engine/analysis/flow_onset.h"

#include <algorithm>
#include <cstdio>
#include <map>

namespace drum::analysis {

namespace {

std::string Rpm(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace

FlowOnset FindFlowOnset(std::vector<SpeedRegimes> speeds) {
  std::map<double, SpeedRegimes> merged;  // by speed, ascending
  for (const SpeedRegimes& s : speeds) {
    if (s.seeds <= 0) continue;
    SpeedRegimes& m = merged[s.omega_rpm];
    m.omega_rpm = s.omega_rpm;
    m.seeds += s.seeds;
    m.continuous += s.continuous;
  }
  FlowOnset out;
  if (merged.empty()) return out;
  std::vector<double> omega, fraction;
  for (const auto& [w, s] : merged) {
    omega.push_back(w);
    fraction.push_back(static_cast<double>(s.continuous) / s.seeds);
  }
  // k: the lowest index with fraction[j] >= 1/2 for every j >= k.
  size_t k = omega.size();
  while (k > 0 && fraction[k - 1] >= 0.5) --k;
  if (k == omega.size()) {
    out.outcome = FlowOnsetOutcome::kNever;
    out.omega_rpm = omega.back();
  } else if (k == 0) {
    out.outcome = FlowOnsetOutcome::kAlways;
    out.omega_rpm = omega.front();
  } else {
    const double w0 = omega[k - 1], w1 = omega[k], f0 = fraction[k - 1], f1 = fraction[k];
    out.outcome = FlowOnsetOutcome::kBetween;
    out.low_rpm = w0;
    out.high_rpm = w1;
    out.omega_rpm = w0 + (0.5 - f0) / (f1 - f0) * (w1 - w0);  // f0 < 1/2 <= f1
  }
  return out;
}

std::string FormatFlowOnset(const FlowOnset& onset) {
  char buf[64];
  switch (onset.outcome) {
    case FlowOnsetOutcome::kBetween:
      std::snprintf(buf, sizeof buf, "%.2f [%s, %s]", onset.omega_rpm, Rpm(onset.low_rpm).c_str(),
                    Rpm(onset.high_rpm).c_str());
      return buf;
    case FlowOnsetOutcome::kAlways:
      return "<= " + Rpm(onset.omega_rpm) + " (always)";
    case FlowOnsetOutcome::kNever:
      return "> " + Rpm(onset.omega_rpm) + " (never)";
    case FlowOnsetOutcome::kNoData:
      break;
  }
  return "no data";
}

}  // namespace drum::analysis
