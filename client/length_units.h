// Vibration amplitudes on drumsim's command line (--amplitude, --amplitude-min,
// --amplitude-max, the A of --forcing A:f): a number with an optional length unit,
// converted to micrometres (docs/cli.md, "Units").
//
//   0.8um, 0.8µm (U+00B5) or 0.8μm (U+03BC)  -> 0.8 um
//   800nm -> 0.8 um;  8e-7m -> 0.8 um;  0.0008mm -> 0.8 um
//   0.8 (bare) -> 0.8 um, as before units existed
//   800e-9 (bare, 0 < |A| < 1e-3) -> refused: an SI value typed by habit; the
//   message names both readings (8e-13 m as micrometres, or 0.8 um as metres)
//
// Output spells the unit "um" in text and CSV; plots draw the micro sign µ
// (U+00B5), never the Greek mu or gnuplot's Symbol-font m.
#ifndef DRUM_CLIENT_LENGTH_UNITS_H_
#define DRUM_CLIENT_LENGTH_UNITS_H_

#include <CLI/CLI.hpp>
#include <string>

#include "base/status.h"

namespace drum::client {

// Bare numbers with 0 < |A| below this are refused (an SI value in metres by habit).
inline constexpr double kSmallestBareAmplitudeUm = 1e-3;

// `text` as micrometres; INVALID_ARGUMENT naming `flag`, the text and the forms
// allowed (and both readings of a tiny bare number).
StatusOr<double> ParseAmplitudeUm(const std::string& flag, const std::string& text);

// A CLI11 transform for an amplitude option: rewrites the value to micrometres
// (ParseAmplitudeUm), so the option's double receives um; its error is a usage
// error (CLI11 puts the flag's name in front).
CLI::Validator AmplitudeInMicrometres();

// The one spelling of the micrometre in every output, text and plots alike:
// "um" (ASCII, as the CLI's `--amplitude 0.8um`, the CSV columns `amplitude_um`
// and every table print it; the input side also accepts "\u00b5m" and "\u03bcm").
inline constexpr const char* kPlotMicrometre = "um";

}  // namespace drum::client

#endif  // DRUM_CLIENT_LENGTH_UNITS_H_
