// VTK XML PolyData (.vtp) snapshots and the .pvd index ParaView opens, written
// without linking VTK. Each snapshot has two parts, listed together in
// snapshots.pvd so ParaView loads them side by side:
//  - part 0, snapshot_NNNNNN.vtp: each particle a point and a vertex cell
//    (Glyph or Point Gaussian with the `radius` array draws spheres), with the
//    point arrays id (the particle's index, stable for the whole run), radius
//    (m), velocity (m/s) and angular_velocity (rad/s);
//  - part 1, drum_NNNNNN.vtp (when the writer has the drum): the cylinder as a
//    ring of quads and the two caps as polygons, at the snapshot's rotation
//    phase and axial wall positions; the cell array `segment` (0..kSegments-1
//    around the axis, -1 and -2 for the left and right caps) makes the
//    rotation visible when coloured.
// Format: ASCII (default) or binary appended data (raw, little-endian, UInt64
// block headers), which ParaView reads faster and stores smaller
// (docs/performance.md section 11). Not thread-safe; one writer per run.
#ifndef DRUM_ENGINE_VTK_WRITER_H_
#define DRUM_ENGINE_VTK_WRITER_H_

#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "base/status.h"
#include "engine/drum_walls.h"
#include "engine/particle_state.h"

namespace drum::engine {

enum class VtkFormat { kAscii, kBinary };

// Parses "ascii" / "binary" (the --snapshot-format flag); INVALID_ARGUMENT
// naming `field` otherwise.
StatusOr<VtkFormat> ParseVtkFormat(const std::string& name, const std::string& field);

class VtkSeriesWriter {
 public:
  static constexpr int kSegments = 48;  // quads around the drum's axis

  struct Options {
    VtkFormat format = VtkFormat::kAscii;
    std::optional<DrumWalls> drum;  // set: a drum part beside every snapshot
  };

  // Files go to dir/snapshot_NNNNNN.vtp, dir/drum_NNNNNN.vtp and dir/snapshots.pvd.
  explicit VtkSeriesWriter(std::string dir) : dir_(std::move(dir)) {}
  VtkSeriesWriter(std::string dir, Options options)
      : dir_(std::move(dir)), options_(std::move(options)) {}

  // Writes one snapshot (radius in m, time in s since the rotating phase began,
  // which sets the drum's phase) and rewrites the index.
  Status Write(double time, double radius, const std::vector<ParticleState>& particles);
  int count() const { return static_cast<int>(entries_.size()); }
  // The series so far (time s, particle file name), for a checkpoint; Resume
  // continues a series that a checkpointed run had started (no file is rewritten).
  const std::vector<std::pair<double, std::string>>& entries() const { return entries_; }
  void Resume(std::vector<std::pair<double, std::string>> entries) {
    entries_ = std::move(entries);
  }

 private:
  Status WriteDrum(double time, const std::string& name) const;
  Status WriteIndex() const;

  std::string dir_;
  Options options_;
  std::vector<std::pair<double, std::string>> entries_;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_VTK_WRITER_H_
