// drumsim's sweep commands against drumsimd (docs/service.md, "Sweeps"):
//   sweep submit | get | list | watch | cancel | refit (`plot sweep` is in
//   client/plot_commands.cc).
//
// Units on the command line: A in um, f in Hz, Omega in rpm (the API takes A in m).
// Errors and exit codes: client/cli_errors.h (0 = the sweep SUCCEEDED for watch).
#include <google/protobuf/util/json_util.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/drum_client.h"
#include "client/fit_plots.h"
#include "client/scene_input.h"
#include "client/service_cli.h"
#include "client/sweep_view.h"
#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/selkov_model.h"

namespace drum::client {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// "A_um:f_Hz[:label]" -> Forcing (A in m). INVALID_ARGUMENT naming the flag.
StatusOr<drum::v1::Forcing> ParseForcing(const std::string& text) {
  const std::string flag = "--forcing " + text;
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    const size_t colon = text.find(':', start);
    parts.push_back(
        text.substr(start, colon == std::string::npos ? std::string::npos : colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
    if (parts.size() == 2) {  // the label may contain ':'
      parts.push_back(text.substr(start));
      break;
    }
  }
  if (parts.size() < 2) {
    return Status::InvalidArgument(flag + ": expected A_um:f_Hz[:label], e.g. 0.833:120:h");
  }
  double a_um = 0, f_hz = 0;
  try {
    size_t used = 0;
    a_um = std::stod(parts[0], &used);
    if (used != parts[0].size()) throw std::invalid_argument("trailing");
    f_hz = std::stod(parts[1], &used);
    if (used != parts[1].size()) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    return Status::InvalidArgument(flag + ": A (um) and f (Hz) must be numbers");
  }
  drum::v1::Forcing f;
  f.set_amplitude(a_um * 1e-6);
  f.set_frequency(f_hz);
  if (parts.size() > 2) f.set_label(parts[2]);
  return f;
}

std::string OutcomeName(drum::v1::HingeOutcome o) {
  switch (o) {
    case drum::v1::HINGE_OUTCOME_TRANSITION:
      return "transition";
    case drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE:
      return "continuous_everywhere";
    case drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE:
      return "discrete_everywhere";
    case drum::v1::HINGE_OUTCOME_INSUFFICIENT_DATA:
      return "insufficient_data";
    default:
      return "unspecified";
  }
}

nlohmann::json SweepToJson(const drum::v1::Sweep& sweep) {
  std::string text;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  (void)google::protobuf::util::MessageToJsonString(sweep, &text, options);
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) j = nlohmann::json::object();
  j["state"] = StateName(sweep.state());
  for (auto& p : j["points"]) {
    if (p.contains("run_state")) {
      drum::v1::RunState st;
      if (drum::v1::RunState_Parse(p["run_state"].get<std::string>(), &st)) {
        p["run_state"] = StateName(st);
      }
    }
  }
  j.erase("base_scene_json");
  nlohmann::json scene = nlohmann::json::parse(sweep.base_scene_json(), nullptr, false);
  j["base_scene"] = scene.is_discarded() ? nlohmann::json(nullptr) : scene;
  return j;
}

std::string IntervalText(const drum::v1::OmegaCFit& f) {
  if (!std::isfinite(f.interval_low()) || !std::isfinite(f.interval_high())) return "-";
  return "[" + std::string(f.interval_low_bounded() ? "" : "<=") + Num(f.interval_low(), 4) + ", " +
         (f.interval_high_bounded() ? "" : ">=") + Num(f.interval_high(), 4) + "]";
}

void PrintOmegaCTable(const drum::v1::Sweep& s) {
  std::printf("\nOmega_c per forcing (hinge fit of Delta K_min(Omega) on the SUCCEEDED points):\n");
  std::printf("%-8s %8s %6s  %-22s %9s  %-20s %8s %3s  %s\n", "FORCING", "A_um", "f_Hz", "OUTCOME",
              "OMEGA_C", "95% INTERVAL (rpm)", "STDERR", "N", "EXCLUDED");
  for (int i = 0; i < s.forcings_size(); ++i) {
    const drum::v1::OmegaCFit* fit = nullptr;
    for (const auto& f : s.omega_c_fits()) {
      if (f.forcing_index() == i) fit = &f;
    }
    if (fit == nullptr) {
      std::printf("%-8s %8.4g %6.4g  %-22s\n", ForcingName(s, i).c_str(), AmplitudeUm(s, i),
                  s.forcings(i).frequency(), "(not all points done)");
      continue;
    }
    std::string omega = Num(fit->omega_c(), 4);
    if (fit->outcome() == drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE) omega = "<=" + omega;
    if (fit->outcome() == drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE) omega = ">=" + omega;
    if (fit->outcome() == drum::v1::HINGE_OUTCOME_INSUFFICIENT_DATA) omega = "-";
    std::string excluded;
    for (const auto& e : fit->excluded_points()) {
      if (!excluded.empty()) excluded += "; ";
      excluded += "point " + std::to_string(e.point_index()) + " (" + Num(e.omega_rpm(), 4) +
                  " rpm): " + e.reason();
    }
    std::printf("%-8s %8.4g %6.4g  %-22s %9s  %-20s %8s %3d  %s\n", ForcingName(s, i).c_str(),
                AmplitudeUm(s, i), s.forcings(i).frequency(), OutcomeName(fit->outcome()).c_str(),
                omega.c_str(), IntervalText(*fit).c_str(), Num(fit->omega_c_stderr(), 3).c_str(),
                fit->n_points(), excluded.empty() ? "-" : excluded.c_str());
  }
  std::printf("\nModel fit (r1, r2, k; eps fixed at %g): ", s.model_eps());
  if (!s.has_model_fit()) {
    std::printf("not made (needs >= 3 forcings with a transition)\n");
    return;
  }
  const drum::v1::ModelFit& m = s.model_fit();
  if (!m.error().empty()) {
    std::printf("failed: %s\n", m.error().c_str());
    return;
  }
  int bounds = 0;
  for (const auto& p : m.points()) bounds += !p.bound().empty() && p.bound() != "measured";
  std::printf("%d forcings (%d with a transition, %d bounds), %s, %s\n", m.points_size(),
              m.points_size() - bounds, bounds,
              m.weighted() ? "weighted by 1/sigma^2" : "unweighted",
              m.converged() ? "converged" : "NOT converged");
  std::printf("  r1 = %s +- %s 1/rpm, r2 = %s %s rpm, k = %s +- %s\n", Num(m.r1()).c_str(),
              Num(m.r1_stderr(), 3).c_str(), Num(m.r2()).c_str(),
              m.r2_at_bound() ? "(on its bound r2 >= 0)" : ("+- " + Num(m.r2_stderr(), 3)).c_str(),
              Num(m.k()).c_str(), Num(m.k_stderr(), 3).c_str());
  std::printf("  chi2 = %s, rms residual = %s rpm, bounds violated: %d\n", Num(m.chi2()).c_str(),
              Num(m.rms_residual_rpm(), 3).c_str(), m.bounds_violated());
  for (const std::string& e : m.excluded_forcings())
    std::printf("  not in the fit: forcing %s\n", e.c_str());
  for (const auto& p : m.points()) {
    const char* rel = p.bound() == "upper" ? "<=" : p.bound() == "lower" ? ">=" : "=";
    std::printf("  forcing %-6s A = %-6s um  Omega_c %s %-7s rpm  model - data = %s rpm\n",
                ForcingName(s, p.forcing_index()).c_str(), Num(p.amplitude_um(), 4).c_str(), rel,
                Num(p.omega_c_rpm(), 4).c_str(), Num(p.residual_rpm(), 3).c_str());
  }
}

void PrintSweepText(const drum::v1::Sweep& s) {
  int counts[6] = {0, 0, 0, 0, 0, 0};
  for (const auto& p : s.points()) {
    if (p.run_state() >= 0 && p.run_state() < 6) ++counts[p.run_state()];
  }
  std::printf("id:        %s\n", s.id().c_str());
  std::printf("state:     %s%s%s\n", StateName(s.state()).c_str(),
              s.failure_reason().empty() ? "" : ": ", s.failure_reason().c_str());
  std::printf("owner:     %s\n", s.owner().empty() ? "-" : s.owner().c_str());
  if (!s.preset().empty()) std::printf("preset:    %s\n", s.preset().c_str());
  const int seeds = std::max(1, s.seeds());
  std::printf(
      "points:    %d = %d forcings x %d speeds x %d seed%s (%d succeeded, %d failed, %d cancelled, "
      "%d "
      "running, %d queued)\n\n",
      s.points_size(), s.forcings_size(), s.omega_rpm_size(), seeds, seeds == 1 ? "" : "s",
      counts[drum::v1::RUN_STATE_SUCCEEDED], counts[drum::v1::RUN_STATE_FAILED],
      counts[drum::v1::RUN_STATE_CANCELLED], counts[drum::v1::RUN_STATE_RUNNING],
      counts[drum::v1::RUN_STATE_QUEUED]);
  std::printf("%5s %-8s %8s %6s %7s %5s  %-10s %13s  %-10s %-10s %s\n", "POINT", "FORCING", "A_um",
              "f_Hz", "OMEGA", "SEED", "STATE", "DELTA_K_MIN_J", "REGIME", "STRICT", "RUN");
  for (const auto& p : s.points()) {
    std::string state = StateName(p.run_state());
    if (p.run_state() == drum::v1::RUN_STATE_RUNNING && p.has_progress() &&
        p.progress().end_time() > 0) {
      state += " " + Num(100 * p.progress().sim_time() / p.progress().end_time(), 2) + "%";
    }
    std::printf(
        "%5d %-8s %8.4g %6.4g %7.4g %5llu  %-10s %13s  %-10s %-10s %s%s%s\n", p.index(),
        ForcingName(s, p.forcing_index()).c_str(), AmplitudeUm(s, p.forcing_index()),
        p.forcing_index() < s.forcings_size() ? s.forcings(p.forcing_index()).frequency() : kNaN,
        p.omega_rpm(), static_cast<unsigned long long>(p.seed()), state.c_str(),
        p.has_delta_k_min() ? Num(p.delta_k_min(), 4).c_str() : "-",
        p.regime().empty() ? "-" : p.regime().c_str(),
        p.regime_strict().empty() ? "-" : p.regime_strict().c_str(), p.run_id().c_str(),
        p.failure_reason().empty() ? "" : "  ", p.failure_reason().c_str());
  }
  PrintOmegaCTable(s);
}

// Follows a sweep, one line per point state change (and per 25% of a running
// point), per fit, and the end. Returns the exit code.
int FollowSweep(DrumClient& client, const std::string& id) {
  std::map<int, std::pair<int, int>> seen;  // point -> (state, progress quarter)
  drum::v1::Sweep names;                    // forcing names for the lines, from the first GetSweep
  if (StatusOr<drum::v1::Sweep> s = client.GetSweep(id); s.ok()) names = *s;
  StatusOr<drum::v1::Sweep> final_sweep =
      client.WatchSweep(id, [&](const drum::v1::WatchSweepResponse& e) {
        if (e.has_point()) {
          const auto& p = e.point();
          int quarter = 0;
          if (p.has_progress() && p.progress().end_time() > 0 &&
              p.progress().phase() != "settling") {
            quarter = static_cast<int>(4 * p.progress().sim_time() / p.progress().end_time());
          }
          auto it = seen.find(p.index());
          if (it != seen.end() &&
              it->second == std::make_pair(static_cast<int>(p.run_state()), quarter)) {
            return true;
          }
          seen[p.index()] = {static_cast<int>(p.run_state()), quarter};
          std::string detail;
          if (p.run_state() == drum::v1::RUN_STATE_RUNNING && p.has_progress()) {
            detail = p.progress().phase();
            if (p.progress().end_time() > 0) {
              detail += " " + Num(100 * p.progress().sim_time() / p.progress().end_time(), 2) + "%";
            }
          }
          auto add = [&detail](const std::string& part) {
            detail += (detail.empty() ? "" : " ") + part;
          };
          if (p.has_delta_k_min()) add("Delta K_min = " + Num(p.delta_k_min(), 4) + " J");
          if (!p.regime().empty()) add("(" + p.regime() + ")");
          if (!p.failure_reason().empty()) add(p.failure_reason());
          std::printf("point %d  forcing %s  Omega %g rpm  %s  %s\n", p.index(),
                      ForcingName(names, p.forcing_index()).c_str(), p.omega_rpm(),
                      StateName(p.run_state()).c_str(), detail.c_str());
        } else if (e.has_omega_c_fit()) {
          const auto& f = e.omega_c_fit();
          std::printf("fit    forcing %s: %s", ForcingName(names, f.forcing_index()).c_str(),
                      HingeText(ToHingeFit(f)).c_str());
          for (const auto& x : f.excluded_points()) {
            std::printf("  excluded point %d (%g rpm): %s\n", x.point_index(), x.omega_rpm(),
                        x.reason().c_str());
          }
        } else if (e.has_model_fit()) {
          const auto& m = e.model_fit();
          std::printf("model  fit over %d forcings: r1 = %s, r2 = %s, k = %s (rms %s rpm)%s\n",
                      m.points_size(), Num(m.r1()).c_str(), Num(m.r2()).c_str(), Num(m.k()).c_str(),
                      Num(m.rms_residual_rpm(), 3).c_str(),
                      m.error().empty() ? "" : (" error: " + m.error()).c_str());
        }
        std::fflush(stdout);
        return true;
      });
  if (!final_sweep.ok()) {
    const int code = Fail(final_sweep.status());
    PrintHint("watch again with: drumsim sweep watch " + id);
    return code;
  }
  std::fprintf(stderr, "sweep %s %s%s%s\n", id.c_str(), StateName(final_sweep->state()).c_str(),
               final_sweep->failure_reason().empty() ? "" : ": ",
               final_sweep->failure_reason().c_str());
  return ExitCodeForRun(final_sweep->state());
}

// The Delta K_min of point `p` by definition `def` ("lowest", "gap_mean",
// "gap_median"; "stored" = delta_k_min as the run chose it), if it has one.
std::optional<double> PointValue(const drum::v1::SweepPoint& p, const std::string& def) {
  if (p.run_state() != drum::v1::RUN_STATE_SUCCEEDED) return std::nullopt;
  if (def == "lowest") {
    if (p.has_delta_k_min_lowest()) return p.delta_k_min_lowest();
    // Runs stored before the definitions existed: their delta_k_min was the lowest.
    return p.has_delta_k_min() && !p.has_delta_k_min_gap_mean() ? std::optional(p.delta_k_min())
                                                                : std::nullopt;
  }
  if (def == "gap_mean")
    return p.has_delta_k_min_gap_mean() ? std::optional(p.delta_k_min_gap_mean()) : std::nullopt;
  if (def == "gap_median") {
    return p.has_delta_k_min_gap_median() ? std::optional(p.delta_k_min_gap_median())
                                          : std::nullopt;
  }
  return p.has_delta_k_min() ? std::optional(p.delta_k_min()) : std::nullopt;
}

// `sweep refit`: the Omega_c hinge fit of every forcing redone from the stored
// points with each Delta K_min definition (all seeds together) and either
// regime test for the veto; optionally the points and fits as CSV.
int RefitSweep(DrumClient& client, const std::string& id,
               const std::vector<std::string>& definitions, const std::string& regime_test,
               const std::string& points_csv, const std::string& fits_csv) {
  StatusOr<drum::v1::Sweep> sweep = client.GetSweep(id);
  if (!sweep.ok()) return Fail(sweep.status());
  const drum::v1::Sweep& s = *sweep;
  constexpr double kMgdPaper = 1.2838e-8;  // J, m g d of the paper's grain (1 mm, 2500 kg/m^3)
  double mgd = kMgdPaper;
  if (nlohmann::json scene = nlohmann::json::parse(s.base_scene_json(), nullptr, false);
      scene.is_object()) {
    const double d = scene.value("/particles/diameter"_json_pointer, 1e-3);
    const double rho = scene.value("/particles/density"_json_pointer, 2500.0);
    mgd = rho * std::numbers::pi * d * d * d / 6.0 * 9.81 * d;
  }
  if (!points_csv.empty()) {
    std::ofstream csv(points_csv);
    if (!csv) return Fail(FileError("--points-csv: cannot write " + points_csv));
    csv << "forcing,amplitude_um,frequency_hz,omega_rpm,seed,state,delta_k_min_lowest_J,delta_k_"
           "min_gap_mean_J,"
           "delta_k_min_gap_median_J,vibration_floor_J,regime,regime_strict,run_id\n";
    auto cell = [](std::optional<double> v) { return v ? Num(*v, 10) : std::string(); };
    for (const auto& p : s.points()) {
      csv << ForcingName(s, p.forcing_index()) << "," << Num(AmplitudeUm(s, p.forcing_index()), 6)
          << ","
          << Num(p.forcing_index() < s.forcings_size() ? s.forcings(p.forcing_index()).frequency()
                                                       : kNaN,
                 6)
          << "," << Num(p.omega_rpm(), 6) << "," << p.seed() << "," << StateName(p.run_state())
          << "," << cell(PointValue(p, "lowest")) << "," << cell(PointValue(p, "gap_mean")) << ","
          << cell(PointValue(p, "gap_median")) << ","
          << (p.has_vibration_floor() ? Num(p.vibration_floor(), 10) : std::string()) << ","
          << p.regime() << "," << p.regime_strict() << "," << p.run_id() << "\n";
    }
  }
  std::ofstream fits;
  if (!fits_csv.empty()) {
    fits.open(fits_csv);
    if (!fits) return Fail(FileError("--fits-csv: cannot write " + fits_csv));
    fits << "definition,regime_test,forcing,amplitude_um,frequency_hz,n,outcome,omega_c_rpm,"
            "interval_low_rpm,"
            "interval_high_rpm,low_bounded,high_bounded,plateau_mgd\n";
  }
  std::printf(
      "sweep %s: Omega_c per forcing by Delta K_min definition (veto: %s regimes; values in m g d "
      "= %.4g J)\n",
      id.c_str(), regime_test.c_str(), mgd);
  for (const std::string& def : definitions) {
    std::printf("\n%s\n", def.c_str());
    std::printf("  %-8s %8s %6s %4s  %-22s %9s  %-22s %s\n", "FORCING", "A_um", "f_Hz", "N",
                "OUTCOME", "OMEGA_C", "95% INTERVAL", "PLATEAU");
    for (int i = 0; i < s.forcings_size(); ++i) {
      std::vector<double> x, y;
      std::vector<std::string> regimes;
      for (const auto& p : s.points()) {
        if (p.forcing_index() != i) continue;
        std::optional<double> v = PointValue(p, def);
        if (!v || !std::isfinite(*v)) continue;
        x.push_back(p.omega_rpm());
        y.push_back(*v);
        regimes.push_back(regime_test == "strict" ? p.regime_strict() : p.regime());
      }
      StatusOr<analysis::HingeFit> fit =
          analysis::FitHinge(x, y, analysis::HingeOptionsFromRegimes(x, regimes));
      if (!fit.ok()) return Fail(fit.status());
      const bool transition = fit->outcome == analysis::HingeOutcome::kTransition;
      std::string interval = "-";
      if (transition && std::isfinite(fit->interval_low)) {
        interval = std::string(fit->interval_low_bounded ? "[" : "[<= ") +
                   Num(fit->interval_low, 3) + ", " + Num(fit->interval_high, 3) +
                   (fit->interval_high_bounded ? "]" : ")");
      }
      std::printf("  %-8s %8.4g %6.4g %4d  %-22s %9s  %-22s %s\n", ForcingName(s, i).c_str(),
                  AmplitudeUm(s, i), s.forcings(i).frequency(), fit->n,
                  analysis::HingeOutcomeName(fit->outcome),
                  fit->outcome == analysis::HingeOutcome::kInsufficientData
                      ? "-"
                      : Num(fit->omega_c, 4).c_str(),
                  interval.c_str(), Num(fit->c / mgd, 3).c_str());
      if (fits.is_open()) {
        fits << def << "," << regime_test << "," << ForcingName(s, i) << ","
             << Num(AmplitudeUm(s, i), 6) << "," << Num(s.forcings(i).frequency(), 6) << ","
             << fit->n << "," << analysis::HingeOutcomeName(fit->outcome) << ","
             << Num(fit->omega_c, 6) << "," << Num(fit->interval_low, 6) << ","
             << Num(fit->interval_high, 6) << "," << fit->interval_low_bounded << ","
             << fit->interval_high_bounded << "," << Num(fit->c / mgd, 6) << "\n";
      }
    }
  }
  return kExitOk;
}

}  // namespace

