// drumsim's sweep commands against drumsimd (docs/service.md, "Sweeps"):
//   sweep submit | get | list | watch | cancel | refit (`plot sweep` is in
//   client/plot_commands.cc).
//
// Units on the command line: A in um, f in Hz, Omega in rpm (the API takes A in m).
// Errors and exit codes: client/cli_errors.h (0 = the sweep SUCCEEDED for watch).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <functional>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <numbers>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/drum_client.h"
#include "client/fit_plots.h"
#include "client/length_units.h"
#include "client/run_view.h"
#include "client/scene_input.h"
#include "client/service_cli.h"
#include "client/sweep_view.h"
#include "client/table_output.h"
#include "convert/sample_conversion.h"
#include "engine/analysis/flow_onset.h"
#include "engine/analysis/hinge_fit.h"
#include "engine/analysis/onset_refinement.h"
#include "engine/analysis/run_analysis.h"
#include "engine/analysis/selkov_model.h"
#include "engine/run_scene.h"
#include "engine/scene.h"

namespace drum::client {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// "A:f_Hz[:label]" -> Forcing (A in m; the text A is client/length_units.h's:
// micrometres, or with a unit). INVALID_ARGUMENT naming the flag.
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
  StatusOr<double> a_um = ParseAmplitudeUm(flag + ": A", parts[0]);
  if (!a_um.ok()) return a_um.status();
  double f_hz = 0;
  try {
    size_t used = 0;
    f_hz = std::stod(parts[1], &used);
    if (used != parts[1].size()) throw std::invalid_argument("trailing");
  } catch (const std::exception&) {
    return Status::InvalidArgument(flag + ": f (Hz) must be a number");
  }
  drum::v1::Forcing f;
  f.set_amplitude(*a_um * 1e-6);
  f.set_frequency(f_hz);
  if (parts.size() > 2) f.set_label(parts[2]);
  return f;
}

// What FollowSweep keeps between events: each point's last state and progress
// quarter, the points done, and the sweep's first record (for forcing names and
// its creation time).
class SweepFollower {
 public:
  explicit SweepFollower(drum::v1::Sweep names) : names_(std::move(names)) {
    for (const auto& p : names_.points()) {
      if (IsTerminalState(p.run_state())) done_.insert(p.index());
    }
  }

  // Prints the line of one event (none for a point whose state and progress
  // quarter did not change).
  void OnEvent(const drum::v1::WatchSweepResponse& e) {
    if (e.has_point()) {
      OnPoint(e.point());
    } else if (e.has_omega_c_fit()) {
      const auto& f = e.omega_c_fit();
      std::printf("fit    forcing %s: %s", ForcingName(names_, f.forcing_index()).c_str(),
                  HingeText(ToHingeFit(f)).c_str());
      for (const auto& x : f.excluded_points()) {
        std::printf("  excluded point %d (%g rpm): %s\n", x.point_index(), x.omega_rpm(),
                    x.reason().c_str());
      }
    } else if (e.has_onset_fit()) {
      const auto& f = e.onset_fit();
      std::string seeds;
      for (const auto& o : f.seeds())
        seeds += " " + std::to_string(o.seed()) + ": " + OnsetText(o.onset()) + ";";
      std::printf("onset  forcing %s: %s (band %s .. %s rpm over 0.5-2 m g d) seeds:%s\n",
                  ForcingName(names_, f.forcing_index()).c_str(), OnsetText(f.combined()).c_str(),
                  Num(f.band_low_rpm(), 4).c_str(), Num(f.band_high_rpm(), 4).c_str(),
                  seeds.c_str());
    } else if (e.has_model_fit()) {
      const auto& m = e.model_fit();
      std::printf("model  fit over %d forcings: r1 = %s, r2 = %s, k = %s (rms %s rpm)%s\n",
                  m.points_size(), Num(m.r1()).c_str(), Num(m.r2()).c_str(), Num(m.k()).c_str(),
                  Num(m.rms_residual_rpm(), 3).c_str(),
                  m.error().empty() ? "" : (" error: " + m.error()).c_str());
    }
    std::fflush(stdout);
  }

