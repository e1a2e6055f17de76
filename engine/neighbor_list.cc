#include "engine/neighbor_list.h"

#include <algorithm>
#include <cmath>

namespace drum::engine {

void NeighborList::Configure(Vec3 box_lo, Vec3 box_hi, double cutoff) {
  box_lo_ = box_lo;
  cutoff_ = cutoff;
  cell_size_ = cutoff;
  auto cells = [&](double extent) { return std::max(1, static_cast<int>(std::floor(extent / cell_size_))); };
  nx_ = cells(box_hi.x - box_lo.x);
  ny_ = cells(box_hi.y - box_lo.y);
  nz_ = cells(box_hi.z - box_lo.z);
  // Stretch cells to cover the box exactly (each still >= cutoff).
  cell_size_ = std::max({(box_hi.x - box_lo.x) / nx_, (box_hi.y - box_lo.y) / ny_,
                         (box_hi.z - box_lo.z) / nz_, cutoff});
}

int NeighborList::CellCoord(double v, double lo, int n) const {
  double c = std::floor((v - lo) / cell_size_);
  if (!(c >= 0)) return 0;  // also catches NaN
  return c >= n ? n - 1 : static_cast<int>(c);
}

void NeighborList::BinParticles(const std::vector<Vec3>& pos) {
  const int n = static_cast<int>(pos.size());
  const int ncell = nx_ * ny_ * nz_;
  cell_of_.resize(n);
  cell_start_.assign(ncell + 1, 0);
  for (int i = 0; i < n; ++i) {
    int c = (CellCoord(pos[i].z, box_lo_.z, nz_) * ny_ + CellCoord(pos[i].y, box_lo_.y, ny_)) * nx_ +
            CellCoord(pos[i].x, box_lo_.x, nx_);
    cell_of_[i] = c;
    ++cell_start_[c + 1];
  }
  for (int c = 0; c < ncell; ++c) cell_start_[c + 1] += cell_start_[c];
  cell_particles_.resize(n);
  std::vector<int32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
  for (int i = 0; i < n; ++i) cell_particles_[fill[cell_of_[i]]++] = i;
}

std::vector<int32_t> NeighborList::CellOrder(const std::vector<Vec3>& positions) {
  BinParticles(positions);
  return cell_particles_;
}

void NeighborList::Rebuild(const std::vector<Vec3>& pos) {
  BinParticles(pos);
  const int n = static_cast<int>(pos.size());
  const double cut2 = cutoff_ * cutoff_;
  new_row_start_.assign(n + 1, 0);
  new_neighbors_.clear();
  for (int i = 0; i < n; ++i) {
    const int c = cell_of_[i];
    const int cx = c % nx_, cy = (c / nx_) % ny_, cz = c / (nx_ * ny_);
    const size_t row_begin = new_neighbors_.size();
    for (int dz = -1; dz <= 1; ++dz) {
      const int z = cz + dz;
      if (z < 0 || z >= nz_) continue;
      for (int dy = -1; dy <= 1; ++dy) {
        const int y = cy + dy;
        if (y < 0 || y >= ny_) continue;
        for (int dx = -1; dx <= 1; ++dx) {
          const int x = cx + dx;
          if (x < 0 || x >= nx_) continue;
          const int cell = (z * ny_ + y) * nx_ + x;
          for (int k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) {
            const int j = cell_particles_[k];
            if (j <= i) continue;
            if (Norm2(pos[i] - pos[j]) < cut2) new_neighbors_.push_back(j);
          }
        }
      }
    }
    std::sort(new_neighbors_.begin() + row_begin, new_neighbors_.end());
    new_row_start_[i + 1] = static_cast<int32_t>(new_neighbors_.size());
  }

  // Migrate history: merge-walk old and new rows (both sorted by j).
  const size_t m = new_neighbors_.size();
  new_sliding_.assign(m, Vec3{});
  new_rolling_.assign(m, Vec3{});
  new_touching_.assign(m, 0);
  const bool have_old = static_cast<int>(row_start_.size()) == n + 1;
  if (have_old) {
    for (int i = 0; i < n; ++i) {
      int a = row_start_[i], a_end = row_start_[i + 1];
      int b = new_row_start_[i], b_end = new_row_start_[i + 1];
      while (a < a_end && b < b_end) {
        if (neighbors_[a] < new_neighbors_[b]) {
          ++a;
        } else if (neighbors_[a] > new_neighbors_[b]) {
          ++b;
        } else {
          if (touching_[a]) {
            new_sliding_[b] = sliding_spring_[a];
            new_rolling_[b] = rolling_spring_[a];
            new_touching_[b] = 1;
          }
          ++a;
          ++b;
        }
      }
    }
  }
  owner_.resize(m);
  for (int i = 0; i < n; ++i) {
    for (int k = new_row_start_[i]; k < new_row_start_[i + 1]; ++k) owner_[k] = i;
  }
  row_start_.swap(new_row_start_);
  neighbors_.swap(new_neighbors_);
  sliding_spring_.swap(new_sliding_);
  rolling_spring_.swap(new_rolling_);
  touching_.swap(new_touching_);
}

}  // namespace drum::engine
