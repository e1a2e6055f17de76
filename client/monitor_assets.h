// The monitor's web assets (client/monitor_web/ and the chart library uPlot
// from <build>/web-deps), built into drumsim by cmake/embed_files.cmake so the
// monitor needs no files and no network at run time.
#ifndef DRUM_CLIENT_MONITOR_ASSETS_H_
#define DRUM_CLIENT_MONITOR_ASSETS_H_

#include <cstddef>
#include <string>

namespace drum::client {

struct MonitorAsset {
  const char* name;  // e.g. "app.js", served at /assets/app.js
  const unsigned char* data;
  size_t size;
};

// The asset called `name`, or null.
const MonitorAsset* FindMonitorAsset(const std::string& name);

}  // namespace drum::client

#endif  // DRUM_CLIENT_MONITOR_ASSETS_H_