 private:
  void OnPoint(const drum::v1::SweepPoint& p) {
    int quarter = 0;
    if (p.has_progress() && p.progress().end_time() > 0 && p.progress().phase() != "settling") {
      quarter = static_cast<int>(4 * p.progress().sim_time() / p.progress().end_time());
    }
    auto it = seen_.find(p.index());
    if (it != seen_.end() &&
        it->second == std::make_pair(static_cast<int>(p.run_state()), quarter)) {
      return;
    }
    seen_[p.index()] = {static_cast<int>(p.run_state()), quarter};
    if (IsTerminalState(p.run_state())) done_.insert(p.index());
    std::string detail;
    if (p.run_state() == drum::v1::RUN_STATE_RUNNING && p.has_progress()) {
      detail = p.progress().phase();
      if (p.progress().end_time() > 0) {
        detail += " " + Num(100 * p.progress().sim_time() / p.progress().end_time(), 2) + "%";
      }
    }
    auto add = [&detail](const std::string& part) { detail += (detail.empty() ? "" : " ") + part; };
    if (p.has_delta_k_min()) add("Delta K_min = " + Num(p.delta_k_min(), 4) + " J");
    if (!p.regime().empty()) add("(" + p.regime() + ")");
    if (!p.failure_reason().empty()) add(p.failure_reason());
    std::printf("point %d  forcing %s  Omega %g rpm  %s  %s  %s\n", p.index(),
                ForcingName(names_, p.forcing_index()).c_str(), p.omega_rpm(),
                StateName(p.run_state()).c_str(), detail.c_str(), Tally().c_str());
  }

  // "[done/total done, ETA 2m10s]": the ETA from the rate at which points have
  // finished since the sweep was created (points run in parallel).
  std::string Tally() const {
    // A refined sweep grows: its new points count once seen.
    const int total = std::max(names_.points_size(), static_cast<int>(seen_.size()));
    std::string text = "[" + std::to_string(done_.size()) + "/" + std::to_string(total) + " done";
    const double elapsed = static_cast<double>(std::time(nullptr)) -
                           static_cast<double>(names_.create_time().seconds());
    if (!done_.empty() && static_cast<int>(done_.size()) < total && elapsed > 0 &&
        names_.has_create_time()) {
      text += ", ETA " + FormatDuration(elapsed * (total - static_cast<double>(done_.size())) /
                                        static_cast<double>(done_.size()));
    }
    return text + "]";
  }

  const drum::v1::Sweep names_;
  std::map<int, std::pair<int, int>> seen_;  // point -> (state, progress quarter)
  std::set<int> done_;                       // points in a terminal state
};