// `sweep NAME ID`: the common client flags and a required sweep id; `body` gets a
// client and the id and returns the exit code. Returns the subcommand for more options.
CLI::App* AddSweepIdCommand(CLI::App* sweep, const std::string& name, const std::string& help,
                            int* exit_code,
                            std::function<int(DrumClient&, const std::string&)> body) {
  auto* sub = sweep->add_subcommand(name, help);
  auto common = std::make_shared<Common>();
  auto id = std::make_shared<std::string>();
  AddCommon(sub, common);
  sub->add_option("id", *id, "sweep id")->required();
  sub->callback([common, id, exit_code, body = std::move(body)] {
    DrumClient client(common->ClientOptions());
    *exit_code = body(client, *id);
  });
  return sub;
}

void AddSweepCommands(CLI::App& app, int* exit_code) {
  CLI::App* sweep = app.add_subcommand(
      "sweep", "parameter sweeps on drumsimd: forcings (A, f) x drum speeds Omega over one scene");
  sweep->require_subcommand(1);
  // submit
  {
    auto* sub = sweep->add_subcommand(
        "submit",
        "queue a sweep; prints its id on the first line. Units: A in um, f in Hz, Omega in rpm");
    auto common = std::make_shared<Common>();
    struct Args {
      std::string scene_file, request_id, preset;
      std::vector<std::string> sets, forcings;
      std::vector<double> omegas;
      bool paper = false, watch = false;
      double eps = 0;
      int seeds = 1;
    };
    auto args = std::make_shared<Args>();
    AddCommon(sub, common);
    sub->add_option(
           "--preset", args->preset,
           "paper: the study's forcings a-k (Table 2) over Omega = 1,2,3,4,5,6,8,10 rpm; "
           "study: those and the study's protocol on the base scene (level settled bed, no "
           "pre-rotation, two whole turns at dt = t_c/50, steady window [0.5, 1]); "
           "--forcing/--omega replace the lists")
        ->check(CLI::IsMember({"paper", "study"}));
    sub->add_option("--seeds", args->seeds,
                    "independently filled beds per (forcing, Omega): particles.seed = the base "
                    "scene's seed + 0..K-1; every seed enters the Omega_c fit (default 1)")
        ->check(CLI::Range(1, 64));
    sub->add_option("--scene", args->scene_file, "base scene JSON file (docs/scene.md)");
    sub->add_option("--set", args->sets, "override a base scene key: key.path=value (repeatable)");
    sub->add_option("--omega", args->omegas, "drum speed Omega in rpm (repeatable)");
    sub->add_option("--forcing", args->forcings,
                    "a forcing A_um:f_Hz[:label]: amplitude in um (micrometres), frequency in Hz, "
                    "e.g. 0.833:120:h (repeatable)");
    sub->add_option("--model-eps", args->eps, "eps held fixed in the model fit (default 0.01)");
    sub->add_option("--request-id", args->request_id,
                    "idempotency key: a retry returns the same sweep");
    sub->add_flag("--watch", args->watch, "follow the sweep until it ends (like sweep watch)");
    sub->callback([common, args, exit_code] {
      drum::v1::CreateSweepRequest request;
      if (!args->scene_file.empty() || !args->sets.empty()) {
        StatusOr<nlohmann::json> scene = LoadSceneJson(args->scene_file, args->sets);
        if (!scene.ok()) {
          *exit_code = Fail(scene.status());
          return;
        }
        request.set_scene_json(scene->dump());
      }
      for (const std::string& text : args->forcings) {
        StatusOr<drum::v1::Forcing> f = ParseForcing(text);
        if (!f.ok()) {
          *exit_code = Fail(f.status());
          return;
        }
        *request.add_forcings() = *f;
      }
      for (double w : args->omegas) request.add_omega_rpm(w);
      request.set_preset(args->preset);
      if (args->seeds > 1) request.set_seeds(args->seeds);
      if (args->eps != 0) request.set_model_eps(args->eps);
      request.set_request_id(args->request_id);
      DrumClient client(common->ClientOptions());
      StatusOr<drum::v1::Sweep> created = client.CreateSweep(request);
      if (!created.ok()) {
        *exit_code = Fail(created.status());
        return;
      }
      std::printf("%s\n", created->id().c_str());
      std::fflush(stdout);
      *exit_code = args->watch ? FollowSweep(client, created->id()) : kExitOk;
    });
  }
  // get
  {
    auto output = std::make_shared<std::string>("text");
    CLI::App* sub = AddSweepIdCommand(
        sweep, "get",
        "show a sweep: its points (A in um, Omega in rpm, Delta K_min in J), Omega_c per "
        "forcing and the model fit",
        exit_code, [output](DrumClient& client, const std::string& id) {
          StatusOr<drum::v1::Sweep> s = client.GetSweep(id);
          if (!s.ok()) return Fail(s.status());
          if (*output == "json") {
            std::printf("%s\n", SweepToJson(*s).dump(2).c_str());
          } else {
            PrintSweepText(*s);
          }
          return kExitOk;
        });
    sub->add_option("-o,--output", *output, "text or json")->check(CLI::IsMember({"text", "json"}));
  }
  // list
  {
    auto* sub = sweep->add_subcommand("list", "list sweeps, newest first");
    auto common = std::make_shared<Common>();
    auto limit = std::make_shared<int>(20);
    auto output = std::make_shared<std::string>("text");
    AddCommon(sub, common);
    sub->add_option("--limit", *limit, "at most this many sweeps (default 20)")
        ->check(CLI::PositiveNumber);
    sub->add_option("-o,--output", *output, "text or json")->check(CLI::IsMember({"text", "json"}));
    sub->callback([common, limit, output, exit_code] {
      DrumClient client(common->ClientOptions());
      drum::v1::ListSweepsRequest request;
      std::vector<drum::v1::Sweep> sweeps;
      while (static_cast<int>(sweeps.size()) < *limit) {
        request.set_page_size(std::min(*limit - static_cast<int>(sweeps.size()), 1000));
        StatusOr<drum::v1::ListSweepsResponse> page = client.ListSweeps(request);
        if (!page.ok()) {
          *exit_code = Fail(page.status());
          return;
        }
        for (const auto& s : page->sweeps()) sweeps.push_back(s);
        if (page->next_page_token().empty()) break;
        request.set_page_token(page->next_page_token());
      }
      if (*output == "json") {
        nlohmann::json list = nlohmann::json::array();
        for (const auto& s : sweeps) list.push_back(SweepToJson(s));
        std::printf("%s\n", list.dump(2).c_str());
      } else {
        std::printf("%-20s %-10s %8s %8s %6s  %s\n", "ID", "STATE", "FORCINGS", "SPEEDS", "DONE",
                    "FITS");
        for (const auto& s : sweeps) {
          int done = 0;
          for (const auto& p : s.points()) done += IsTerminalState(p.run_state());
          std::printf("%-20s %-10s %8d %8d %6s  %d omega_c%s\n", s.id().c_str(),
                      StateName(s.state()).c_str(), s.forcings_size(), s.omega_rpm_size(),
                      (std::to_string(done) + "/" + std::to_string(s.points_size())).c_str(),
                      s.omega_c_fits_size(), s.has_model_fit() ? ", model" : "");
        }
      }
      *exit_code = kExitOk;
    });
  }
  // cancel
  AddSweepIdCommand(
      sweep, "cancel",
      "cancel a sweep's queued and running points (idempotent; finished points keep their "
      "results)",
      exit_code, [](DrumClient& client, const std::string& id) {
        StatusOr<drum::v1::Sweep> s = client.CancelSweep(id);
        if (!s.ok()) return Fail(s.status());
        int open_points = 0;
        for (const auto& p : s->points()) open_points += !IsTerminalState(p.run_state());
        std::printf(
            "%s %s\n", s->id().c_str(),
            IsTerminalState(s->state())
                ? StateName(s->state()).c_str()
                : ("CANCELLING (" + std::to_string(open_points) + " points stopping)").c_str());
        return kExitOk;
      });
  // refit
  {
    struct RefitArgs {
      std::vector<std::string> definitions;
      std::string regime = "operational", points_csv, fits_csv;
    };
    auto args = std::make_shared<RefitArgs>();
    CLI::App* sub = AddSweepIdCommand(
        sweep, "refit",
        "redo each forcing's Omega_c fit from the stored points with each Delta K_min definition "
        "(lowest, gap_mean, gap_median; docs/analysis.md, 'Delta K_min as the study defines it'), "
        "all seeds together; prints the "
        "table, nothing is stored",
        exit_code, [args](DrumClient& client, const std::string& id) {
          std::vector<std::string> defs = args->definitions;
          if (defs.empty()) defs = {"lowest", "gap_mean", "gap_median"};
          return RefitSweep(client, id, defs, args->regime, args->points_csv, args->fits_csv);
        });
    sub->add_option(
           "--definition", args->definitions,
           "lowest, gap_mean, gap_median or stored (the runs' own delta_k_min); repeatable "
           "(default: the first three)")
        ->check(CLI::IsMember({"lowest", "gap_mean", "gap_median", "stored"}));
    sub->add_option(
           "--regime", args->regime,
           "which regime vetoes a \"no transition\" answer: operational (default) or strict")
        ->check(CLI::IsMember({"operational", "strict"}));
    sub->add_option("--points-csv", args->points_csv,
                    "write every point with each definition to this CSV");
    sub->add_option("--fits-csv", args->fits_csv, "write the fits to this CSV");
  }
  // watch
  AddSweepIdCommand(
      sweep, "watch",
      "follow a sweep: progress per point and the fits as they are made; exit 0 "
      "if it SUCCEEDED (3 failed, 4 cancelled)",
      exit_code, [](DrumClient& client, const std::string& id) { return FollowSweep(client, id); });
}

}  // namespace drum::client
