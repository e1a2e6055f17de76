// VTK XML PolyData (.vtp) snapshots and the .pvd index ParaView opens, written
// as ASCII without linking VTK. Not thread-safe; one writer per run.
#ifndef DRUM_ENGINE_VTK_WRITER_H_
#define DRUM_ENGINE_VTK_WRITER_H_

#include <string>
#include <utility>
#include <vector>

#include "engine/run_driver.h"
#include "engine/status.h"

namespace drum::engine {

class VtkSeriesWriter {
 public:
  // Files go to dir/snapshot_NNNNNN.vtp and dir/snapshots.pvd.
  explicit VtkSeriesWriter(std::string dir) : dir_(std::move(dir)) {}

  // Writes one snapshot (radius in m, time in s) and rewrites the index.
  Status Write(double time, double radius, const std::vector<ParticleState>& particles);
  int count() const { return static_cast<int>(entries_.size()); }

 private:
  std::string dir_;
  std::vector<std::pair<double, std::string>> entries_;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_VTK_WRITER_H_
