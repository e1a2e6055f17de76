// A small gnuplot runner for drumsim's `plot` commands: one script body rendered to
// PREFIX.svg (terminal svg) and PREFIX.png (terminal pngcairo), by running `gnuplot` as
// a subprocess (found on PATH) on a generated script, kept as PREFIX.gp so the plot can
// be edited and re-rendered by hand. Data travel inside the script as datablocks, so
// the script is self-contained.
//
// Not thread-safe with respect to the files it writes (callers pick distinct prefixes).
#ifndef DRUM_CLIENT_GNUPLOT_PLOT_H_
#define DRUM_CLIENT_GNUPLOT_PLOT_H_

#include <string>
#include <vector>

#include "base/status.h"

namespace drum::client {

class GnuplotScript {
 public:
  // Adds a datablock `$name` holding `rows` (each a row of numbers, written with 10
  // significant digits; NaN is written as "NaN", which gnuplot skips).
  void AddDataBlock(const std::string& name, const std::vector<std::vector<double>>& rows);
  // Appends one line of gnuplot commands (set ..., plot ...).
  void AddLine(const std::string& line);
  // The whole script for one terminal: data blocks, then the commands.
  std::string Body() const;

 private:
  std::string data_;
  std::string commands_;
};

// Quotes `s` as a gnuplot single-quoted string ('' escapes a quote).
std::string GnuplotQuote(const std::string& s);

// Writes PREFIX.gp (SVG then PNG, 1000x650 px) and runs `gnuplot PREFIX.gp`.
// Unavailable if gnuplot cannot be started, Internal if it exits non-zero (its stderr is
// passed through) or an output file is missing afterwards, InvalidArgument for an empty
// prefix, DataLoss if the script cannot be written.
Status RenderSvgAndPng(const GnuplotScript& script, const std::string& prefix);

}  // namespace drum::client

#endif  // DRUM_CLIENT_GNUPLOT_PLOT_H_
