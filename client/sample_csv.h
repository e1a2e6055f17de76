// The one text form of a run's samples: the header and rows of samples.csv
// (`drumsim run`), `drumsim export` and the lines of a piped `drumsim watch`.
// Columns are engine::kSampleFields in order, named as there (units:
// engine/sample.h, docs/service.md); integers exactly, doubles at 17
// significant digits (they parse back bit for bit). An absent value (NaN: a
// field the run's stored samples predate) is an empty CSV cell and "nan" in a
// watch line (space-separated, so that a cell is never empty).
#ifndef DRUM_CLIENT_SAMPLE_CSV_H_
#define DRUM_CLIENT_SAMPLE_CSV_H_

#include <string>

#include "engine/sample.h"

namespace drum::client {

struct SampleRowStyle {
  char separator;
  const char* absent;  // written for a NaN value
};
inline constexpr SampleRowStyle kCsvRow{',', ""};
inline constexpr SampleRowStyle kWatchLine{' ', "nan"};

// "index,time,step,...": the field names, no line end.
std::string SampleCsvHeader(char separator = ',');
// One row of values, no line end.
std::string SampleRow(const engine::Sample& sample, const SampleRowStyle& style = kCsvRow);

}  // namespace drum::client

#endif  // DRUM_CLIENT_SAMPLE_CSV_H_
