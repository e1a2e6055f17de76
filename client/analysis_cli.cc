#include "client/analysis_cli.h"

#include <filesystem>
#include <sstream>

namespace drum::client {

using analysis::SelkovParams;

void AddAnalysisCommands(CLI::App& app, int* exit_code) {
  AddModelCommands(app, exit_code);
  AddFitCommand(app, exit_code);
  AddPlotCommands(app, exit_code);
}

void AddModelParamOptions(CLI::App* cmd, SelkovParams* p) {
  cmd->add_option("--eps", p->eps, "model time-scale ratio eps (> 0)")->capture_default_str();
  cmd->add_option("--r1", p->r1, "g(Omega) = r1 (Omega + r2): slope r1, 1/rpm (> 0)")
      ->capture_default_str();
  cmd->add_option("--r2", p->r2, "g(Omega) offset r2, rpm (>= 0: g(Omega) >= 0 for Omega >= 0)")
      ->capture_default_str();
  cmd->add_option("--k", p->k, "f(A) = A^k exponent (> 0)")->capture_default_str();
}

Status CheckRange(const std::string& flag, double v, double lo, double hi,
                  const std::string& allowed) {
  if (!std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream os;
    os << flag << " = " << v << " is out of range (allowed: " << allowed << ")";
    return Status::InvalidArgument(os.str());
  }
  return Status::Ok();
}

Status CheckOutputsSpareInput(const std::string& prefix, const std::vector<std::string>& suffixes,
                              const std::string& input) {
  std::error_code ec;
  const auto in = std::filesystem::weakly_canonical(input, ec);
  for (const auto& suffix : suffixes) {
    std::error_code ec2;
    const auto out = std::filesystem::weakly_canonical(prefix + suffix, ec2);
    if (!ec && !ec2 && in == out) {
      return Status::InvalidArgument("--out " + prefix + " would overwrite the input " + input +
                                     " (choose another prefix)");
    }
  }
  return Status::Ok();
}

}  // namespace drum::client
