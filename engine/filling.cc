#include "engine/filling.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <unordered_map>

#include "engine/run_scene.h"
#include "engine/simulation.h"

namespace drum::engine {

namespace {

constexpr double kInsertionPacking = 0.2;
// Format 1 ("\0DRUMDB1") held no build; format 2 records the build that settled the bed.
constexpr uint64_t kBedMagicV1 = 0x3142444d55524400ULL;  // "\0DRUMDB1"
constexpr uint64_t kBedMagic = 0x3242444d55524400ULL;    // "\0DRUMDB2"
constexpr uint32_t kMaxBuildLength = 256;

// Area of the disk of radius rho below the chord at height h (|h| <= rho).
double SegmentArea(double rho, double h) {
  h = std::clamp(h, -rho, rho);
  return rho * rho * std::acos(-h / rho) + h * std::sqrt(rho * rho - h * h);
}

}  // namespace

StatusOr<std::vector<ParticleState>> RandomFilling(const Scene& s) {
  const int64_t n = s.particle_count;
  const double d = s.particle_diameter, r = s.ParticleRadius();
  const double rho = 0.5 * s.drum_diameter - r;  // centres stay inside this disk
  const double half_x = 0.5 * s.drum_length - r;
  if (rho <= 0 || half_x < 0)
    return Status::InvalidArgument("drum.diameter: too small for one particle");
  // "Up" in the y-z plane (opposite to gravity's projection); none: fill all.
  const double gy = s.gravity.y, gz = s.gravity.z, gn = std::hypot(gy, gz);
  const double uy = gn > 0 ? -gy / gn : 0, uz = gn > 0 ? -gz / gn : 1;
  const double particle_volume = std::numbers::pi * d * d * d / 6.0;
  const double needed_area =
      n * particle_volume / (kInsertionPacking * 2 * std::max(half_x, 1e-300));
  double h_top = rho;
  if (gn > 0) {
    double lo = -rho, hi = rho;
    for (int it = 0; it < 60; ++it) {
      double mid = 0.5 * (lo + hi);
      (SegmentArea(rho, mid) < needed_area ? lo : hi) = mid;
    }
    h_top = hi;
  }
  std::mt19937_64 rng(s.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  // Hash grid with cells of size d: a new sphere can only overlap neighbours.
  auto cell_key = [d](double v) { return static_cast<int64_t>(std::floor(v / d)); };
  auto key3 = [](int64_t a, int64_t b, int64_t c) {
    return (a * 73856093) ^ (b * 19349663) ^ (c * 83492791);
  };
  std::unordered_multimap<int64_t, int32_t> grid;
  grid.reserve(n * 2);
  std::vector<ParticleState> out;
  out.reserve(n);
  int64_t attempts = 0;
  const int64_t attempts_per_widening = 2000 * n + 10000;
  while (static_cast<int64_t>(out.size()) < n) {
    if (++attempts > attempts_per_widening) {
      if (h_top >= rho) {
        return Status::InvalidArgument("particles.count: could only insert " +
                                       std::to_string(out.size()) + " of " + std::to_string(n) +
                                       " particles without overlap");
      }
      h_top = std::min(rho, h_top + d);
      attempts = 0;
    }
    const double y = (2 * unit(rng) - 1) * rho, z = (2 * unit(rng) - 1) * rho;
    const double x = (2 * unit(rng) - 1) * half_x;
    if (y * y + z * z > rho * rho) continue;
    if (y * uy + z * uz > h_top) continue;
    const Vec3 p{x, y, z};
    const int64_t cx = cell_key(x), cy = cell_key(y), cz = cell_key(z);
    bool overlap = false;
    for (int64_t a = cx - 1; a <= cx + 1 && !overlap; ++a)
      for (int64_t b = cy - 1; b <= cy + 1 && !overlap; ++b)
        for (int64_t c = cz - 1; c <= cz + 1 && !overlap; ++c) {
          auto range = grid.equal_range(key3(a, b, c));
          for (auto it = range.first; it != range.second; ++it) {
            if (Norm2(out[it->second].position - p) < d * d) {
              overlap = true;
              break;
            }
          }
        }
    if (overlap) continue;
    grid.emplace(key3(cx, cy, cz), static_cast<int32_t>(out.size()));
    out.push_back({p, Vec3{}, Vec3{}});
  }
  return out;
}

StatusOr<SettleResult> Settle(const Scene& scene, const std::vector<ParticleState>& initial,
                              const RunOptions& options, const RunCallbacks& callbacks) {
  Scene still = scene;
  still.omega = 0;
  still.vibration_amplitude = 0;
  // Beds settle in double whatever numerics.precision says: the bed cache key
  // leaves precision out, so double and mixed runs of one scene share a bed
  // (and a double run never starts from a bed a mixed kernel settled).
  still.precision = Precision::kDouble;
  still.reorder_interval = 0;  // likewise: the bed's bits do not depend on it
  Simulation sim(still);
  sim.SetState(initial);
  sim.SortByCell();
  const double g = Norm(scene.gravity);
  const double threshold = scene.settle_kinetic_per_particle * scene.ParticleMass() * g *
                           scene.particle_diameter * static_cast<double>(initial.size());
  const int64_t check_every = std::max<int64_t>(1, std::llround(0.01 / scene.dt));
  const int64_t min_steps = std::llround(0.05 / scene.dt);
  const int64_t max_steps = std::llround(scene.settle_max_time / scene.dt);
  SettleResult result;
  auto start = std::chrono::steady_clock::now();
  auto last_progress = start;
  if (g > 0) {
    for (int64_t step = 1; step <= max_steps; ++step) {
      Status st = sim.Step();
      if (!st.ok()) return Status::Diverged("while settling: " + st.message());
      if (callbacks.cancel && callbacks.cancel->load(std::memory_order_relaxed)) {
        return Status::Cancelled("cancelled while settling");
      }
      if (step % check_every == 0) {
        Energies e = sim.ComputeEnergies();
        result.final_kinetic = e.kinetic_translational + e.kinetic_rotational;
        if (!std::isfinite(result.final_kinetic)) {
          return Status::Diverged("while settling: non-finite kinetic energy at t = " +
                                  std::to_string(sim.time()) + " s");
        }
        if (step >= min_steps && result.final_kinetic < threshold) {
          result.at_rest = true;
          break;
        }
        auto now = std::chrono::steady_clock::now();
        if (callbacks.on_progress && std::chrono::duration<double>(now - last_progress).count() >=
                                         options.progress_interval) {
          last_progress = now;
          Progress p;
          p.phase = "settling";
          p.sim_time = sim.time();
          p.end_time = scene.settle_max_time;
          p.step = step;
          double el = std::chrono::duration<double>(now - start).count();
          p.steps_per_second = step / std::max(el, 1e-9);
          // An upper bound: settling to its limit, then the whole rotating phase
          // (settling usually ends earlier, once the bed is at rest).
          const int64_t rotating_steps = std::llround(scene.RunDuration() / scene.dt);
          p.eta_seconds = (max_steps - step + rotating_steps) / std::max(p.steps_per_second, 1e-9);
          callbacks.on_progress(p);
        }
      }
    }
  } else {
    result.at_rest = true;
  }
  result.steps = sim.step_count();
  result.simulated_seconds = sim.time();
  result.wall_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // The settled bed is stored in cell order and exactly at rest (the residual
  // velocities are below the settling threshold): a run starts from exactly
  // what the cache holds, whichever path produced it.
  std::vector<ParticleState> state = sim.State();
  for (ParticleState& p : state) p.velocity = p.angular_velocity = Vec3{};
  Simulation sorter(still);
  sorter.SetState(state);
  sorter.SortByCell();
  result.bed = sorter.State();
  return result;
}

void RotateBedAboutAxis(double angle_rad, std::vector<ParticleState>* bed) {
  const double c = std::cos(angle_rad), sn = std::sin(angle_rad);
  auto turn = [c, sn](Vec3* v) {
    const double y = v->y, z = v->z;
    v->y = c * y - sn * z;
    v->z = sn * y + c * z;
  };
  for (ParticleState& p : *bed) {
    turn(&p.position);
    turn(&p.velocity);
    turn(&p.angular_velocity);
  }
}

std::string BedCacheKey(const Scene& s) {
  nlohmann::json full = SceneToJson(s);
  nlohmann::json key;
  key["particles"] = full["particles"];
  key["drum_diameter"] = s.drum_diameter;
  key["drum_length"] = s.drum_length;
  key["contact"] = full["contact"];
  // Keys added after the cache format: present only when not at their default,
  // so the beds cached for default scenes keep their key.
  if (s.wall_sliding_spring == WallSlidingSpring::kProjected)
    key["contact"].erase("wall_sliding_spring");
  key["gravity"] = full["gravity"];
  key["dt"] = s.dt;
  key["filling"] = full["filling"];
  key["filling"].erase("reuse");
  key["filling"].erase("pre_rotation_deg");  // applied after the bed is settled
  key["skin"] = s.skin_fraction;
  key["format"] = 1;
  return HashHex(key.dump());
}

Status SaveBed(const std::string& path, const std::vector<ParticleState>& bed,
               const std::string& build) {
  std::error_code ec;
  std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path(), ec);
  const std::string tmp =
      path + ".tmp" + std::to_string(std::chrono::steady_clock::now().time_since_epoch().count());
  {
    std::ofstream out(tmp, std::ios::binary);
    if (!out) return Status::Unavailable("cannot write bed cache file " + tmp);
    const uint64_t n = bed.size();
    out.write(reinterpret_cast<const char*>(&kBedMagic), sizeof kBedMagic);
    out.write(reinterpret_cast<const char*>(&n), sizeof n);
    const uint32_t build_length =
        static_cast<uint32_t>(std::min<size_t>(build.size(), kMaxBuildLength));
    out.write(reinterpret_cast<const char*>(&build_length), sizeof build_length);
    out.write(build.data(), build_length);
    out.write(reinterpret_cast<const char*>(bed.data()),
              static_cast<std::streamsize>(n * sizeof(ParticleState)));
    if (!out) return Status::Unavailable("short write to bed cache file " + tmp);
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec)
    return Status::Unavailable("cannot rename bed cache file to " + path + ": " + ec.message());
  return Status::Ok();
}

StatusOr<std::vector<ParticleState>> LoadBed(const std::string& path, int64_t expected_count,
                                             const std::string& build) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("no bed cache file " + path);
  uint64_t magic = 0, n = 0;
  in.read(reinterpret_cast<char*>(&magic), sizeof magic);
  if (in && magic == kBedMagicV1) {
    return Status::FailedPrecondition("bed cache file " + path +
                                      " records no build (format 1), not this build " + build);
  }
  in.read(reinterpret_cast<char*>(&n), sizeof n);
  uint32_t build_length = 0;
  in.read(reinterpret_cast<char*>(&build_length), sizeof build_length);
  if (!in || magic != kBedMagic || static_cast<int64_t>(n) != expected_count ||
      build_length > kMaxBuildLength) {
    return Status::DataLoss("bed cache file " + path + " is not a bed of " +
                            std::to_string(expected_count) + " particles");
  }
  std::string settled_by(build_length, '\0');
  in.read(settled_by.data(), build_length);
  if (!in) return Status::DataLoss("bed cache file " + path + " is truncated");
  if (settled_by != build.substr(0, kMaxBuildLength)) {
    return Status::FailedPrecondition("bed cache file " + path + " was settled by build " +
                                      settled_by + ", not this build " + build);
  }
  std::vector<ParticleState> bed(n);
  in.read(reinterpret_cast<char*>(bed.data()),
          static_cast<std::streamsize>(n * sizeof(ParticleState)));
  if (!in) return Status::DataLoss("bed cache file " + path + " is truncated");
  return bed;
}

}  // namespace drum::engine
