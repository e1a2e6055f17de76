// VTK XML PolyData (.vtp) snapshots and the .pvd index ParaView opens, written
// as ASCII without linking VTK. Each particle is a point and a vertex cell (so
// ParaView's Surface view shows it; Glyph or Point Gaussian with the `radius`
// array draws spheres), with the point arrays `id` (the particle's index: the
// row of particles.csv, stable through the run), `radius` (m), `velocity` (m/s)
// and `angular_velocity` (rad/s). With each snapshot_NNNNNN.vtp the drum at
// that instant, drum/drum_NNNNNN.vtp: the cylinder (48 quads) and both caps at their
// axial positions, turned by Omega t, with a seam line along the cylinder so the
// rotation shows, and the cell array `part` (0 cylinder, 1 left cap, 2 right cap,
// 3 seam); the .pvd lists it as part 1 of each time step, so ParaView opens grains
// and drum together. Not thread-safe; one writer per run.
#ifndef DRUM_ENGINE_VTK_WRITER_H_
#define DRUM_ENGINE_VTK_WRITER_H_

#include <string>
#include <utility>
#include <vector>

#include "engine/drum_walls.h"
#include "engine/particle_state.h"
#include "engine/status.h"

namespace drum::engine {

class VtkSeriesWriter {
 public:
  // Files go to dir/snapshot_NNNNNN.vtp and dir/snapshots.pvd.
  explicit VtkSeriesWriter(std::string dir) : dir_(std::move(dir)) {}

  // Writes one snapshot (radius in m, time in s), the drum at `time`
  // (`walls`), and rewrites the index.
  Status Write(double time, double radius, const std::vector<ParticleState>& particles,
               const DrumWalls& walls);
  int count() const { return static_cast<int>(entries_.size()); }
  // The series so far (time s, file name), for a checkpoint; Resume continues
  // a series that a checkpointed run had started (no file is rewritten).
  const std::vector<std::pair<double, std::string>>& entries() const { return entries_; }
  void Resume(std::vector<std::pair<double, std::string>> entries) {
    entries_ = std::move(entries);
  }

 private:
  std::string dir_;
  std::vector<std::pair<double, std::string>> entries_;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_VTK_WRITER_H_
