// `drumsim vibration-response`: the frequency response of a scene's settled bed
// to its wall vibration (docs/analysis.md "Delta K_min as the study defines it"). The bed is
// settled once (or taken from the bed cache); for each frequency the probe of
// engine/vibration_probe.h runs it in a resting drum with the walls vibrating at
// a constant peak wall speed v = 2 pi f A (A = v / (2 pi f)), and the table gives
// the bed's mean K - K_rigid against M v^2 / 4, the bed following the walls
// rigidly. A ratio well above 1 is a resonance of the bed on its wall springs.
#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "client/commands.h"
#include "client/gnuplot_plot.h"
#include "client/length_units.h"
#include "client/scene_input.h"
#include "client/service_cli.h"
#include "engine/run_scene.h"
#include "engine/scene.h"
#include "engine/vibration_probe.h"

namespace drum::client {
namespace {

struct ResponseArgs {
  std::string scene_file, preset, out, bed_cache = DefaultBedCache();
  std::vector<std::string> overrides;
  std::vector<double> frequencies = {30, 60, 90, 105, 120, 135, 150, 180, 240, 360};  // Hz
  double wall_speed_um_s = 0;  // um/s; 0: the scene's 2 pi f A
  double time = 0.2;           // s, measuring time per frequency
  double transient = 0.05;     // s
};

std::string Fmt(double v, int digits = 4) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*g", digits, v);
  return buf;
}

// --out's plot: the ratio against f, with the rigid-following line at 1.
Status WriteResponsePlot(const ResponseArgs& a, const engine::Scene& scene, double v,
                         const std::vector<std::vector<double>>& rows) {
  GnuplotScript g;
  g.AddDataBlock("response", rows);
  g.AddLine("set title " +
            GnuplotQuote("Vibration response of the settled bed at constant wall speed " +
                         Fmt(v * 1e6) + " " + kPlotMicrometre + "/s (" +
                         std::to_string(scene.ParticleCount()) + " grains)"));
  g.AddLine("set xlabel 'f (Hz)'");
  g.AddLine("set ylabel 'mean K - K_{rigid} / (M v^2/4)'");
  g.AddLine("set logscale y");
  g.AddLine("set grid");
  g.AddLine("set key off");
  g.AddLine(
      "plot $response using 1:2 with linespoints lw 2 pt 7 lc rgb '#0072B2', 1 with lines dt 2 "
      "lc rgb '#555555'");
  return RenderSvgAndPng(g, a.out);
}

// The peak wall speed (m/s): --wall-speed, else the scene's 2 pi f A; checked, as
// is every frequency against the scene's time step.
StatusOr<double> ResponseWallSpeed(const ResponseArgs& a, const engine::Scene& scene) {
  const double v = a.wall_speed_um_s > 0 ? a.wall_speed_um_s * 1e-6
                                         : 2 * std::numbers::pi * scene.vibration_frequency *
                                               scene.vibration_amplitude;
  if (!(v > 0)) {
    return Status::InvalidArgument(
        "--wall-speed: value 0; give a wall speed in um/s, or a scene with "
        "vibration.amplitude > 0");
  }
  for (double f : a.frequencies) {
    if (!(f > 0 && f * scene.dt <= 0.05)) {
      return Status::InvalidArgument("--frequency: value " + Fmt(f) +
                                     " is out of range; allowed (0, " + Fmt(0.05 / scene.dt) +
                                     "] Hz (20 steps per period at time.dt)");
    }
  }
  return v;
}

int RunResponse(const ResponseArgs& a) {
  StatusOr<nlohmann::json> sj = LoadSceneJson(a.scene_file, a.overrides, a.preset);
  if (!sj.ok()) return Fail(sj.status());
  StatusOr<engine::Scene> parsed = engine::SceneFromJson(*sj);
  if (!parsed.ok())
    return Fail(Status::InvalidArgument("invalid scene: " + parsed.status().message()));
  engine::Scene scene = *parsed;
  if (!scene.explicit_particles.empty()) {
    return Fail(Status::InvalidArgument(
        "particles.explicit: the response scan needs a filled, settled bed"));
  }
  StatusOr<double> wall_speed = ResponseWallSpeed(a, scene);
  if (!wall_speed.ok()) return Fail(wall_speed.status());
  const double v = *wall_speed;
  engine::RunOptions options;
  options.bed_cache_dir = a.bed_cache;
  options.cost_limits = engine::CostLimits{};
  std::fprintf(stderr, "settling the bed (or loading it from %s) ...\n", a.bed_cache.c_str());
  StatusOr<std::vector<engine::ParticleState>> bed = engine::SettledBed(scene, options);
  if (!bed.ok()) return Fail(bed.status());
  const double mgd = scene.ParticleMass() * engine::Norm(scene.gravity) * scene.particle_diameter;
  std::printf(
      "# vibration response of %lld grains at a constant peak wall speed %.4g um/s (%s s per point "
      "after %s s); energies in m g d = %.4g J\n",
      static_cast<long long>(scene.ParticleCount()), v * 1e6, Fmt(a.time).c_str(),
      Fmt(a.transient).c_str(), mgd);
  std::printf("%9s %10s %14s %16s %9s\n", "f_Hz", "A_um", "K_vib_mgd", "K_rigid_follow", "RATIO");
  std::vector<std::vector<double>> rows;
  std::ofstream csv;
  if (!a.out.empty()) {
    csv.open(a.out + ".csv");
    if (!csv) return Fail(FileError("--out: cannot write " + a.out + ".csv"));
    csv << "frequency_hz,amplitude_um,wall_speed_um_s,mean_excess_J,rigid_following_J,ratio,"
           "steps\n";
  }
  for (double f : a.frequencies) {
    engine::Scene s = scene;
    s.vibration_frequency = f;
    s.vibration_amplitude = v / (2 * std::numbers::pi * f);
    s.vibration_floor_time = a.time;
    s.vibration_floor_transient = a.transient;
    StatusOr<engine::VibrationResponse> r = engine::MeasureVibrationResponse(s, *bed);
    if (!r.ok()) return Fail(r.status());
    std::printf("%9.4g %10.4g %14.4g %16.4g %9.3g\n", f, s.vibration_amplitude * 1e6,
                r->mean_excess / mgd, r->rigid_following / mgd, r->ratio);
    std::fflush(stdout);
    rows.push_back({f, r->ratio});
    if (csv.is_open()) {
      csv << Fmt(f, 10) << "," << Fmt(s.vibration_amplitude * 1e6, 10) << "," << Fmt(v * 1e6, 10)
          << "," << Fmt(r->mean_excess, 10) << "," << Fmt(r->rigid_following, 10) << ","
          << Fmt(r->ratio, 10) << "," << r->steps << "\n";
    }
  }
  if (!a.out.empty()) {
    if (Status st = WriteResponsePlot(a, scene, v, rows); !st.ok()) return Fail(st);
    std::printf("# wrote %s.{csv,svg,png,gp}\n", a.out.c_str());
  }
  return kExitOk;
}

}  // namespace

