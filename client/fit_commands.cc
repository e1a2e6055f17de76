// drumsim's `fit`: the hinge fit Delta K_min = max(c, c + a (Omega - Omega_c)) of
// a CSV (columns omega in rpm, delta_k_min in J, optional regime), with the
// service's regime veto (analysis::HingeOptionsFromRegimes); text or JSON.
// docs/analysis.md has examples; errors and exit codes: client/cli_errors.h.
#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"
#include "client/analysis_cli.h"
#include "client/csv_table.h"
#include "client/fit_plots.h"
#include "engine/analysis/hinge_fit.h"

namespace drum::client {
namespace {

nlohmann::json HingeJson(const analysis::HingeFit& f) {
  nlohmann::json j;
  j["outcome"] = analysis::HingeOutcomeName(f.outcome);
  j["n"] = f.n;
  j["omega_c"] = JsonNum(f.omega_c);
  j["c"] = JsonNum(f.c);
  j["a"] = JsonNum(f.a);
  j["sse"] = JsonNum(f.sse);
  j["sse_line"] = JsonNum(f.sse_line);
  j["sse_constant"] = JsonNum(f.sse_constant);
  j["omega_c_stderr"] = JsonNum(f.omega_c_stderr);
  j["interval"] = {{"low", JsonNum(f.interval_low)},
                   {"high", JsonNum(f.interval_high)},
                   {"low_bounded", f.interval_low_bounded},
                   {"high_bounded", f.interval_high_bounded}};
  j["omega_min"] = f.x_min;
  j["omega_max"] = f.x_max;
  return j;
}

struct HingeArgs {
  std::string csv;
  std::string output = "text";
};

int RunHingeFit(const HingeArgs& a) {
  if (a.csv.empty()) return FailUsage("--csv FILE is required (columns omega,delta_k_min)");
  if (a.output != "text" && a.output != "json") {
    return FailUsage("-o/--output = '" + a.output + "' is invalid (allowed: text, json)");
  }
  StatusOr<CsvTable> t = ReadCsv(a.csv, "--csv");
  if (!t.ok()) return Fail(t.status());
  StatusOr<std::vector<std::vector<double>>> rows = ReadColumns(*t, {"omega", "delta_k_min"});
  if (!rows.ok()) return Fail(rows.status());
  std::vector<double> x, y;
  std::vector<size_t> all_rows;
  for (size_t r = 0; r < rows->size(); ++r) {
    if ((*rows)[r][0] < 0) return Fail(RowError(*t, r, "omega", (*rows)[r][0], ">= 0 rpm"));
    x.push_back((*rows)[r][0]);
    y.push_back((*rows)[r][1]);
    all_rows.push_back(r);
  }
  StatusOr<std::vector<std::string>> regimes = ReadRegimes(*t, all_rows);
  if (!regimes.ok()) return Fail(regimes.status());
  StatusOr<analysis::HingeFit> fit =
      analysis::FitHinge(x, y, analysis::HingeOptionsFromRegimes(x, *regimes));
  if (!fit.ok()) return Fail(fit.status());
  if (a.output == "json") {
    std::cout << HingeJson(*fit).dump(2) << "\n";
  } else {
    std::cout << HingeText(*fit);
  }
  return 0;
}

}  // namespace

void AddFitCommand(CLI::App& app, int* exit_code) {
  auto hfit = std::make_shared<HingeArgs>();
  CLI::App* fit = app.add_subcommand(
      "fit",
      "hinge fit Delta K_min = max(c, c + a (Omega - Omega_c)) to a CSV with columns "
      "omega (rpm), delta_k_min (J), and optionally regime (discrete/continuous: the runs' own "
      "regimes, which veto a contradicting 'no transition' answer exactly as drumsimd's sweep "
      "fits do)");
  fit->add_option("--csv", hfit->csv, "input CSV file (header row)");
  fit->add_option("-o,--output", hfit->output, "text or json")->capture_default_str();
  fit->callback([hfit, exit_code] { *exit_code = RunHingeFit(*hfit); });
}

}  // namespace drum::client
