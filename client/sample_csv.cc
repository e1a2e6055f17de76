#include "client/sample_csv.h"

#include <cmath>
#include <cstdio>

namespace drum::client {

std::string SampleCsvHeader(char separator) {
  std::string out;
  for (const engine::SampleField& f : engine::kSampleFields) {
    if (!out.empty()) out += separator;
    out += f.name;
  }
  return out;
}

std::string SampleRow(const engine::Sample& s, const SampleRowStyle& style) {
  std::string out;
  char buf[64];
  bool first = true;
  for (const engine::SampleField& f : engine::kSampleFields) {
    if (!first) out += style.separator;
    first = false;
    if (f.is_integer()) {
      std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(s.*f.int_member));
      out += buf;
    } else if (const double v = s.*f.double_member; std::isnan(v)) {
      out += style.absent;
    } else {
      std::snprintf(buf, sizeof buf, "%.*g", f.csv_digits, v);
      out += buf;
    }
  }
  return out;
}

}  // namespace drum::client
