// The one live view of a run, shared by `drumsim run` (its own engine, drawn on
// stderr) and `drumsim watch` (a drumsimd run, on stdout): the same lines and the
// same column order (docs/cli.md, "Live output").
//
// On a terminal, three lines redrawn in place at most every 100 ms:
//   TITLE  running  [#########.....]  31.0%  t=0.62/2 s  4.1e+05 steps/s  ETA 1m02s
//   sample 62  t=0.62 s  K=1.2e-06 J  Krot=... J  Krigid=... J  U=... J
//   K(t) <sparkline of K over the run so far>
// Piped, for scripts (LIGGGHTS' thermo habit): first one header line naming each
// column with its unit, `# index time[s] step kinetic_translational[J] ...`
// (omitted with `headers` false), then one line per sample: the columns of
// samples.csv in its order and precision, space-separated, `nan` for an absent
// value (client/sample_csv.h); while the bed settles (no samples yet), a comment
// line `# settling t=... s ...` at most every 2 s. Lines starting with '#' are
// comments to gnuplot, numpy.loadtxt and awk '!/^#/'.
//
// Not thread-safe: one thread feeds a view.
#ifndef DRUM_CLIENT_LIVE_VIEW_H_
#define DRUM_CLIENT_LIVE_VIEW_H_

#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "engine/run_scene.h"
#include "engine/sample.h"

namespace drum::client {

class LiveView {
 public:
  // `out` is not owned. `planned_end` (s of the rotating phase, e.g. from the
  // scene) drives the bar until the first progress report arrives.
  LiveView(std::FILE* out, bool terminal, std::string title, double planned_end, bool headers);

  void OnSample(const engine::Sample& s);
  void OnProgress(const engine::Progress& p);
  // Draws the final state (terminal) and flushes.
  void Finish();

  // "# index time[s] step ...": the piped header, no line end.
  static std::string HeaderLine();

 private:
  void Draw(bool force);
  std::string Sparkline(size_t width) const;

  std::FILE* const out_;
  const bool terminal_;
  const std::string title_;
  const double planned_end_;
  bool headers_;  // still to print (piped)
  engine::Sample last_;
  engine::Progress progress_;
  std::string phase_;  // progress_.phase, owned
  bool have_sample_ = false;
  bool have_progress_ = false;
  std::vector<double> k_;  // J, K of every sample so far
  bool drawn_ = false;
  std::chrono::steady_clock::time_point last_draw_;
  std::chrono::steady_clock::time_point last_settling_line_;
};

}  // namespace drum::client

#endif  // DRUM_CLIENT_LIVE_VIEW_H_
