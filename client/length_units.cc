#include "client/length_units.h"

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <utility>
#include <vector>

namespace drum::client {

namespace {

std::string Number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

}  // namespace

StatusOr<double> ParseAmplitudeUm(const std::string& flag, const std::string& text) {
  // Longest suffixes first: "mm" and "um" before "m".
  static const std::vector<std::pair<std::string, double>> kUnits = {
      {"\u00b5m", 1.0}, {"\u03bcm", 1.0}, {"um", 1.0}, {"nm", 1e-3}, {"mm", 1e3}, {"m", 1e6}};
  const std::string allowed =
      "allowed: a number with a unit, e.g. 0.8um, 800nm, 8e-7m (or 0.0008mm), or a bare number "
      "of micrometres";
  std::string number = text;
  double scale = 1.0;
  bool bare = true;
  for (const auto& [suffix, to_um] : kUnits) {
    if (text.size() > suffix.size() &&
        text.compare(text.size() - suffix.size(), suffix.size(), suffix) == 0) {
      number = text.substr(0, text.size() - suffix.size());
      scale = to_um;
      bare = false;
      break;
    }
  }
  char* end = nullptr;
  const double v = std::strtod(number.c_str(), &end);
  if (number.empty() || end != number.c_str() + number.size() || !std::isfinite(v)) {
    return Status::InvalidArgument(flag + " " + text + ": not a length; " + allowed);
  }
  if (bare && v != 0 && std::fabs(v) < kSmallestBareAmplitudeUm) {
    return Status::InvalidArgument(
        flag + " " + text + ": a bare number is micrometres, so this reads as " + Number(v) +
        " um = " + Number(v * 1e-6) + " m; if you meant " + Number(v) + " m = " + Number(v * 1e6) +
        " um, write " + text + "m (or " + Number(v * 1e6) + "um). Bare amplitudes below " +
        Number(kSmallestBareAmplitudeUm) + " um are refused; give a unit to mean one");
  }
  return v * scale;
}

CLI::Validator AmplitudeInMicrometres() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        StatusOr<double> um = ParseAmplitudeUm("value", text);
        if (!um.ok()) return um.status().message();
        char buf[64];
        std::snprintf(buf, sizeof buf, "%.17g", *um);
        text = buf;
        return std::string();
      },
      "LENGTH (um unless a unit: um, nm, m, mm)");
}

}  // namespace drum::client
