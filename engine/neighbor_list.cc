#include "engine/neighbor_list.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace drum::engine {

namespace {

constexpr int64_t kInt64Max = std::numeric_limits<int64_t>::max();

// a * b, or INT64_MAX when it overflows (a, b >= 0).
int64_t SaturatingMul(int64_t a, int64_t b) {
  int64_t out = 0;
  if (__builtin_mul_overflow(a, b, &out)) return kInt64Max;
  return out;
}

}  // namespace

GridShape NeighborList::Shape(Vec3 box_lo, Vec3 box_hi, double cutoff) {
  GridShape g;
  // Cells per axis, clamped to [1, 2^62] (also for NaN and infinite extents).
  auto cells = [&](double extent) -> int64_t {
    const double n = std::floor(extent / cutoff);
    if (!(n >= 1)) return 1;
    if (!(n < 4.6e18)) return int64_t{1} << 62;
    return static_cast<int64_t>(n);
  };
  g.nx = cells(box_hi.x - box_lo.x);
  g.ny = cells(box_hi.y - box_lo.y);
  g.nz = cells(box_hi.z - box_lo.z);
  g.cells = SaturatingMul(SaturatingMul(g.nx, g.ny), g.nz);
  // Stretch cells to cover the box exactly (each still >= cutoff).
  g.cell_size = std::max({(box_hi.x - box_lo.x) / static_cast<double>(g.nx),
                          (box_hi.y - box_lo.y) / static_cast<double>(g.ny),
                          (box_hi.z - box_lo.z) / static_cast<double>(g.nz), cutoff});
  return g;
}

int64_t NeighborList::GridBytes(const GridShape& shape) {
  if (shape.cells == kInt64Max) return kInt64Max;
  return SaturatingMul(shape.cells + 1, static_cast<int64_t>(sizeof(int32_t)));
}

void NeighborList::Configure(Vec3 box_lo, Vec3 box_hi, double cutoff) {
  box_lo_ = box_lo;
  cutoff_ = cutoff;
  const GridShape g = Shape(box_lo, box_hi, cutoff);
  nx_ = g.nx;
  ny_ = g.ny;
  nz_ = g.nz;
  cell_size_ = g.cell_size;
}

int64_t NeighborList::CellCoord(double v, double lo, int64_t n) const {
  double c = std::floor((v - lo) / cell_size_);
  if (!(c >= 0)) return 0;  // also catches NaN
  return c >= static_cast<double>(n) ? n - 1 : static_cast<int64_t>(c);
}

void NeighborList::BinParticles(const std::vector<Vec3>& pos) {
  const int n = static_cast<int>(pos.size());
  const int64_t ncell = nx_ * ny_ * nz_;  // fits: Configure's caller checked GridBytes
  cell_of_.resize(n);
  // Counting sort without a second per-cell array: count into cell_start_[c],
  // prefix-sum to the end of each cell, then place particles from the back, which
  // leaves cell_start_[c] at the start of cell c and each cell in ascending order.
  cell_start_.assign(static_cast<size_t>(ncell) + 1, 0);
  for (int i = 0; i < n; ++i) {
    const int64_t c =
        (CellCoord(pos[i].z, box_lo_.z, nz_) * ny_ + CellCoord(pos[i].y, box_lo_.y, ny_)) * nx_ +
        CellCoord(pos[i].x, box_lo_.x, nx_);
    cell_of_[i] = c;
    ++cell_start_[c];
  }
  for (int64_t c = 1; c < ncell; ++c) cell_start_[c] += cell_start_[c - 1];
  cell_start_[ncell] = n;
  cell_particles_.resize(n);
  for (int i = n - 1; i >= 0; --i) cell_particles_[--cell_start_[cell_of_[i]]] = i;
}

std::vector<int32_t> NeighborList::CellOrder(const std::vector<Vec3>& positions) {
  BinParticles(positions);
  return cell_particles_;
}

void NeighborList::Permute(const std::vector<int32_t>& new_index) {
  const size_t m = neighbors_.size();
  const int n = static_cast<int>(new_index.size());
  if (static_cast<int>(row_start_.size()) != n + 1) return;  // no list yet
  struct Pair {
    int32_t i, j;
    Vec3 sliding, rolling;
    uint8_t touching;
  };
  std::vector<Pair> pairs(m);
  for (size_t k = 0; k < m; ++k) {
    int32_t a = new_index[owner_[k]], b = new_index[neighbors_[k]];
    Vec3 sliding = sliding_spring_[k];
    if (a > b) {
      std::swap(a, b);
      sliding = -sliding;
    }
    pairs[k] = {a, b, sliding, rolling_spring_[k], touching_[k]};
  }
  std::sort(pairs.begin(), pairs.end(),
            [](const Pair& x, const Pair& y) { return x.i != y.i ? x.i < y.i : x.j < y.j; });
  row_start_.assign(n + 1, 0);
  for (size_t k = 0; k < m; ++k) {
    owner_[k] = pairs[k].i;
    neighbors_[k] = pairs[k].j;
    sliding_spring_[k] = pairs[k].sliding;
    rolling_spring_[k] = pairs[k].rolling;
    touching_[k] = pairs[k].touching;
    ++row_start_[pairs[k].i + 1];
  }
  for (int i = 0; i < n; ++i) row_start_[i + 1] += row_start_[i];
}

