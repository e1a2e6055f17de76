// NeighborList: a Verlet half list (pairs i < j closer than d + skin) built
// from a uniform cell list, in CSR form, with the per-contact history that
// must survive rebuilds (the Cundall-Strack sliding and rolling springs).
//
// Layout (hoomd's NeighborList, DEM-Engine's history mapping):
//   row_start_[i] .. row_start_[i+1]-1 index neighbors_[k] (= j, sorted
//   ascending), sliding_spring_[k], rolling_spring_[k] and touching_[k].
// Rebuild() merge-walks the old and new row of each i and copies the history
// of every pair present in both, so a contact keeps its springs across
// rebuilds. A rebuild may share its rows over a StepThreads team (each share
// builds and migrates the rows of a range of particles; the list is the same
// for any team). Not thread-safe; owned by one Simulation.
#ifndef DRUM_ENGINE_NEIGHBOR_LIST_H_
#define DRUM_ENGINE_NEIGHBOR_LIST_H_

#include <cstdint>
#include <vector>

#include "engine/step_threads.h"
#include "engine/vec3.h"

namespace drum::engine {

// The uniform cell grid over a box: cells per axis (each >= 1) and in total.
// Counts are 64-bit; `cells` saturates at INT64_MAX when nx ny nz overflows
// (a 29.43 m drum with 1 mm grains has 4.3e9 cells: more than an int holds).
struct GridShape {
  int64_t nx = 1, ny = 1, nz = 1;
  int64_t cells = 1;
  double cell_size = 0;  // m, >= cutoff
};

class NeighborList {
 public:
  // The grid Configure() would build for this box and cutoff (m), without
  // allocating anything.
  static GridShape Shape(Vec3 box_lo, Vec3 box_hi, double cutoff);
  // Bytes of the per-cell arrays a rebuild allocates for `shape` (the CSR cell
  // starts, one int32 per cell + 1); INT64_MAX when that overflows. Per-particle
  // and per-pair arrays are not included (they are bounded by the particle count).
  static int64_t GridBytes(const GridShape& shape);

  // The box the cell grid covers (particles outside are clamped to its edge
  // cells, which stays correct) and the list cutoff (m, = d + skin). The caller
  // must have checked GridBytes() against what fits (engine/cost_limits.h):
  // Rebuild allocates it.
  void Configure(Vec3 box_lo, Vec3 box_hi, double cutoff);

  // Rebuilds the list for `positions` and migrates the contact history; with
  // a team, the rows are built and migrated share by share (same list).
  void Rebuild(const std::vector<Vec3>& positions, StepThreads* team = nullptr);

  // A permutation of particle indices in cell order (for memory locality).
  std::vector<int32_t> CellOrder(const std::vector<Vec3>& positions);
  // Renumbers the particles of the list and its history: particle p becomes
  // new_index[p]. A pair whose ends swap order (the list keeps i < j) has its
  // sliding spring negated (it is the spring of i relative to j) and its rolling
  // spring kept (w_i - w_j and the normal both flip). Rows are re-sorted, so a
  // Rebuild() afterwards migrates the history as usual.
  void Permute(const std::vector<int32_t>& new_index);

  int64_t pair_count() const { return static_cast<int64_t>(neighbors_.size()); }

  // CSR rows and parallel per-pair history (read-write for the force kernel).
  std::vector<int32_t> row_start_;
  std::vector<int32_t> neighbors_;
  std::vector<int32_t> owner_;        // owner_[k] = i of pair k (for flat loops)
  std::vector<Vec3> sliding_spring_;  // m, Cundall-Strack spring xi
  std::vector<Vec3> rolling_spring_;  // m, rolling spring xi_r
  std::vector<uint8_t> touching_;     // 1 while the pair overlaps (springs live)

 private:
  void BinParticles(const std::vector<Vec3>& positions);
  // Appends the sorted rows of particles [begin, end) to `out` and stores
  // each row's end, counted from the start of `out`, in new_row_start_[i + 1].
  void BuildRows(const std::vector<Vec3>& positions, int begin, int end, std::vector<int32_t>* out);
  int64_t CellCoord(double v, double lo, int64_t n) const;

  Vec3 box_lo_;
  double cell_size_ = 0;
  double cutoff_ = 0;
  int64_t nx_ = 1, ny_ = 1, nz_ = 1;
  std::vector<int64_t> cell_of_;     // particle -> cell (64-bit: cells may exceed 2^31)
  std::vector<int32_t> cell_start_;  // CSR over cells (values are particle indices)
  std::vector<int32_t> cell_particles_;
  // Scratch for the rebuild (kept to avoid reallocations).
  std::vector<int32_t> new_row_start_, new_neighbors_;
  std::vector<Vec3> new_sliding_, new_rolling_;
  std::vector<uint8_t> new_touching_;
  std::vector<std::vector<int32_t>> share_rows_;  // rows of shares 1.. (share 0: new_neighbors_)
  std::vector<int64_t> share_offset_;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_NEIGHBOR_LIST_H_
