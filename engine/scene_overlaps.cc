#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "engine/scene.h"

namespace drum::engine {

namespace {

// Integer coordinates of a cell of the overlap hash.
struct CellKey {
  int64_t x, y, z;
  bool operator==(const CellKey&) const = default;
};
struct CellKeyHash {
  size_t operator()(const CellKey& k) const {
    // splitmix64 finaliser over a combination of the three coordinates.
    uint64_t h = static_cast<uint64_t>(k.x) * 0x9E3779B97F4A7C15ULL ^
                 static_cast<uint64_t>(k.y) * 0xC2B2AE3D27D4EB4FULL ^
                 static_cast<uint64_t>(k.z) * 0x165667B19E3779F9ULL;
    h ^= h >> 30;
    h *= 0xBF58476D1CE4E5B9ULL;
    h ^= h >> 27;
    h *= 0x94D049BB133111EBULL;
    h ^= h >> 31;
    return static_cast<size_t>(h);
  }
};

}  // namespace

Status CheckExplicitOverlaps(const Scene& s, int64_t* comparisons) {
  // Cells of one diameter: a pair closer than d lies in the same or adjacent
  // cells. Particles are inserted in index order and each new particle k is
  // tested against those already in its 27 cells; until the first overlap all
  // inserted particles are pairwise >= 0.95 d apart, so a cell holds at most a
  // few of them and the work is O(N) expected for any placement, grains in one
  // plane included.
  // Reports the overlapping pair with the smallest k, then the smallest i.
  const auto& ps = s.explicit_particles;
  const double d = s.particle_diameter;
  const double tolerance = kMaxExplicitOverlapFraction * d;
  int64_t tests = 0;
  std::unordered_map<CellKey, int32_t, CellKeyHash> head;  // cell -> last particle inserted
  head.reserve(ps.size());
  std::vector<int32_t> next(ps.size(), -1);  // particle -> previous particle in its cell
  auto coord = [d](double v) {
    // Inside the drum (<= 100 m, d >= 1e-6 m) |v/d| <= ~1e8; clamp anything else
    // (and NaN) so the conversion is defined: clamped cells only cost extra tests.
    const double c = std::floor(v / d);
    if (!(c > -1e15)) return int64_t{-1'000'000'000'000'000};
    if (!(c < 1e15)) return int64_t{1'000'000'000'000'000};
    return static_cast<int64_t>(c);
  };
  auto cell_of = [&coord](const Vec3& p) { return CellKey{coord(p.x), coord(p.y), coord(p.z)}; };
  for (size_t k = 0; k < ps.size(); ++k) {
    const Vec3 pk = ps[k].position;
    const CellKey c = cell_of(pk);
    size_t worst = ps.size();
    double worst_gap = 0;
    for (int64_t dz = -1; dz <= 1; ++dz) {
      for (int64_t dy = -1; dy <= 1; ++dy) {
        for (int64_t dx = -1; dx <= 1; ++dx) {
          auto it = head.find(CellKey{c.x + dx, c.y + dy, c.z + dz});
          if (it == head.end()) continue;
          for (int32_t i = it->second; i >= 0; i = next[i]) {
            ++tests;
            const double gap = Norm(ps[i].position - pk) - d;
            if (gap < -tolerance && static_cast<size_t>(i) < worst) {
              worst = static_cast<size_t>(i);
              worst_gap = gap;
            }
          }
        }
      }
    }
    if (worst < ps.size()) {
      if (comparisons != nullptr) *comparisons = tests;
      return Status::InvalidArgument(
          "particles.explicit[" + std::to_string(worst) + "] and particles.explicit[" +
          std::to_string(k) + "] overlap by " + FormatNumber(-worst_gap) + " m; allowed at most " +
          FormatNumber(tolerance) + " m (5% of particles.diameter) at the start");
    }
    auto [it, inserted] = head.try_emplace(c, static_cast<int32_t>(k));
    if (!inserted) {
      next[k] = it->second;
      it->second = static_cast<int32_t>(k);
    }
  }
  if (comparisons != nullptr) *comparisons = tests;
  return Status::Ok();
}

}  // namespace drum::engine
