// NeighborList: a Verlet half list (pairs i < j closer than d + skin) built
// from a uniform cell list, in CSR form, with the per-contact history that
// must survive rebuilds (the Cundall-Strack sliding and rolling springs).
//
// Layout (hoomd's NeighborList, DEM-Engine's history mapping):
//   row_start_[i] .. row_start_[i+1]-1 index neighbors_[k] (= j, sorted
//   ascending), sliding_spring_[k], rolling_spring_[k] and touching_[k].
// Rebuild() merge-walks the old and new row of each i and copies the history
// of every pair present in both, so a contact keeps its springs across
// rebuilds. Not thread-safe; owned by one Simulation.
#ifndef DRUM_ENGINE_NEIGHBOR_LIST_H_
#define DRUM_ENGINE_NEIGHBOR_LIST_H_

#include <cstdint>
#include <vector>

#include "engine/vec3.h"

namespace drum::engine {

class NeighborList {
 public:
  // The box the cell grid covers (particles outside are clamped to its edge
  // cells, which stays correct) and the list cutoff (m, = d + skin).
  void Configure(Vec3 box_lo, Vec3 box_hi, double cutoff);

  // Rebuilds the list for `positions` and migrates the contact history.
  void Rebuild(const std::vector<Vec3>& positions);

  // A permutation of particle indices in cell order (for memory locality).
  std::vector<int32_t> CellOrder(const std::vector<Vec3>& positions);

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
  int CellCoord(double v, double lo, int n) const;

  Vec3 box_lo_;
  double cell_size_ = 0;
  double cutoff_ = 0;
  int nx_ = 1, ny_ = 1, nz_ = 1;
  std::vector<int32_t> cell_of_;        // particle -> cell
  std::vector<int32_t> cell_start_;     // CSR over cells
  std::vector<int32_t> cell_particles_;
  // Scratch for the rebuild (kept to avoid reallocations).
  std::vector<int32_t> new_row_start_, new_neighbors_;
  std::vector<Vec3> new_sliding_, new_rolling_;
  std::vector<uint8_t> new_touching_;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_NEIGHBOR_LIST_H_