// Follows a sweep, one line per point state change (and per 25% of a running
// point), per fit, and the end. Returns the exit code.
int FollowSweep(DrumClient& client, const std::string& id) {
  drum::v1::Sweep names;  // forcing names for the lines, from the first GetSweep
  if (StatusOr<drum::v1::Sweep> s = client.GetSweep(id); s.ok()) names = *s;
  SweepFollower follower(std::move(names));
  StatusOr<drum::v1::Sweep> final_sweep =
      client.WatchSweep(id, [&](const drum::v1::WatchSweepResponse& e) {
        follower.OnEvent(e);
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

// The strict regime of each SUCCEEDED point at `threshold_mgd` (m g d above the
// vibration floor), by run id: the run's stored samples analysed again as the
// run driver did (engine::AnalyzeSamples), with only the threshold changed.
StatusOr<std::map<std::string, std::string>> StrictRegimesAt(DrumClient& client,
                                                             const drum::v1::Sweep& s,
                                                             double threshold_mgd) {
  std::map<std::string, std::string> out;
  for (const auto& p : s.points()) {
    if (p.run_state() != drum::v1::RUN_STATE_SUCCEEDED) continue;
    std::vector<engine::Sample> samples;
    StatusOr<drum::v1::Run> run = ReadStoredSamples(
        client, p.run_id(),
        [&](const drum::v1::Sample& x) { samples.push_back(SampleFromProto(x)); });
    if (!run.ok()) return run.status();
    // The watch's final record need not carry the scene: the run's own record does.
    run = client.GetRun(p.run_id());
    if (!run.ok()) return run.status();
    StatusOr<engine::Scene> scene =
        engine::SceneFromJson(nlohmann::json::parse(run->scene_json(), nullptr, false));
    if (!scene.ok()) return scene.status();
    scene->strict_return_threshold = threshold_mgd;
    engine::RunSummary summary;
    if (run->summary().has_vibration_floor()) {
      summary.vibration_floor = run->summary().vibration_floor();
      summary.vibration_floor_measured = true;
    }
    StatusOr<analysis::RunAnalysis> a = engine::AnalyzeSamples(*scene, samples, summary);
    if (!a.ok()) return a.status();
    out[p.run_id()] = a->valid ? analysis::RegimeName(a->regime_strict) : "";
  }
  return out;
}

// What the refit's tables share: the sweep (its strict regimes replaced under
// --strict-threshold), the regime test and its name in the output, m g d of its
// grains, and the fits CSV (open only with --fits-csv).
struct Refit {
  const drum::v1::Sweep& s;
  std::string regime_test;
  std::string test_name;
  double mgd;
  std::ofstream* fits;
};

// m g d of the sweep's grains (J), from its base scene (the paper's grain if unreadable).
double SweepGrainMgd(const drum::v1::Sweep& s) {
  constexpr double kMgdPaper = 1.2838e-8;  // J, m g d of the paper's grain (1 mm, 2500 kg/m^3)
  nlohmann::json scene = nlohmann::json::parse(s.base_scene_json(), nullptr, false);
  if (!scene.is_object()) return kMgdPaper;
  const double d = scene.value("/particles/diameter"_json_pointer, 1e-3);
  const double rho = scene.value("/particles/density"_json_pointer, 2500.0);
  return rho * std::numbers::pi * d * d * d / 6.0 * 9.81 * d;
}

// --points-csv: one row per point with every Delta K_min definition.
Status WriteRefitPointsCsv(const drum::v1::Sweep& s, double strict_threshold,
                           const std::string& points_csv) {
  std::ofstream csv(points_csv);
  if (!csv) return FileError("--points-csv: cannot write " + points_csv);
  csv << "forcing,amplitude_um,frequency_hz,omega_rpm,seed,state,delta_k_min_lowest_J,delta_k_"
         "min_gap_mean_J,"
         "delta_k_min_gap_median_J,vibration_floor_J,regime,regime_strict,run_id,strict_"
         "threshold_mgd,"
         "refinement,build_version\n";
  auto cell = [](std::optional<double> v) { return v ? Num(*v, 10) : std::string(); };
  for (const auto& p : s.points()) {
    csv << ForcingName(s, p.forcing_index()) << "," << Num(AmplitudeUm(s, p.forcing_index()), 6)
        << ","
        << Num(p.forcing_index() < s.forcings_size() ? s.forcings(p.forcing_index()).frequency()
                                                     : kNaN,
               6)
        << "," << Num(p.omega_rpm(), 6) << "," << p.seed() << "," << StateName(p.run_state()) << ","
        << cell(PointValue(p, "lowest")) << "," << cell(PointValue(p, "gap_mean")) << ","
        << cell(PointValue(p, "gap_median")) << ","
        << (p.has_vibration_floor() ? Num(p.vibration_floor(), 10) : std::string()) << ","
        << p.regime() << "," << p.regime_strict() << "," << p.run_id() << ","
        << (std::isfinite(strict_threshold) ? Num(strict_threshold, 6) : std::string()) << ","
        << (p.refinement() ? 1 : 0) << "," << p.build_version() << "\n";
  }
  return Status::Ok();
}

// The hinge fit of forcing i by definition `def`: its table row and CSV row.
Status PrintHingeRefit(const Refit& r, const std::string& def, int i) {
  std::vector<double> x, y;
  std::vector<std::string> regimes;
  std::set<std::string> builds;
  std::string run_ids;
  for (const auto& p : r.s.points()) {
    if (p.forcing_index() != i) continue;
    std::optional<double> v = PointValue(p, def);
    if (!v || !std::isfinite(*v)) continue;
    x.push_back(p.omega_rpm());
    y.push_back(*v);
    regimes.push_back(r.regime_test == "strict" ? p.regime_strict() : p.regime());
    builds.insert(p.build_version());
    run_ids += (run_ids.empty() ? "" : ";") + p.run_id();
  }
  std::string build_list;
  for (const std::string& b : builds) build_list += (build_list.empty() ? "" : ";") + b;
  StatusOr<analysis::HingeFit> fit =
      analysis::FitHinge(x, y, analysis::HingeOptionsFromRegimes(x, regimes));
  if (!fit.ok()) return fit.status();
  const bool transition = fit->outcome == analysis::HingeOutcome::kTransition;
  std::string interval = "-";
  if (transition && std::isfinite(fit->interval_low)) {
    interval = std::string(fit->interval_low_bounded ? "[" : "[<= ") + Num(fit->interval_low, 3) +
               ", " + Num(fit->interval_high, 3) + (fit->interval_high_bounded ? "]" : ")");
  }
  std::printf("  %-8s %8.4g %6.4g %4d  %-22s %9s  %-22s %s\n", ForcingName(r.s, i).c_str(),
              AmplitudeUm(r.s, i), r.s.forcings(i).frequency(), fit->n,
              analysis::HingeOutcomeName(fit->outcome),
              fit->outcome == analysis::HingeOutcome::kInsufficientData
                  ? "-"
                  : Num(fit->omega_c, 4).c_str(),
              interval.c_str(), Num(fit->c / r.mgd, 3).c_str());
  if (r.fits->is_open()) {
    *r.fits << def << "," << r.test_name << "," << ForcingName(r.s, i) << ","
            << Num(AmplitudeUm(r.s, i), 6) << "," << Num(r.s.forcings(i).frequency(), 6) << ","
            << fit->n << "," << analysis::HingeOutcomeName(fit->outcome) << ","
            << Num(fit->omega_c, 6) << "," << Num(fit->interval_low, 6) << ","
            << Num(fit->interval_high, 6) << "," << fit->interval_low_bounded << ","
            << fit->interval_high_bounded << "," << Num(fit->c / r.mgd, 6) << "," << build_list
            << "," << run_ids << "\n";
  }
  return Status::Ok();
}

// The onset per seed and combined of forcing i (engine/analysis/onset_refinement.h)
// by the regime test: its table row and CSV row.
void PrintOnsetRefit(const Refit& r, int i) {
  std::map<uint64_t, std::vector<analysis::ChainPoint>> chains;
  std::map<uint64_t, std::set<std::string>> chain_builds;
  std::set<std::string> builds;
  std::string run_ids;
  for (const auto& p : r.s.points()) {
    if (p.forcing_index() != i) continue;
    analysis::ChainPoint c;
    c.omega_rpm = p.omega_rpm();
    c.finished = IsTerminalState(p.run_state());
    c.regime = p.run_state() == drum::v1::RUN_STATE_SUCCEEDED
                   ? analysis::PointRegimeFromName(r.regime_test == "strict" ? p.regime_strict()
                                                                             : p.regime())
                   : analysis::PointRegime::kUnclassified;
    chains[p.seed()].push_back(c);
    if (p.run_state() == drum::v1::RUN_STATE_SUCCEEDED) {
      builds.insert(p.build_version());
      run_ids += (run_ids.empty() ? "" : ";") + p.run_id();
    }
  }
  std::vector<analysis::OnsetBracket> brackets;
  std::string per_seed;
  for (const auto& [seed, chain] : chains) {
    const analysis::ChainOnset c = analysis::RefineChain(chain, 1e300);
    brackets.push_back(c.onset);
    per_seed += (per_seed.empty() ? "" : "; ") + std::to_string(seed) + ": " +
                analysis::FormatOnsetBracket(c.onset);
    for (double w : c.intermittent_rpm) per_seed += " i" + Num(w, 4);
  }
  const analysis::CombinedOnset combined = analysis::CombineChains(brackets);
  std::printf("  %-8s %8.4g %6.4g  %-26s %s\n", ForcingName(r.s, i).c_str(), AmplitudeUm(r.s, i),
              r.s.forcings(i).frequency(), analysis::FormatOnsetBracket(combined.onset).c_str(),
              per_seed.c_str());
  if (r.fits->is_open()) {
    std::string build_list;
    for (const std::string& b : builds) build_list += (build_list.empty() ? "" : ";") + b;
    const analysis::OnsetBracket& b = combined.onset;
    *r.fits << "onset," << r.test_name << "," << ForcingName(r.s, i) << ","
            << Num(AmplitudeUm(r.s, i), 6) << "," << Num(r.s.forcings(i).frequency(), 6) << ","
            << combined.seeds << "," << analysis::OnsetOutcomeName(b.outcome) << ","
            << Num(b.omega_rpm, 6) << "," << Num(b.low_rpm, 6) << "," << Num(b.high_rpm, 6) << ","
            << std::isfinite(b.low_rpm) << "," << std::isfinite(b.high_rpm) << ",," << build_list
            << "," << run_ids << "\n";
  }
}

// The fraction rule's Omega_flow of forcing i: its table row.
void PrintFlowOnsetRefit(const Refit& r, int i) {
  std::map<double, analysis::SpeedRegimes> by_speed;
  for (const auto& p : r.s.points()) {
    if (p.forcing_index() != i || p.run_state() != drum::v1::RUN_STATE_SUCCEEDED) continue;
    const std::string& regime = r.regime_test == "strict" ? p.regime_strict() : p.regime();
    if (regime.empty()) continue;
    analysis::SpeedRegimes& at = by_speed[p.omega_rpm()];
    at.omega_rpm = p.omega_rpm();
    ++at.seeds;
    at.continuous += regime == "continuous";
  }
  std::vector<analysis::SpeedRegimes> counts;
  std::string cells;
  for (const auto& [w, at] : by_speed) {
    counts.push_back(at);
    cells += Num(w, 3) + ":" + std::to_string(at.continuous) + "/" + std::to_string(at.seeds) + " ";
  }
  std::printf("  %-8s %8.4g %6.4g  %-24s %s\n", ForcingName(r.s, i).c_str(), AmplitudeUm(r.s, i),
              r.s.forcings(i).frequency(),
              analysis::FormatFlowOnset(analysis::FindFlowOnset(counts)).c_str(), cells.c_str());
}

// `sweep refit`: the Omega_c hinge fit of every forcing redone from the stored
// points with each Delta K_min definition (all seeds together) and either
// regime test for the veto; optionally the points and fits as CSV.
int RefitSweep(DrumClient& client, const std::string& id,
               const std::vector<std::string>& definitions, std::string regime_test,
               double strict_threshold, const std::string& points_csv,
               const std::string& fits_csv) {
  StatusOr<drum::v1::Sweep> sweep = client.GetSweep(id);
  if (!sweep.ok()) return Fail(sweep.status());
  drum::v1::Sweep s = *sweep;
  // --strict-threshold: the points' strict regimes at that threshold replace the stored ones.
  if (std::isfinite(strict_threshold)) {
    StatusOr<std::map<std::string, std::string>> at = StrictRegimesAt(client, s, strict_threshold);
    if (!at.ok()) return Fail(at.status());
    for (auto& p : *s.mutable_points()) {
      auto it = at->find(p.run_id());
      p.set_regime_strict(it != at->end() ? it->second : "");
    }
    regime_test = "strict";
    std::fprintf(stderr, "strict regimes re-analysed from %zu runs' samples at %g m g d\n",
                 at->size(), strict_threshold);
  }
  const std::string test_name = regime_test == "strict" && std::isfinite(strict_threshold)
                                    ? "strict@" + Num(strict_threshold, 6)
                                    : regime_test;
  const double mgd = SweepGrainMgd(s);
  if (!points_csv.empty()) {
    if (Status st = WriteRefitPointsCsv(s, strict_threshold, points_csv); !st.ok()) return Fail(st);
  }
  std::ofstream fits;
  if (!fits_csv.empty()) {
    fits.open(fits_csv);
    if (!fits) return Fail(FileError("--fits-csv: cannot write " + fits_csv));
    fits << "definition,regime_test,forcing,amplitude_um,frequency_hz,n,outcome,omega_c_rpm,"
            "interval_low_rpm,"
            "interval_high_rpm,low_bounded,high_bounded,plateau_mgd,build_versions,run_ids\n";
  }
  std::printf(
      "sweep %s: Omega_c per forcing by Delta K_min definition (veto: %s regimes; values in m g d "
      "= %.4g J)\n",
      id.c_str(), test_name.c_str(), mgd);
  const Refit r{s, regime_test, test_name, mgd, &fits};
  for (const std::string& def : definitions) {
    std::printf("\n%s\n", def.c_str());
    std::printf("  %-8s %8s %6s %4s  %-22s %9s  %-22s %s\n", "FORCING", "A_um", "f_Hz", "N",
                "OUTCOME", "OMEGA_C", "95% INTERVAL", "PLATEAU");
    for (int i = 0; i < s.forcings_size(); ++i) {
      if (Status st = PrintHingeRefit(r, def, i); !st.ok()) return Fail(st);
    }
  }
  // The onset per seed and combined (engine/analysis/onset_refinement.h) by the
  // regime test, beside the hinge; a row per forcing in the fits CSV too.
  std::printf(
      "\nonset of continuous flow (%s regime test) per seed and combined (docs/analysis.md, "
      "\"The refined onset\")\n",
      test_name.c_str());
  std::printf("  %-8s %8s %6s  %-26s %s\n", "FORCING", "A_um", "f_Hz", "ONSET (rpm)",
              "PER SEED (i = intermittent speeds)");
  for (int i = 0; i < s.forcings_size(); ++i) PrintOnsetRefit(r, i);
  // The daemon's stored onset fits: the band over the strict thresholds.
  if (s.onset_fits_size() > 0) PrintOnsetTable(s);
  // The fraction rule of docs/reproduction.md s.6 over the points as they are:
  // per forcing and speed, the seeds the test calls continuous.
  std::printf(
      "\nonset of continuous flow (%s regime test, fraction rule): Omega_flow, the lowest speed "
      "from which at least half of the seeds flow continuously at every higher speed\n",
      test_name.c_str());
  std::printf("  %-8s %8s %6s  %-24s %s\n", "FORCING", "A_um", "f_Hz", "OMEGA_FLOW",
              "CONTINUOUS/SEEDS PER SPEED (rpm:count)");
  for (int i = 0; i < s.forcings_size(); ++i) PrintFlowOnsetRefit(r, i);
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

namespace {

// The flags of `drumsim sweep submit`.
struct SweepSubmitArgs {
  std::string scene_file, request_id, preset, name;
  std::vector<std::string> sets, forcings;
  std::vector<double> omegas;
  bool paper = false, watch = false;
  double eps = 0;
  int seeds = 1;
  std::string refine;
  double refine_tolerance = kNaN;
};

// Builds the CreateSweepRequest from the flags, submits it, prints the sweep's id,
// and with --watch follows it. Returns the exit code.
int SubmitSweep(const Common& common, const SweepSubmitArgs& args) {
  drum::v1::CreateSweepRequest request;
  if (!args.scene_file.empty() || !args.sets.empty()) {
    StatusOr<nlohmann::json> scene = LoadSceneJson(args.scene_file, args.sets);
    if (!scene.ok()) return Fail(scene.status());
    request.set_scene_json(scene->dump());
  }
  for (const std::string& text : args.forcings) {
    StatusOr<drum::v1::Forcing> f = ParseForcing(text);
    if (!f.ok()) return Fail(f.status());
    *request.add_forcings() = *f;
  }
  for (double w : args.omegas) request.add_omega_rpm(w);
  request.set_preset(args.preset);
  if (args.seeds > 1) request.set_seeds(args.seeds);
  if (args.eps != 0) request.set_model_eps(args.eps);
  request.set_refine(args.refine);
  if (std::isfinite(args.refine_tolerance)) {
    request.set_refine_tolerance_rpm(args.refine_tolerance);
  }
  request.set_request_id(args.request_id);
  request.set_name(args.name);
  DrumClient client(common.ClientOptions());
  StatusOr<drum::v1::Sweep> created = client.CreateSweep(request);
  if (!created.ok()) return Fail(created.status());
  std::printf("%s\n", created->id().c_str());
  std::fflush(stdout);
  return args.watch ? FollowSweep(client, created->id()) : kExitOk;
}

// `drumsim sweep submit`: a sweep from a base scene and its grid.
void AddSweepSubmitCommand(CLI::App* sweep, int* exit_code) {
  auto* sub = sweep->add_subcommand(
      "submit",
      "queue a sweep; prints its id on the first line. Units: A in um, f in Hz, Omega in rpm");
  auto common = std::make_shared<Common>();
  auto args = std::make_shared<SweepSubmitArgs>();
  AddCommon(sub, common);
  sub->add_option("--preset", args->preset,
                  "paper: the study's forcings a-k (Table 2) over Omega = 1,2,3,4,5,6,8,10 rpm; "
                  "study: those and the study's protocol on the base scene (level settled bed, no "
                  "pre-rotation, two whole turns at dt = t_c/50, steady window [0.5, 1]); "
                  "--forcing/--omega replace the lists")
      ->check(CLI::IsMember({"paper", "study"}));
  sub->add_option("--seeds", args->seeds,
                  "independently filled beds per (forcing, Omega): particles.seed = the base "
                  "scene's seed + 0..K-1; every seed enters the Omega_c fit (default 1)")
      ->check(CLI::Range(1, 64));
  sub->add_option("--refine", args->refine,
                  "onset: per forcing and seed, after the --omega speeds, bisect where the "
                  "strict regime changes (the top-most change) until the bracket is within "
                  "--refine-tolerance; the daemon adds the points and stores the onset "
                  "(docs/analysis.md, 'The refined onset')")
      ->check(CLI::IsMember({"onset"}));
  sub->add_option("--refine-tolerance", args->refine_tolerance,
                  "rpm: the onset bracket's width at which the refinement stops (default "
                  "0.125; (0, 10])");
  sub->add_option("--scene", args->scene_file, "base scene JSON file (docs/scene.md)");
  sub->add_option("--set", args->sets, "override a base scene key: key.path=value (repeatable)");
  sub->add_option("--omega", args->omegas, "drum speed Omega in rpm (repeatable)");
  sub->add_option("--forcing", args->forcings,
                  "a forcing A:f_Hz[:label]: amplitude in um (micrometres) or with a unit "
                  "(0.833um, 833nm, 8.33e-7m), frequency in Hz, e.g. 0.833:120:h (repeatable)");
  sub->add_option("--model-eps", args->eps, "eps held fixed in the model fit (default 0.01)");
  sub->add_option("--request-id", args->request_id,
                  "idempotency key: a retry returns the same sweep");
  sub->add_option("--name", args->name,
                  "a label for the sweep; its points are named NAME/FORCING/OMEGA (list --name "
                  "'NAME/*' lists them); at most 128 bytes");
  sub->add_flag("--watch", args->watch, "follow the sweep until it ends (like sweep watch)");
  sub->callback([common, args, exit_code] { *exit_code = SubmitSweep(*common, *args); });
}

// `drumsim sweep get ID`.
void AddSweepGetCommand(CLI::App* sweep, int* exit_code) {
  auto output = std::make_shared<OutputOptions>();
  CLI::App* sub = AddSweepIdCommand(
      sweep, "get",
      "show a sweep: its points (A in um, Omega in rpm, Delta K_min in J), Omega_c per "
      "forcing and the model fit; -o csv: the points table",
      exit_code, [output](DrumClient& client, const std::string& id) {
        if (Status st = CheckNoHeaders(*output, /*text_is_table=*/false); !st.ok()) return Fail(st);
        StatusOr<drum::v1::Sweep> s = client.GetSweep(id);
        if (!s.ok()) return Fail(s.status());
        switch (output->Format()) {
          case OutputFormat::kJson:
            std::printf("%s\n", SweepToJson(*s).dump(2).c_str());
            break;
          case OutputFormat::kCsv:
            std::fputs(PointTable(*s).Render(OutputFormat::kCsv, !output->no_headers).c_str(),
                       stdout);
            break;
          default:
            PrintSweepText(*s, output->Format() == OutputFormat::kWide);
        }
        return kExitOk;
      });
  AddOutputOptions(sub, output.get());
}

// `drumsim sweep list`.
void AddSweepListCommand(CLI::App* sweep, int* exit_code) {
  auto* sub = sweep->add_subcommand("list", "list sweeps, newest first");
  auto common = std::make_shared<Common>();
  auto limit = std::make_shared<int>(20);
  auto output = std::make_shared<OutputOptions>();
  AddCommon(sub, common);
  sub->add_option("--limit", *limit, "at most this many sweeps (default 20)")
      ->check(CLI::PositiveNumber);
  AddOutputOptions(sub, output.get());
  sub->callback([common, limit, output, exit_code] {
    if (Status st = CheckNoHeaders(*output, /*text_is_table=*/true); !st.ok()) {
      *exit_code = Fail(st);
      return;
    }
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
    if (output->Format() == OutputFormat::kJson) {
      nlohmann::json list = nlohmann::json::array();
      for (const auto& s : sweeps) list.push_back(SweepToJson(s));
      std::printf("%s\n", list.dump(2).c_str());
    } else {
      std::fputs(SweepTable(sweeps).Render(output->Format(), !output->no_headers).c_str(), stdout);
    }
    *exit_code = kExitOk;
  });
}

// `drumsim sweep refit ID`: the fits again from the stored points, printed.
void AddSweepRefitCommand(CLI::App* sweep, int* exit_code) {
  struct RefitArgs {
    std::vector<std::string> definitions;
    std::string regime = "operational", points_csv, fits_csv;
    double strict_threshold = kNaN;
  };
  auto args = std::make_shared<RefitArgs>();
  CLI::App* sub = AddSweepIdCommand(
      sweep, "refit",
      "redo each forcing's Omega_c fit from the stored points with each Delta K_min definition "
      "(lowest, gap_mean, gap_median; docs/analysis.md, 'Delta K_min as the study defines it'), "
      "all seeds together, and the onset of continuous flow by the regime test; prints the "
      "tables, nothing is stored",
      exit_code, [args](DrumClient& client, const std::string& id) {
        std::vector<std::string> defs = args->definitions;
        if (defs.empty()) defs = {"lowest", "gap_mean", "gap_median"};
        return RefitSweep(client, id, defs, args->regime, args->strict_threshold, args->points_csv,
                          args->fits_csv);
      });
  sub->add_option("--definition", args->definitions,
                  "lowest, gap_mean, gap_median or stored (the runs' own delta_k_min); repeatable "
                  "(default: the first three)")
      ->check(CLI::IsMember({"lowest", "gap_mean", "gap_median", "stored"}));
  sub->add_option("--regime", args->regime,
                  "which regime vetoes a \"no transition\" answer: operational (default) or strict")
      ->check(CLI::IsMember({"operational", "strict"}));
  sub->add_option("--strict-threshold", args->strict_threshold,
                  "re-analyse every SUCCEEDED point's stored samples with the strict return "
                  "test at this threshold (m g d above the vibration floor; the runs' own is "
                  "analysis.strict_return_threshold, default 1) and use it as the regime "
                  "(implies --regime strict)")
      ->check(CLI::Range(0.0, 1000.0));
  sub->add_option("--points-csv", args->points_csv,
                  "write every point with each definition to this CSV");
  sub->add_option("--fits-csv", args->fits_csv, "write the fits to this CSV");
}

}  // namespace

void AddSweepCommands(CLI::App& app, int* exit_code) {
  CLI::App* sweep = app.add_subcommand(
      "sweep", "parameter sweeps on drumsimd: forcings (A, f) x drum speeds Omega over one scene");
  sweep->require_subcommand(1);
  AddSweepSubmitCommand(sweep, exit_code);
  AddSweepGetCommand(sweep, exit_code);
  AddSweepListCommand(sweep, exit_code);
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
  AddSweepRefitCommand(sweep, exit_code);
  // watch
  AddSweepIdCommand(
      sweep, "watch",
      "follow a sweep: progress per point and the fits as they are made; exit 0 "
      "if it SUCCEEDED (3 failed, 4 cancelled)",
      exit_code, [](DrumClient& client, const std::string& id) { return FollowSweep(client, id); });
}

}  // namespace drum::client
