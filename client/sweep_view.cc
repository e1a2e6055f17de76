#include "client/sweep_view.h"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "client/fit_plots.h"
#include "client/service_cli.h"

namespace drum::client {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string ForcingName(const drum::v1::Sweep& s, int index) {
  if (index >= 0 && index < s.forcings_size() && !s.forcings(index).label().empty()) {
    return s.forcings(index).label();
  }
  std::string name = "#";  // (not "#" + ...: GCC 12 warns a false -Wrestrict there)
  name += std::to_string(index);
  return name;
}

double AmplitudeUm(const drum::v1::Sweep& s, int index) {
  return index >= 0 && index < s.forcings_size() ? s.forcings(index).amplitude() * 1e6 : kNaN;
}

analysis::HingeFit ToHingeFit(const drum::v1::OmegaCFit& f) {
  analysis::HingeFit h;
  switch (f.outcome()) {
    case drum::v1::HINGE_OUTCOME_TRANSITION:
      h.outcome = analysis::HingeOutcome::kTransition;
      break;
    case drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE:
      h.outcome = analysis::HingeOutcome::kContinuousEverywhere;
      break;
    case drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE:
      h.outcome = analysis::HingeOutcome::kDiscreteEverywhere;
      break;
    default:
      h.outcome = analysis::HingeOutcome::kInsufficientData;
  }
  h.n = f.n_points();
  h.omega_c = f.omega_c();
  h.c = f.c();
  h.a = f.a();
  h.sse = f.sse();
  h.omega_c_stderr = f.omega_c_stderr();
  h.interval_low = f.interval_low();
  h.interval_high = f.interval_high();
  h.interval_low_bounded = f.interval_low_bounded();
  h.interval_high_bounded = f.interval_high_bounded();
  h.x_min = f.omega_min();
  h.x_max = f.omega_max();
  return h;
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

namespace {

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

}  // namespace

std::string OnsetText(const drum::v1::OnsetBracket& b) {
  if (b.outcome() == "between") {
    return Num(b.omega_rpm(), 4) + " (" + Num(b.low_rpm(), 4) + ", " + Num(b.high_rpm(), 4) + "]";
  }
  if (b.outcome() == "always") return "<= " + Num(b.high_rpm(), 4) + " (always)";
  if (b.outcome() == "never") return "> " + Num(b.low_rpm(), 4) + " (never)";
  return "no data";
}

void PrintOnsetTable(const drum::v1::Sweep& s) {
  std::printf(
      "\nOnset of continuous flow per forcing (strict regime; per seed: the lowest speed from "
      "which every higher speed flows, bracket (highest discrete, it]; combined: the "
      "ceil(S/2)-th seed bracket end)%s:\n",
      s.refine().empty() ? ""
                         : (", refined to " + Num(s.refine_tolerance_rpm(), 4) + " rpm").c_str());
  std::printf("%-8s %8s %6s  %-26s %-24s  %s\n", "FORCING", "A_um", "f_Hz", "ONSET (rpm)",
              "BAND 0.5/1/2 m g d", "PER SEED (rpm; i = intermittent speeds, u = no regime)");
  for (int i = 0; i < s.forcings_size(); ++i) {
    const drum::v1::OnsetFit* fit = nullptr;
    for (const auto& f : s.onset_fits()) {
      if (f.forcing_index() == i) fit = &f;
    }
    if (fit == nullptr) {
      std::printf("%-8s %8.4g %6.4g  %-26s\n", ForcingName(s, i).c_str(), AmplitudeUm(s, i),
                  s.forcings(i).frequency(), "(not all points done)");
      continue;
    }
    std::string band;
    for (const auto& t : fit->band()) {
      if (!band.empty()) band += " / ";
      const std::string& o = t.combined().outcome();
      band += o == "no_data"  ? "-"
              : o == "never"  ? ">" + Num(t.combined().low_rpm(), 3)
              : o == "always" ? "<=" + Num(t.combined().high_rpm(), 3)
                              : Num(t.combined().omega_rpm(), 3);
    }
    std::string seeds;
    for (const auto& o : fit->seeds()) {
      if (!seeds.empty()) seeds += "; ";
      seeds += std::to_string(o.seed()) + ": " + OnsetText(o.onset());
      if (o.stalled()) seeds += " stalled";
      if (o.refinement_points() > 0) seeds += " +" + std::to_string(o.refinement_points());
      for (double w : o.intermittent_rpm()) seeds += " i" + Num(w, 4);
      for (double w : o.unclassified_rpm()) seeds += " u" + Num(w, 4);
    }
    std::printf("%-8s %8.4g %6.4g  %-26s %-24s  %s\n", ForcingName(s, i).c_str(), AmplitudeUm(s, i),
                s.forcings(i).frequency(), OnsetText(fit->combined()).c_str(), band.c_str(),
                seeds.c_str());
  }
}

void PrintSweepText(const drum::v1::Sweep& s, bool wide) {
  int counts[6] = {0, 0, 0, 0, 0, 0};
  for (const auto& p : s.points()) {
    if (p.run_state() >= 0 && p.run_state() < 6) ++counts[p.run_state()];
  }
  std::printf("id:        %s\n", s.id().c_str());
  std::printf("name:      %s\n", s.name().empty() ? "-" : s.name().c_str());
  std::printf("state:     %s%s%s\n", StateName(s.state()).c_str(),
              s.failure_reason().empty() ? "" : ": ", s.failure_reason().c_str());
  std::printf("owner:     %s\n", s.owner().empty() ? "-" : s.owner().c_str());
  if (!s.preset().empty()) std::printf("preset:    %s\n", s.preset().c_str());
  const int seeds = std::max(1, s.seeds());
  int refined = 0;
  for (const auto& p : s.points()) refined += p.refinement();
  if (!s.refine().empty()) {
    std::printf("refine:    %s to %s rpm (%d points added)\n", s.refine().c_str(),
                Num(s.refine_tolerance_rpm(), 4).c_str(), refined);
  }
  std::printf(
      "points:    %d = %d forcings x %d speeds x %d seed%s%s (%d succeeded, %d failed, %d "
      "cancelled, %d running, %d queued)\n\n",
      s.points_size(), s.forcings_size(), s.omega_rpm_size(), seeds, seeds == 1 ? "" : "s",
      refined > 0 ? (" + " + std::to_string(refined) + " refinement").c_str() : "",
      counts[drum::v1::RUN_STATE_SUCCEEDED], counts[drum::v1::RUN_STATE_FAILED],
      counts[drum::v1::RUN_STATE_CANCELLED], counts[drum::v1::RUN_STATE_RUNNING],
      counts[drum::v1::RUN_STATE_QUEUED]);
  std::fputs(PointTable(s)
                 .Render(wide ? OutputFormat::kWide : OutputFormat::kText, /*headers=*/true)
                 .c_str(),
             stdout);
  PrintOmegaCTable(s);
  PrintOnsetTable(s);
}

Table PointTable(const drum::v1::Sweep& s) {
  Table t({{"POINT", "point"},
           {"FORCING", "forcing"},
           {"A_UM", "amplitude_um"},
           {"F_HZ", "frequency_hz"},
           {"OMEGA_RPM", "omega_rpm"},
           {"SEED", "seed"},
           {"STATE", "state"},
           {"DELTA_K_MIN_J", "delta_k_min_j"},
           {"REGIME", "regime"},
           {"STRICT", "regime_strict"},
           {"RUN", "run_id"},
           {"REASON", "failure_reason"},
           {"LOWEST_J", "delta_k_min_lowest_j", true},
           {"GAP_MEAN_J", "delta_k_min_gap_mean_j", true},
           {"GAP_MEDIAN_J", "delta_k_min_gap_median_j", true},
           {"VIB_FLOOR_J", "vibration_floor_j", true},
           {"BUILD", "build_version", true}});
  auto value = [](bool has, double v) {
    return has ? Table::Cell(CellNumber(v, 4), CellNumber(v, 17)) : Table::Cell("");
  };
  for (const auto& p : s.points()) {
    std::string state = StateName(p.run_state());
    if (p.run_state() == drum::v1::RUN_STATE_RUNNING && p.has_progress() &&
        p.progress().end_time() > 0) {
      state += " " + Num(100 * p.progress().sim_time() / p.progress().end_time(), 2) + "%";
    }
    const int f = p.forcing_index();
    t.AddRow({std::to_string(p.index()), ForcingName(s, f), CellNumber(AmplitudeUm(s, f), 4),
              CellNumber(f < s.forcings_size() ? s.forcings(f).frequency() : kNaN, 4),
              CellNumber(p.omega_rpm(), 4), std::to_string(p.seed()), state,
              value(p.has_delta_k_min(), p.delta_k_min()), p.regime(), p.regime_strict(),
              p.run_id(), p.failure_reason(),
              value(p.has_delta_k_min_lowest(), p.delta_k_min_lowest()),
              value(p.has_delta_k_min_gap_mean(), p.delta_k_min_gap_mean()),
              value(p.has_delta_k_min_gap_median(), p.delta_k_min_gap_median()),
              value(p.has_vibration_floor(), p.vibration_floor()), p.build_version()});
  }
  return t;
}

Table SweepTable(const std::vector<drum::v1::Sweep>& sweeps) {
  Table t({{"ID", "id"},
           {"NAME", "name"},
           {"STATE", "state"},
           {"FORCINGS", "forcings"},
           {"SPEEDS", "speeds"},
           {"DONE", "done"},
           {"FITS", "fits"},
           {"OWNER", "owner", true},
           {"PRESET", "preset", true},
           {"SEEDS", "seeds", true},
           {"POINTS", "points", true}});
  for (const auto& s : sweeps) {
    int done = 0;
    for (const auto& p : s.points()) done += IsTerminalState(p.run_state());
    t.AddRow(
        {s.id(), s.name(), StateName(s.state()), std::to_string(s.forcings_size()),
         std::to_string(s.omega_rpm_size()),
         Table::Cell(std::to_string(done) + "/" + std::to_string(s.points_size()),
                     std::to_string(done)),
         Table::Cell(std::to_string(s.omega_c_fits_size()) + " omega_c" +
                         (s.has_model_fit() ? ", model" : ""),
                     std::to_string(s.omega_c_fits_size()) + (s.has_model_fit() ? "+model" : "")),
         s.owner(), s.preset(), std::to_string(std::max(1, s.seeds())),
         std::to_string(s.points_size())});
  }
  return t;
}

}  // namespace drum::client
