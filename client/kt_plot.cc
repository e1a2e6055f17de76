#include "client/kt_plot.h"

#include <cmath>
#include <sstream>

#include "client/fit_plots.h"
#include "client/gnuplot_plot.h"

namespace drum::client {

double GrainEnergyScale(const engine::Scene& scene) {
  return scene.ParticleMass() * engine::Norm(scene.gravity) * scene.particle_diameter;
}

void TakeWindowAndScaleFromScene(const engine::Scene& scene, KtPlotInput* input) {
  input->window_start = scene.steady_window_start;
  input->window_end = scene.steady_window_end;
  const double mgd = GrainEnergyScale(scene);
  if (mgd > 0) input->energy_scale = mgd;
}

Status WriteKtPlot(const KtPlotInput& in, const std::string& prefix, std::ostream& log) {
  if (in.samples.empty()) return Status::InvalidArgument("no samples to plot");
  StatusOr<analysis::RunAnalysis> ra =
      analysis::AnalyzeRun(in.samples, in.window_start, in.window_end, in.energy_scale);
  if (!ra.ok()) {
    return Status::InvalidArgument("--window-start/--window-end/--energy-scale: " +
                                   ra.status().message());
  }
  std::ostringstream csv;
  csv << "time,kinetic_translational,kinetic_rigid,excess,in_window\n";
  std::vector<std::vector<double>> data;
  for (const auto& s : in.samples) {
    const bool inside = s.time >= ra->window_start_s && s.time <= ra->window_end_s;
    csv << Num(s.time, 10) << "," << Num(s.kinetic_translational, 10) << ","
        << Num(s.kinetic_rigid, 10) << "," << Num(s.kinetic_translational - s.kinetic_rigid, 10)
        << "," << (inside ? 1 : 0) << "\n";
    data.push_back({s.time, s.kinetic_translational, s.kinetic_rigid});
  }
  if (Status s = WriteTextFile(prefix + ".csv", csv.str()); !s.ok()) return s;

  GnuplotScript gp;
  gp.AddDataBlock("kt", data);
  std::ostringstream title;
  if (!in.label.empty()) title << in.label << ": ";
  title << "K(t) and K_{rigid}(t); steady window " << CaptionNum(ra->window_start_s, 4) << "-"
        << CaptionNum(ra->window_end_s, 4)
        << " s: {/Symbol D}K_{min} = " << CaptionNum(ra->delta_k_min, 3) << " J, "
        << analysis::RegimeName(ra->regime) << ", " << ra->avalanche_count << " avalanches";
  if (std::isfinite(ra->mean_avalanche_period)) {
    title << ", period " << Num(ra->mean_avalanche_period, 3) << " s";
  }
  gp.AddLine("set title " + GnuplotQuote(title.str()));
  gp.AddLine("set xlabel 'time t (s)'");
  gp.AddLine("set ylabel 'kinetic energy (J)'");
  gp.AddLine("set grid");
  gp.AddLine("set key top right opaque box");
  if (!in.linear_y) gp.AddLine("set logscale y");
  gp.AddLine("set format y '%.0e'");
  gp.AddLine("set object 1 rect from " + Num(ra->window_start_s, 10) + ", graph 0 to " +
             Num(ra->window_end_s, 10) +
             ", graph 1 fillcolor rgb '#dde8f5' fillstyle solid 1.0 noborder behind");
  gp.AddLine(
      "plot $kt using 1:2 with lines lw 1.5 lc rgb '#c0392b' title 'K (translational)', "
      "$kt using 1:3 with lines lw 2 dt 2 lc rgb '#1f3b73' title 'K_{rigid} (co-rotating bed)', "
      "NaN with boxes fillcolor rgb '#dde8f5' fillstyle solid title 'steady window'");
  if (Status s = RenderSvgAndPng(gp, prefix); !s.ok()) return s;
  log << "wrote " << prefix << ".svg, " << prefix << ".png, " << prefix << ".csv, " << prefix
      << ".gp\n";
  log << "delta_k_min = " << Num(ra->delta_k_min) << " J, regime "
      << analysis::RegimeName(ra->regime) << ", avalanches " << ra->avalanche_count
      << ", mean period " << Num(ra->mean_avalanche_period) << " s\n";
  return Status::Ok();
}

}  // namespace drum::client