void NeighborList::BuildRows(const std::vector<Vec3>& pos, int begin, int end,
                             std::vector<int32_t>* out) {
  const double cut2 = cutoff_ * cutoff_;
  std::vector<int32_t>& row = *out;
  for (int i = begin; i < end; ++i) {
    const int64_t c = cell_of_[i];
    const int64_t cx = c % nx_, cy = (c / nx_) % ny_, cz = c / (nx_ * ny_);
    const size_t row_begin = row.size();
    for (int dz = -1; dz <= 1; ++dz) {
      const int64_t z = cz + dz;
      if (z < 0 || z >= nz_) continue;
      for (int dy = -1; dy <= 1; ++dy) {
        const int64_t y = cy + dy;
        if (y < 0 || y >= ny_) continue;
        for (int dx = -1; dx <= 1; ++dx) {
          const int64_t x = cx + dx;
          if (x < 0 || x >= nx_) continue;
          const int64_t cell = (z * ny_ + y) * nx_ + x;
          for (int k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) {
            const int j = cell_particles_[k];
            if (j <= i) continue;
            if (Norm2(pos[i] - pos[j]) < cut2) row.push_back(j);
          }
        }
      }
    }
    std::sort(row.begin() + row_begin, row.end());
    new_row_start_[i + 1] = static_cast<int32_t>(row.size());
  }
}

void NeighborList::Rebuild(const std::vector<Vec3>& pos, StepThreads* team) {
  StepThreads solo(1);
  StepThreads& t = team != nullptr ? *team : solo;
  const int shares = t.size();
  BinParticles(pos);
  const int n = static_cast<int>(pos.size());
  new_row_start_.resize(n + 1);
  new_row_start_[0] = 0;
  new_neighbors_.clear();
  share_rows_.resize(shares);
  // Rows, share by share: share 0 into new_neighbors_, the others into their
  // own arrays, each row end counted from its share's start.
  t.For(n, [&](int64_t begin, int64_t end, int share) {
    std::vector<int32_t>* out = share == 0 ? &new_neighbors_ : &share_rows_[share];
    out->clear();
    BuildRows(pos, static_cast<int>(begin), static_cast<int>(end), out);
  });
  share_offset_.assign(shares + 1, 0);
  share_offset_[1] = static_cast<int64_t>(new_neighbors_.size());
  for (int share = 1; share < shares; ++share)
    share_offset_[share + 1] =
        share_offset_[share] + static_cast<int64_t>(share_rows_[share].size());
  const size_t m = static_cast<size_t>(share_offset_[shares]);
  new_neighbors_.resize(m);
  new_sliding_.resize(m);
  new_rolling_.resize(m);
  new_touching_.resize(m);
  owner_.resize(m);
  const bool have_old = static_cast<int>(row_start_.size()) == n + 1;
  // Per share: its rows moved to their place, then the history migrated by a
  // merge-walk of each old and new row (both sorted by j).
  t.For(n, [&](int64_t begin, int64_t end, int share) {
    const int32_t offset = static_cast<int32_t>(share_offset_[share]);
    if (share > 0) {
      std::copy(share_rows_[share].begin(), share_rows_[share].end(),
                new_neighbors_.begin() + offset);
      for (int64_t i = begin; i < end; ++i) new_row_start_[i + 1] += offset;
    }
    const int32_t k0 = offset, k1 = static_cast<int32_t>(share_offset_[share + 1]);
    std::fill(new_sliding_.begin() + k0, new_sliding_.begin() + k1, Vec3{});
    std::fill(new_rolling_.begin() + k0, new_rolling_.begin() + k1, Vec3{});
    std::fill(new_touching_.begin() + k0, new_touching_.begin() + k1, uint8_t{0});
    for (int64_t i = begin; i < end; ++i) {
      const int32_t b0 = i == begin ? offset : new_row_start_[i];
      for (int32_t k = b0; k < new_row_start_[i + 1]; ++k) owner_[k] = static_cast<int32_t>(i);
      if (!have_old) continue;
      int a = row_start_[i], a_end = row_start_[i + 1];
      int b = b0, b_end = new_row_start_[i + 1];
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
  });
  row_start_.swap(new_row_start_);
  neighbors_.swap(new_neighbors_);
  sliding_spring_.swap(new_sliding_);
  rolling_spring_.swap(new_rolling_);
  touching_.swap(new_touching_);
}

}  // namespace drum::engine