void AddResponseCommands(CLI::App& app, int* exit_code) {
  auto a = std::make_shared<ResponseArgs>();
  CLI::App* sub = app.add_subcommand("vibration-response",
                                     "scan the wall vibration's frequency at a constant peak wall "
                                     "speed on the scene's settled bed "
                                     "(resting drum) and print the bed's mean K - K_rigid against "
                                     "M v^2/4 (following the walls rigidly); "
                                     "local, no daemon. Units: Hz, um/s, s");
  sub->add_option("--scene", a->scene_file,
                  "scene JSON file (docs/scene.md); default: the paper's scene");
  sub->add_option("--set", a->overrides, "override a scene key: key.path=value (repeatable)");
  sub->add_option("--preset", a->preset, kScenePresetHelp)->check(CLI::IsMember({"study"}));
  sub->add_option("--frequency", a->frequencies,
                  "frequencies in Hz (repeatable; default 30 ... 360)");
  sub->add_option("--wall-speed", a->wall_speed_um_s,
                  "peak wall speed 2 pi f A in um/s (default: the scene's vibration)")
      ->check(CLI::Range(0.0, 1e6));
  sub->add_option("--time", a->time, "measuring seconds per frequency (default 0.2)")
      ->check(CLI::Range(1e-4, 100.0));
  sub->add_option("--transient", a->transient, "seconds before measuring (default 0.05)")
      ->check(CLI::Range(0.0, 100.0));
  sub->add_option("--bed-cache", a->bed_cache,
                  "directory of cached settled beds (default: that of drumsim run)");
  sub->add_option("--out", a->out, "write PREFIX.csv and the plot PREFIX.{svg,png,gp}");
  sub->callback([a, exit_code] { *exit_code = RunResponse(*a); });
}

}  // namespace drum::client
