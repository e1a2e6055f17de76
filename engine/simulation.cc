// Over 600 lines: the fixed step pipeline (neighbour rebuild, pair and wall
// forces, integration, the timed stages) and its kernels stay in one
// translation unit so the compiler can inline the kernels into the stage loops;
// the kernels are templates on the scene's switches (terms a scene turns off are
// compiled out), which a split across files would have to instantiate by hand.
#include "engine/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numbers>
#include <numeric>
#include <string>
#include <type_traits>

#include "engine/checkpoint.h"
#include "engine/contact_law.h"
#include "engine/step_threads.h"

namespace drum::engine {

namespace {

// Particle loops (kicks, drift, the rebuild's checks) shorter than this run on
// one thread: below it the fork-join of StepThreads costs more than the loop.
constexpr int64_t kParallelParticlesMin = 2048;
// Contacts per call of the vectorised contact law (a multiple of the vector
// width; 256 x 8 bytes = 2 KiB per array, so every block starts equally aligned).
constexpr int64_t kLawBlock = 256;
// Contacts per gather-law-scatter chunk on one thread: 512 x 28 scratch
// arrays x 8 bytes = 115 KB, inside L2.
constexpr int64_t kPairChunk = 512;
// The wall law's block (a multiple of every vector width) and the padding
// rows before the remainder's contacts (so that their loop is never short).
constexpr int64_t kWallBlock = 16;
constexpr int64_t kTailLead = 3 * kWallBlock;

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

std::string FormatVec(Vec3 v) {
  char buf[96];
  std::snprintf(buf, sizeof buf, "(%.6g, %.6g, %.6g)", v.x, v.y, v.z);
  return buf;
}

// The box the neighbour grid covers and its cutoff (m): the drum's bounding box
// with a particle and a skin of margin. Shared by ConfigureGrid and NeighborGridBytes.
struct GridBox {
  Vec3 lo, hi;
  double cutoff;
};
GridBox GridBoxFor(const DrumWalls& walls, double radius, double skin) {
  const double margin = walls.radius + 2 * radius + skin;
  const double half_x = walls.half_length + walls.amplitude + 2 * radius + skin;
  return {{-half_x, -margin, -margin}, {half_x, margin, margin}, 2 * radius + skin};
}

}  // namespace

int64_t NeighborGridBytes(const Scene& scene) {
  const GridBox box = GridBoxFor(DrumWalls::FromScene(scene), scene.ParticleRadius(),
                                 scene.skin_fraction * scene.particle_diameter);
  return NeighborList::GridBytes(NeighborList::Shape(box.lo, box.hi, box.cutoff));
}

Simulation::Simulation(const Scene& scene)
    : dt_(scene.dt),
      radius_(scene.ParticleRadius()),
      mass_(scene.ParticleMass()),
      inv_mass_(1.0 / scene.ParticleMass()),
      inv_inertia_(1.0 / scene.ParticleInertia()),
      skin_(scene.skin_fraction * scene.particle_diameter),
      gravity_(scene.gravity),
      params_(DeriveContactParams(scene)),
      walls_(DrumWalls::FromScene(scene)),
      threads_(std::make_unique<StepThreads>(1)),
      reorder_interval_(std::llround(scene.reorder_interval)) {
  ConfigureGrid();
  SelectKernels(scene);
  wall_offset_ = walls_.AxialOffset(0);
  wall_shares_.resize(1);
  ResizeShares(1);
}

Simulation::~Simulation() = default;

void Simulation::SetThreads(int threads) {
  if (threads != threads_->size()) {
    profile_ = profile();  // the old team's counters, kept
    threads_ = std::make_unique<StepThreads>(threads);
    team_base_ = StepProfile();
    governor_ = TeamGovernor();
  }
  wall_shares_.resize(threads_->size());
  ResizeShares(threads_->size());
}

void Simulation::ResizeShares(int shares) {
  scratch_.resize(shares);
  scratch_f_.resize(shares);
  pair_shares_.resize(shares);
}

StepProfile Simulation::profile() const {
  StepProfile p = profile_;
  p.team_loops += threads_->loops() - team_base_.team_loops;
  p.team_taken_over += threads_->shares_taken_over() - team_base_.team_taken_over;
  p.team_stalls += threads_->stalls() - team_base_.team_stalls;
  p.team_solo_loops += threads_->solo_loops() - team_base_.team_solo_loops;
  p.team_alone_loops += threads_->alone_loops() - team_base_.team_alone_loops;
  return p;
}

void Simulation::ResetProfile() {
  profile_ = StepProfile();
  team_base_.team_loops = threads_->loops();
  team_base_.team_taken_over = threads_->shares_taken_over();
  team_base_.team_stalls = threads_->stalls();
  team_base_.team_solo_loops = threads_->solo_loops();
  team_base_.team_alone_loops = threads_->alone_loops();
}

int Simulation::threads() const { return threads_->size(); }

void Simulation::ConfigureGrid() {
  const GridBox box = GridBoxFor(walls_, radius_, skin_);
  neighbors_.Configure(box.lo, box.hi, box.cutoff);
}

void Simulation::SelectKernels(const Scene& s) {
  // Terms that are off cost nothing: each combination is its own instantiation.
  const bool slide_p = s.sliding_friction_particle > 0, roll_p = s.rolling_friction_particle > 0;
  const bool slide_w = s.sliding_friction_wall > 0, roll_w = s.rolling_friction_wall > 0;
  const bool clip = s.clip_normal_force;
#define DRUM_PICK(kernel, member, slide, roll, ...)                                 \
  if (clip) {                                                                       \
    if (slide && roll)                                                              \
      member = &Simulation::kernel<true, true, true __VA_OPT__(, ) __VA_ARGS__>;    \
    else if (slide)                                                                 \
      member = &Simulation::kernel<true, false, true __VA_OPT__(, ) __VA_ARGS__>;   \
    else if (roll)                                                                  \
      member = &Simulation::kernel<false, true, true __VA_OPT__(, ) __VA_ARGS__>;   \
    else                                                                            \
      member = &Simulation::kernel<false, false, true __VA_OPT__(, ) __VA_ARGS__>;  \
  } else {                                                                          \
    if (slide && roll)                                                              \
      member = &Simulation::kernel<true, true, false __VA_OPT__(, ) __VA_ARGS__>;   \
    else if (slide)                                                                 \
      member = &Simulation::kernel<true, false, false __VA_OPT__(, ) __VA_ARGS__>;  \
    else if (roll)                                                                  \
      member = &Simulation::kernel<false, true, false __VA_OPT__(, ) __VA_ARGS__>;  \
    else                                                                            \
      member = &Simulation::kernel<false, false, false __VA_OPT__(, ) __VA_ARGS__>; \
  }
  if (s.precision == Precision::kMixed) {
    DRUM_PICK(PairForces, pair_kernel_, slide_p, roll_p, true)
  } else {
    DRUM_PICK(PairForces, pair_kernel_, slide_p, roll_p, false)
  }
  if (s.wall_sliding_spring == WallSlidingSpring::kProjected) {
    DRUM_PICK(WallForces, wall_kernel_, slide_w, roll_w, true)
  } else {
    DRUM_PICK(WallForces, wall_kernel_, slide_w, roll_w, false)
  }
#undef DRUM_PICK
}

void Simulation::SetState(const std::vector<ParticleState>& state) {
  const size_t n = state.size();
  pos_.resize(n);
  vel_.resize(n);
  omega_.resize(n);
  for (size_t i = 0; i < n; ++i) {
    pos_[i] = state[i].position;
    vel_[i] = state[i].velocity;
    omega_[i] = state[i].angular_velocity;
  }
  force_.assign(n, Vec3{});
  torque_.assign(n, Vec3{});
  pos_at_build_ = pos_;
  id_.resize(n);
  for (size_t i = 0; i < n; ++i) id_[i] = static_cast<int32_t>(i);
  last_reorder_step_ = step_count_ - reorder_interval_;  // the first rebuild reorders
  wall_sliding_.assign(n * kWallCount, Vec3{});
  wall_rolling_.assign(n * kWallCount, Vec3{});
  wall_touching_.assign(n * kWallCount, 0);
  neighbors_ = NeighborList();
  ConfigureGrid();
  needs_build_ = true;
}

std::vector<ParticleState> Simulation::State() const {
  std::vector<ParticleState> out(pos_.size());
  for (size_t i = 0; i < pos_.size(); ++i) out[id_[i]] = {pos_[i], vel_[i], omega_[i]};
  return out;
}

void Simulation::Reorder() {
  const std::vector<int32_t> order = neighbors_.CellOrder(pos_);  // slot k <- old order[k]
  const size_t n = order.size();
  std::vector<int32_t> new_index(n);
  for (size_t k = 0; k < n; ++k) new_index[order[k]] = static_cast<int32_t>(k);
  auto permute = [&](auto& v, size_t per) {
    auto copy = v;
    for (size_t k = 0; k < n; ++k) {
      for (size_t w = 0; w < per; ++w) v[k * per + w] = copy[order[k] * per + w];
    }
  };
  for (std::vector<Vec3>* v : {&pos_, &vel_, &omega_, &force_, &torque_, &pos_at_build_})
    permute(*v, 1);
  permute(id_, 1);
  permute(wall_sliding_, kWallCount);
  permute(wall_rolling_, kWallCount);
  permute(wall_touching_, kWallCount);
  neighbors_.Permute(new_index);
  last_reorder_step_ = step_count_;
  ++reorders_;
}

void Simulation::SortByCell() {
  std::vector<int32_t> order = neighbors_.CellOrder(pos_);
  std::vector<ParticleState> state = State(), sorted(state.size());
  for (size_t k = 0; k < order.size(); ++k) sorted[k] = state[order[k]];
  SetState(sorted);
}

std::string Simulation::SaveState() const {
  ByteWriter w;
  w.Put<uint64_t>(pos_.size());
  for (const std::vector<Vec3>* v : {&pos_, &vel_, &omega_, &force_, &torque_, &pos_at_build_})
    w.PutVector(*v);
  w.PutVector(neighbors_.row_start_);
  w.PutVector(neighbors_.neighbors_);
  w.PutVector(neighbors_.owner_);
  w.PutVector(neighbors_.sliding_spring_);
  w.PutVector(neighbors_.rolling_spring_);
  w.PutVector(neighbors_.touching_);
  for (const auto& candidates : wall_candidates_) w.PutVector(candidates);
  w.PutVector(wall_sliding_);
  w.PutVector(wall_rolling_);
  w.PutVector(wall_touching_);
  w.Put(time_);
  w.Put(wall_velocity_);
  w.Put(wall_offset_);
  w.Put(step_count_);
  w.Put<uint8_t>(needs_build_ ? 1 : 0);
  w.PutVector(id_);
  w.Put(last_reorder_step_);
  return w.bytes();
}

namespace {

// Every index in [0, n).
bool IndicesBelow(const std::vector<int32_t>& indices, uint64_t n) {
  for (int32_t i : indices) {
    if (i < 0 || static_cast<uint64_t>(i) >= n) return false;
  }
  return true;
}

// `id` is a permutation of 0 .. n-1.
bool IsPermutation(const std::vector<int32_t>& id, uint64_t n) {
  if (id.size() != n) return false;
  std::vector<uint8_t> seen(n, 0);
  for (int32_t i : id) {
    if (i < 0 || static_cast<uint64_t>(i) >= n || seen[i]) return false;
    seen[i] = 1;
  }
  return true;
}

}  // namespace

Status Simulation::LoadState(const std::string& bytes, int64_t particle_count) {
  ByteReader r(bytes);
  uint64_t n = 0;
  if (!r.Get(&n) || static_cast<int64_t>(n) != particle_count) {
    return Status::DataLoss("checkpoint holds " + std::to_string(n) + " particles, the scene has " +
                            std::to_string(particle_count));
  }
  const uint64_t max_pairs = n * 64 + 64;
  std::vector<Vec3> pos, vel, omega, force, torque, at_build;
  for (std::vector<Vec3>* v : {&pos, &vel, &omega, &force, &torque, &at_build}) r.GetVector(v, n);
  NeighborList list = neighbors_;
  r.GetVector(&list.row_start_, n + 1);
  r.GetVector(&list.neighbors_, max_pairs);
  r.GetVector(&list.owner_, max_pairs);
  r.GetVector(&list.sliding_spring_, max_pairs);
  r.GetVector(&list.rolling_spring_, max_pairs);
  r.GetVector(&list.touching_, max_pairs);
  std::vector<int32_t> candidates[kWallCount];
  for (auto& c : candidates) r.GetVector(&c, n);
  std::vector<Vec3> wall_sliding, wall_rolling;
  std::vector<uint8_t> wall_touching;
  r.GetVector(&wall_sliding, n * kWallCount);
  r.GetVector(&wall_rolling, n * kWallCount);
  r.GetVector(&wall_touching, n * kWallCount);
  double time = 0, wall_velocity = 0, wall_offset = 0;
  int64_t step_count = 0;
  uint8_t needs_build = 0;
  r.Get(&time);
  r.Get(&wall_velocity);
  r.Get(&wall_offset);
  r.Get(&step_count);
  r.Get(&needs_build);
  std::vector<int32_t> id;
  int64_t last_reorder_step = 0;
  r.GetVector(&id, n);
  r.Get(&last_reorder_step);
  const size_t pairs = list.neighbors_.size();
  bool consistent = r.ok() && r.at_end();
  for (const std::vector<Vec3>* v : {&pos, &vel, &omega, &force, &torque, &at_build})
    consistent &= v->size() == n;
  consistent &= list.row_start_.empty()
                    ? pairs == 0
                    : list.row_start_.size() == n + 1 && list.row_start_.front() == 0 &&
                          static_cast<size_t>(list.row_start_.back()) == pairs;
  consistent &= list.owner_.size() == pairs && list.sliding_spring_.size() == pairs &&
                list.rolling_spring_.size() == pairs && list.touching_.size() == pairs;
  consistent &= wall_sliding.size() == n * kWallCount && wall_rolling.size() == n * kWallCount &&
                wall_touching.size() == n * kWallCount;
  consistent &= IndicesBelow(list.neighbors_, n);
  for (const auto& c : candidates) consistent &= IndicesBelow(c, n);
  consistent &= IsPermutation(id, n);
  if (!consistent) return Status::DataLoss("checkpoint simulation state is malformed");
  pos_ = std::move(pos);
  vel_ = std::move(vel);
  omega_ = std::move(omega);
  force_ = std::move(force);
  torque_ = std::move(torque);
  pos_at_build_ = std::move(at_build);
  neighbors_ = std::move(list);
  for (int w = 0; w < kWallCount; ++w) wall_candidates_[w] = std::move(candidates[w]);
  wall_sliding_ = std::move(wall_sliding);
  wall_rolling_ = std::move(wall_rolling);
  wall_touching_ = std::move(wall_touching);
  time_ = time;
  wall_velocity_ = wall_velocity;
  wall_offset_ = wall_offset;
  step_count_ = step_count;
  needs_build_ = needs_build != 0;
  id_ = std::move(id);
  last_reorder_step_ = last_reorder_step;
  return Status::Ok();
}

template <typename Body>
void Simulation::ForParticleShares(int64_t n, const Body& body) {
  StepThreads& team = *threads_;
  const int shares = team.size();
  if (shares == 1 || n < kParallelParticlesMin ||
      scatter_first_.size() != static_cast<size_t>(shares) + 1 || scatter_first_.back() != n) {
    team.For(n, body, kParallelParticlesMin);
    return;
  }
  team.For(shares, [&](int64_t, int64_t, int share) {
    body(int64_t{scatter_first_[share]}, int64_t{scatter_first_[share + 1]}, share);
  });
}

Status Simulation::Rebuild() {
  StepThreads& team = *threads_;
  const int shares = team.size();
  const int64_t n = static_cast<int64_t>(pos_.size());
  // The state check, shared: each share finds its first bad particle, the
  // first of all is the one one thread reports.
  first_bad_.assign(shares, n);
  auto bad = [&](int64_t i) {
    const Vec3 p = pos_[i], v = vel_[i];
    return !std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) ||
           !std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z) ||
           walls_.Escaped(p, time_);
  };
  ForParticleShares(n, [&](int64_t begin, int64_t end, int share) {
    for (int64_t i = begin; i < end; ++i) {
      if (bad(i)) {
        first_bad_[share] = i;
        return;
      }
    }
  });
  const int64_t first = *std::min_element(first_bad_.begin(), first_bad_.end());
  if (first < n) {
    const Vec3 p = pos_[first], v = vel_[first];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z) || !std::isfinite(v.x) ||
        !std::isfinite(v.y) || !std::isfinite(v.z)) {
      return Status::Diverged("particle " + std::to_string(id_[first]) +
                              " has a non-finite state at t = " + std::to_string(time_) +
                              " s (position " + FormatVec(p) + ")");
    }
    return Status::Diverged("particle " + std::to_string(id_[first]) + " escaped the drum at t = " +
                            std::to_string(time_) + " s (position " + FormatVec(p) + " m)");
  }
  if (reorder_interval_ > 0 && step_count_ - last_reorder_step_ >= reorder_interval_) Reorder();
  neighbors_.Rebuild(pos_, &team);
  // Wall candidates per share (each list in particle order), then joined in
  // share order: the lists one thread builds.
  share_candidates_.resize(static_cast<size_t>(shares) * kWallCount);
  ForParticleShares(n, [&](int64_t begin, int64_t end, int share) {
    std::vector<int32_t>* lists = &share_candidates_[static_cast<size_t>(share) * kWallCount];
    for (int w = 0; w < kWallCount; ++w) lists[w].clear();
    walls_.AppendCandidates(pos_, begin, end, radius_, skin_, time_, lists);
    std::copy(pos_.begin() + begin, pos_.begin() + end, pos_at_build_.begin() + begin);
  });
  for (int w = 0; w < kWallCount; ++w) {
    wall_candidates_[w].clear();
    for (int share = 0; share < shares; ++share) {
      const auto& part = share_candidates_[static_cast<size_t>(share) * kWallCount + w];
      wall_candidates_[w].insert(wall_candidates_[w].end(), part.begin(), part.end());
    }
  }
  needs_build_ = false;
  ++profile_.rebuilds;
  return Status::Ok();
}

// Two passes (faster than one: docs/performance.md section 6): a branch-light sweep of
// the Verlet list collects the pairs in contact and clears the history of pairs that just
// separated; the force pass then runs only over contacts: gather (scalar), contact law over SoA
// scratch (vectorised), scatter (scalar).
// Pass 2a on contacts [begin, end): their inputs gathered into the SoA scratch.
template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::GatherPairs(int64_t begin, int64_t end, int64_t base, int share) {
  using T = std::conditional_t<kMixed, float, double>;
  auto& o = PairScratch<kMixed>(share);
  const int32_t* owner = neighbors_.owner_.data();
  const int32_t* nbr = neighbors_.neighbors_.data();
  const Vec3* spring_t = neighbors_.sliding_spring_.data();
  const Vec3* spring_r = neighbors_.rolling_spring_.data();
  const Vec3* pos = pos_.data();
  const int32_t* contact = contacts_.data();
  const Vec3* vel = vel_.data();
  const double d2 = 4 * radius_ * radius_;
  const size_t row0 = static_cast<size_t>(begin - base);  // scratch row of contact `begin`
  contact += begin;
  end -= begin;
  T* __restrict dxs = o.dx.data() + row0;
  T* __restrict dys = o.dy.data() + row0;
  T* __restrict dzs = o.dz.data() + row0;
  T* __restrict gap = o.delta.data() + row0;
  const Vec3* omega = omega_.data();
  T* __restrict dvx = o.dvx.data() + row0;
  T* __restrict dvy = o.dvy.data() + row0;
  T* __restrict dvz = o.dvz.data() + row0;
  T* __restrict wix = o.wix.data() + row0;
  T* __restrict wiy = o.wiy.data() + row0;
  T* __restrict wiz = o.wiz.data() + row0;
  T* __restrict wjx = o.wjx.data() + row0;
  T* __restrict wjy = o.wjy.data() + row0;
  T* __restrict wjz = o.wjz.data() + row0;
  T* __restrict stx = o.stx.data() + row0;
  T* __restrict sty = o.sty.data() + row0;
  T* __restrict stz = o.stz.data() + row0;
  T* __restrict srx = o.srx.data() + row0;
  T* __restrict sry = o.sry.data() + row0;
  T* __restrict srz = o.srz.data() + row0;
  for (int64_t q = 0; q < end; ++q) {
    const int k = contact[q];
    const int i = owner[k], j = nbr[k];
    const Vec3 dx = pos[i] - pos[j], dv = vel[i] - vel[j], wi = omega[i], wj = omega[j];
    dxs[q] = static_cast<T>(dx.x);
    dys[q] = static_cast<T>(dx.y);
    dzs[q] = static_cast<T>(dx.z);
    if constexpr (kMixed) gap[q] = static_cast<T>(d2 - Norm2(dx));
    dvx[q] = static_cast<T>(dv.x);
    dvy[q] = static_cast<T>(dv.y);
    dvz[q] = static_cast<T>(dv.z);
    if constexpr (kSliding || kRolling) {
      wix[q] = static_cast<T>(wi.x);
      wiy[q] = static_cast<T>(wi.y);
      wiz[q] = static_cast<T>(wi.z);
      wjx[q] = static_cast<T>(wj.x);
      wjy[q] = static_cast<T>(wj.y);
      wjz[q] = static_cast<T>(wj.z);
    }
    if constexpr (kSliding) {
      stx[q] = static_cast<T>(spring_t[k].x);
      sty[q] = static_cast<T>(spring_t[k].y);
      stz[q] = static_cast<T>(spring_t[k].z);
    }
    if constexpr (kRolling) {
      srx[q] = static_cast<T>(spring_r[k].x);
      sry[q] = static_cast<T>(spring_r[k].y);
      srz[q] = static_cast<T>(spring_r[k].z);
    }
  }
}

// Pass 2b on contacts [begin, end): the contact law over the SoA scratch
// (contiguous, vectorised), forces, torques and updated springs written back.
// Mixed: the same law in float (twice the lanes), the overlap from the
// double-formed d^2 - |dx|^2 as (d^2 - |dx|^2) / (d + |dx|), and the springs'
// increments out, not the springs.
template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
void Simulation::PairLaw(int64_t begin, int64_t end, int share) {
  using T = std::conditional_t<kMixed, float, double>;
  using V = BasicVec3<T>;
  auto& o = PairScratch<kMixed>(share);
  const T d = static_cast<T>(2 * radius_);
  const T radius = static_cast<T>(radius_), dt = static_cast<T>(dt_);
  // A local copy: no aliasing with the outputs.
  const std::conditional_t<kMixed, ContactCoefficientsF, ContactCoefficients> cc(params_.pair);
  T* __restrict dxs = o.dx.data();
  T* __restrict dys = o.dy.data();
  T* __restrict dzs = o.dz.data();
  T* __restrict gap = o.delta.data();
  T* __restrict dvx = o.dvx.data();
  T* __restrict dvy = o.dvy.data();
  T* __restrict dvz = o.dvz.data();
  T* __restrict wix = o.wix.data();
  T* __restrict wiy = o.wiy.data();
  T* __restrict wiz = o.wiz.data();
  T* __restrict wjx = o.wjx.data();
  T* __restrict wjy = o.wjy.data();
  T* __restrict wjz = o.wjz.data();
  T* __restrict fx = o.fx.data();
  T* __restrict fy = o.fy.data();
  T* __restrict fz = o.fz.data();
  T* __restrict tix = o.tix.data();
  T* __restrict tiy = o.tiy.data();
  T* __restrict tiz = o.tiz.data();
  T* __restrict tjx = o.tjx.data();
  T* __restrict tjy = o.tjy.data();
  T* __restrict tjz = o.tjz.data();
  T* __restrict stx = o.stx.data();
  T* __restrict sty = o.sty.data();
  T* __restrict stz = o.stz.data();
  T* __restrict srx = o.srx.data();
  T* __restrict sry = o.sry.data();
  T* __restrict srz = o.srz.data();
  // (GCC 12 trusts the __restrict locals only with ivdep.)
#pragma GCC ivdep
  for (int64_t q = begin; q < end; ++q) {
    const V dx{dxs[q], dys[q], dzs[q]};
    const T dist = std::sqrt(Norm2(dx));
    const V nrm = (T(1) / dist) * dx;  // from j to i
    T delta;
    if constexpr (kMixed)
      delta = gap[q] / (d + dist);
    else
      delta = d - dist;
    const T lever = radius - T(0.5) * delta;
    const V wi{wix[q], wiy[q], wiz[q]}, wj{wjx[q], wjy[q], wjz[q]};
    // u_i(c) - u_j(c) with c in the middle of the overlap.
    V v_rel{dvx[q], dvy[q], dvz[q]};
    if constexpr (kSliding || kRolling) v_rel -= lever * Cross(wi + wj, nrm);
    V st{stx[q], sty[q], stz[q]}, sr{srx[q], sry[q], srz[q]};
    const BasicContactForces<T> f = EvaluateContact<kSliding, kRolling, kClip, true, kMixed, T>(
        cc, dt, nrm, delta, v_rel, wi - wj, lever, lever, &st, &sr);
    fx[q] = f.force.x;
    fy[q] = f.force.y;
    fz[q] = f.force.z;
    if constexpr (kSliding || kRolling) {
      tix[q] = f.torque_p.x;
      tiy[q] = f.torque_p.y;
      tiz[q] = f.torque_p.z;
      tjx[q] = f.torque_i.x;
      tjy[q] = f.torque_i.y;
      tjz[q] = f.torque_i.z;
    }
    if constexpr (kSliding) {
      stx[q] = st.x;
      sty[q] = st.y;
      stz[q] = st.z;
    }
    if constexpr (kRolling) {
      srx[q] = sr.x;
      sry[q] = sr.y;
      srz[q] = sr.z;
    }
  }
}

template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
void Simulation::PairForces(bool kick) {
  const auto t_begin = Clock::now();
  const double d = 2 * radius_, d2 = d * d;
  const int64_t m = neighbors_.pair_count();
  const int32_t* owner = neighbors_.owner_.data();
  const int32_t* nbr = neighbors_.neighbors_.data();
  uint8_t* touching = neighbors_.touching_.data();
  Vec3* spring_t = neighbors_.sliding_spring_.data();
  Vec3* spring_r = neighbors_.rolling_spring_.data();
  const Vec3* pos = pos_.data();
  contacts_.resize(m);
  int32_t* contact = contacts_.data();
  // Pass 1, one share of the list per thread: each share appends its contacts
  // from its own first slot on; the shares are then packed in order, so the
  // contact list is the same for any thread count.
  StepThreads& team = *threads_;
  share_count_.assign(team.size(), 0);
  team.For(m, [&](int64_t begin, int64_t end, int share) {
    int64_t c = begin;
    for (int64_t k = begin; k < end; ++k) {
      const Vec3 dx = pos[owner[k]] - pos[nbr[k]];
      const bool in_contact = Norm2(dx) < d2;
      contact[c] = static_cast<int32_t>(k);  // branch-free append
      c += in_contact;
      if (!in_contact && touching[k]) {  // the contact opened: its springs die with it
        touching[k] = 0;
        spring_t[k] = Vec3{};
        spring_r[k] = Vec3{};
      }
    }
    share_count_[share] = c - begin;
  });
  int64_t count = share_count_[0];
  for (int share = 1; share < team.size(); ++share) {
    const int64_t begin = team.ShareBegin(m, share);
    if (begin != count) {
      std::memmove(contact + count, contact + begin, share_count_[share] * sizeof(int32_t));
    }
    count += share_count_[share];
  }
  // Pass 2a: gather the contacts' inputs into SoA scratch (scalar), pass 2b:
  // the contact law over it (vectorised), pass 2c: the scatter (scalar), a
  // chunk of kPairChunk contacts at a time. The law runs in fixed blocks of
  // kLawBlock contacts of the whole list: every contact is computed by the same
  // code path (vector body or remainder) whatever the thread count, so the bits
  // agree.
  auto& o = PairScratch<kMixed>(0);
  const int64_t n = static_cast<int64_t>(pos_.size());
  if (team.RunsAlone(3)) {
    // One thread (or a team backing off after a stall: its two loops below
    // run alone then): gather, law and scatter a chunk of kPairChunk contacts at a
    // time, so that the scratch stays in L2 instead of streaming about 220
    // bytes per contact through memory (it outgrows the caches at large N).
    // The same blocks in the same order: the bits of the path below. (The
    // gather-then-law loop is written out in both paths: one shared helper for it
    // is slower, docs/performance.md section 6.)
    o.Resize(std::min(count, kPairChunk));
    for (int64_t c0 = 0; c0 < count; c0 += kPairChunk) {
      const int64_t c1 = std::min(count, c0 + kPairChunk);
      GatherPairs<kSliding, kRolling, kMixed>(c0, c1, c0, 0);
      for (int64_t b = 0; b < c1 - c0; b += kLawBlock) {
        PairLaw<kSliding, kRolling, kClip, kMixed>(b, std::min(c1 - c0, b + kLawBlock), 0);
      }
      ScatterPairs<kSliding, kRolling, kMixed>(c0, c1, c0, std::numeric_limits<int32_t>::max());
    }
    const auto t_pairs = Clock::now();
    (this->*wall_kernel_)(WallStage::kGather, 0, n, 0);
    (this->*wall_kernel_)(WallStage::kTail, 0, /*shares=*/1, 0);
    (this->*wall_kernel_)(WallStage::kScatter, 0, n, 0);
    const auto t_walls = Clock::now();
    if (kick) {
      KickRange(0, n);
      profile_.pair_forces += Seconds(t_begin, t_pairs);
      profile_.wall_forces += Seconds(t_pairs, t_walls);
      profile_.integration += Seconds(t_walls, Clock::now());
    }
    return;
  }
  // The team: shares by particle (SplitScatter), each gathering, computing
  // and scattering its contacts a chunk at a time (PairShareChunks), the
  // terms that must wait for another share's kept aside and added after the
  // join (ApplyHeldTerms): every particle receives its terms in list order.
  SplitScatter(count);
  const bool chunked = count >= chunked_team_contacts_;
  if (chunked) {
    PairPassChunked<kSliding, kRolling, kClip, kMixed>(count);
  } else {
    PairPassWhole<kSliding, kRolling, kClip, kMixed>(count);
  }
  (this->*wall_kernel_)(WallStage::kTail, 0, /*shares=*/team.size(), 0);
  // Pass 2c, shares by particle: the pair sums onto each particle in list
  // order, as on one thread, then its wall terms, then (kick) its second half
  // kick. Share 0 times its parts, which split the pass's time in the profile.
  const auto t_law = Clock::now();
  double part[3] = {0, 0, 0};
  team.For(team.size(), [&](int64_t, int64_t, int share) {
    const int64_t lo = scatter_first_[share], hi = scatter_first_[share + 1];
    const auto a = share == 0 ? Clock::now() : Clock::time_point();
    if (chunked) {
      ApplyHeldTerms<kSliding, kRolling, kMixed>(share);
    } else {
      ScatterWholeShare<kSliding, kRolling, kMixed>(share);
    }
    const auto b = share == 0 ? Clock::now() : Clock::time_point();
    (this->*wall_kernel_)(WallStage::kScatter, lo, hi, share);
    const auto c = share == 0 ? Clock::now() : Clock::time_point();
    if (kick) KickRange(lo, hi);
    if (share == 0) {
      part[0] = Seconds(a, b);
      part[1] = Seconds(b, c);
      part[2] = Seconds(c, Clock::now());
    }
  });
  if (chunked) {
    for (const PairShare& ps : pair_shares_) {
      for (int32_t j : ps.foreign_j) receives_foreign_[j] = 0;
    }
    WeighShares();
  }
  if (kick) {
    const double pass = Seconds(t_law, Clock::now());
    const double parts = part[0] + part[1] + part[2];
    const double scale = parts > 0 ? pass / parts : 0;
    profile_.pair_forces += Seconds(t_begin, t_law) + scale * part[0];
    profile_.wall_forces += scale * part[1];
    profile_.integration += scale * part[2];
  }
}

bool Simulation::DriftRange(int64_t lo, int64_t hi) {
  const double half_dt = 0.5 * dt_;
  const Vec3 weight = mass_ * gravity_;
  const double kv = half_dt * inv_mass_, kw = half_dt * inv_inertia_;
  const double limit2 = 0.25 * skin_ * skin_;
  bool moved = false;
  for (int64_t i = lo; i < hi; ++i) {
    vel_[i] += kv * force_[i];
    omega_[i] += kw * torque_[i];
    pos_[i] += dt_ * vel_[i];
    force_[i] = weight;
    torque_[i] = Vec3{};
    moved |= !(Norm2(pos_[i] - pos_at_build_[i]) <= limit2);
  }
  return moved;
}

void Simulation::KickRange(int64_t lo, int64_t hi) {
  const double half_dt = 0.5 * dt_;
  const double kv = half_dt * inv_mass_, kw = half_dt * inv_inertia_;
  for (int64_t i = lo; i < hi; ++i) {
    vel_[i] += kv * force_[i];
    omega_[i] += kw * torque_[i];
  }
}

// Pass 2c on contacts [begin, end) of contacts_ (scratch rows from begin -
// base), in list order: forces, torques and springs onto the particles and the
// list, for the pairs' i (all in the caller's range) and for the j below `hi`
// (j > i, so j is never below the range).
template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::ScatterPairs(int64_t begin, int64_t end, int64_t base, int32_t hi) {
  auto& o = PairScratch<kMixed>(0);
  const int32_t* owner = neighbors_.owner_.data();
  const int32_t* nbr = neighbors_.neighbors_.data();
  uint8_t* touching = neighbors_.touching_.data();
  Vec3* spring_t = neighbors_.sliding_spring_.data();
  Vec3* spring_r = neighbors_.rolling_spring_.data();
  const int32_t* contact = contacts_.data();
  for (int64_t q = begin; q < end; ++q) {
    const int k = contact[q];
    const int i = owner[k], j = nbr[k];
    const size_t r = static_cast<size_t>(q - base);
    touching[k] = 1;
    const Vec3 f{o.fx[r], o.fy[r], o.fz[r]};
    force_[i] += f;
    if constexpr (kSliding || kRolling) torque_[i] += Vec3{o.tix[r], o.tiy[r], o.tiz[r]};
    if (j < hi) {
      force_[j] -= f;
      if constexpr (kSliding || kRolling) torque_[j] += Vec3{o.tjx[r], o.tjy[r], o.tjz[r]};
    }
    if constexpr (kMixed) {  // the float law's increments, added in double
      if constexpr (kSliding) spring_t[k] += Vec3{o.stx[r], o.sty[r], o.stz[r]};
      if constexpr (kRolling) spring_r[k] += Vec3{o.srx[r], o.sry[r], o.srz[r]};
    } else {
      if constexpr (kSliding) spring_t[k] = {o.stx[r], o.sty[r], o.stz[r]};
      if constexpr (kRolling) spring_r[k] = {o.srx[r], o.sry[r], o.srz[r]};
    }
  }
}

// The team's pass 2 with one scratch for all contacts (below
// chunked_team_contacts_, where it fits the caches): shares of whole law blocks
// gather and compute into it; the scatter by particle shares then reads it
// (ScatterWholeShare), earlier shares' terms onto a share's particles first.
template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
void Simulation::PairPassWhole(int64_t count) {
  StepThreads& team = *threads_;
  PairScratch<kMixed>(0).Resize(count);
  whole_foreign_.resize(team.size());
  const int64_t blocks = (count + kLawBlock - 1) / kLawBlock;
  team.For(blocks, [&](int64_t first_block, int64_t end_block, int share) {
    const int64_t begin = first_block * kLawBlock;
    const int64_t end = std::min(count, end_block * kLawBlock);
    for (int64_t c0 = begin; c0 < end; c0 += kPairChunk) {  // inputs read back from cache
      const int64_t c1 = std::min(end, c0 + kPairChunk);
      GatherPairs<kSliding, kRolling, kMixed>(c0, c1, 0, 0);
      for (int64_t b = c0; b < c1; b += kLawBlock) {
        PairLaw<kSliding, kRolling, kClip, kMixed>(b, std::min(c1, b + kLawBlock), 0);
      }
    }
    // For the scatter share `share`: its contacts whose j a later share owns.
    const int32_t* nbr = neighbors_.neighbors_.data();
    const int32_t* contact = contacts_.data();
    std::vector<int64_t>& out = whole_foreign_[share];
    out.clear();
    const int32_t hi = scatter_first_[share + 1];
    for (int64_t q = scatter_begin_[share]; q < scatter_begin_[share + 1]; ++q) {
      if (nbr[contact[q]] >= hi) out.push_back(q);
    }
    (this->*wall_kernel_)(WallStage::kGather, scatter_first_[share], scatter_first_[share + 1],
                          share);
  });
}

template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::ScatterWholeShare(int s) {
  const int32_t* nbr = neighbors_.neighbors_.data();
  const int32_t* contact = contacts_.data();
  auto& o = PairScratch<kMixed>(0);
  const int32_t lo = scatter_first_[s], hi = scatter_first_[s + 1];
  for (int t = 0; t < s; ++t) {
    for (int64_t q : whole_foreign_[t]) {
      const int j = nbr[contact[q]];
      if (j < lo || j >= hi) continue;
      force_[j] -= Vec3{o.fx[q], o.fy[q], o.fz[q]};
      if constexpr (kSliding || kRolling) torque_[j] += Vec3{o.tjx[q], o.tjy[q], o.tjz[q]};
    }
  }
  ScatterPairs<kSliding, kRolling, kMixed>(scatter_begin_[s], scatter_begin_[s + 1], 0, hi);
}

// The team's pass 2 chunked (from chunked_team_contacts_ on, where one scratch
// for all contacts outgrows the caches): SplitScatter's comment.
template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
void Simulation::PairPassChunked(int64_t count) {
  StepThreads& team = *threads_;
  share_seconds_.assign(team.size(), 0.0);
  team.For(team.size(), [&](int64_t, int64_t, int share) { CollectForeign(share); });
  for (const PairShare& ps : pair_shares_) {
    for (int32_t j : ps.foreign_j) receives_foreign_[j] = 1;
  }
  team.For(team.size(), [&](int64_t, int64_t, int share) {
    const auto started = Clock::now();
    PairShareChunks<kSliding, kRolling, kClip, kMixed>(share, count);
    share_seconds_[share] = Seconds(started, Clock::now());
    (this->*wall_kernel_)(WallStage::kGather, scatter_first_[share], scatter_first_[share + 1],
                          share);
  });
}

// The team's pass 2, shares by particle. Share s owns the particles
// [scatter_first_[s], scatter_first_[s + 1]) and the contacts whose i it owns,
// [scatter_begin_[s], scatter_begin_[s + 1]), contiguous since the list runs by
// i. One thread adds each particle's terms in list order; so does the team:
// - a particle no earlier share's contact reaches gets all its terms from its
//   own share's contacts, added as the share scatters them, in list order;
// - a particle an earlier share's contact reaches (flagged from CollectForeign)
//   gets those terms first: its own share holds its terms back, and after the
//   join adds the earlier shares' terms, then its held ones (ApplyHeldTerms).
// The law runs in the fixed blocks of kLawBlock contacts of one thread (a
// share computes the whole blocks that cover its contacts, so a block astride
// two shares is computed by both, with the same bits); a block's springs are
// inputs to both, so a share holds back the spring writes of its contacts in
// a block another share computes too.
void Simulation::SplitScatter(int64_t count) {
  StepThreads& team = *threads_;
  const int shares = team.size();
  const int32_t n = static_cast<int32_t>(pos_.size());
  const int32_t* owner = neighbors_.owner_.data();
  const int32_t* contact = contacts_.data();
  scatter_first_.assign(shares + 1, n);
  scatter_begin_.assign(shares + 1, count);
  scatter_first_[0] = 0;
  scatter_begin_[0] = 0;
  for (int s = 1; s < shares; ++s) {  // equal contact shares, moved back to a row start
    const double before =
        share_weight_.size() == static_cast<size_t>(shares)
            ? std::accumulate(share_weight_.begin(), share_weight_.begin() + s, 0.0)
            : static_cast<double>(s) / shares;
    int64_t q =
        std::max(static_cast<int64_t>(before * static_cast<double>(count)), scatter_begin_[s - 1]);
    if (q >= count) break;
    const int32_t p = owner[contact[q]];
    while (q > scatter_begin_[s - 1] && owner[contact[q - 1]] == p) --q;
    scatter_first_[s] = p;
    scatter_begin_[s] = q;
  }
  receives_foreign_.resize(n, 0);
}

// The shares' weights for the next pass: each share's contacts per second in
// this one, smoothed over passes and bounded, so that a thread the machine
// runs slower (a vCPU the host shares) gets fewer contacts. Any split gives the
// same bits; only the time changes.
void Simulation::WeighShares() {
  const int shares = threads_->size();
  if (share_weight_.size() != static_cast<size_t>(shares))
    share_weight_.assign(shares, 1.0 / shares);
  std::vector<double> speed(shares, 0.0);
  double total = 0;
  for (int s = 0; s < shares; ++s) {
    const double contacts = static_cast<double>(scatter_begin_[s + 1] - scatter_begin_[s]);
    if (contacts < 1 || share_seconds_[s] <= 0) return;  // nothing measured: keep the weights
    speed[s] = contacts / share_seconds_[s];
    total += speed[s];
  }
  double sum = 0;
  for (int s = 0; s < shares; ++s) {
    const double target = std::clamp(speed[s] / total, 0.25 / shares, 4.0 / shares);
    share_weight_[s] = 0.9 * share_weight_[s] + 0.1 * target;
    sum += share_weight_[s];
  }
  for (double& w : share_weight_) w /= sum;
}

void Simulation::CollectForeign(int share) {
  const int32_t* nbr = neighbors_.neighbors_.data();
  const int32_t* contact = contacts_.data();
  std::vector<int32_t>& out = pair_shares_[share].foreign_j;
  out.clear();
  const int32_t hi = scatter_first_[share + 1];
  for (int64_t q = scatter_begin_[share]; q < scatter_begin_[share + 1]; ++q) {
    const int32_t j = nbr[contact[q]];
    if (j >= hi) out.push_back(j);
  }
}

template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
void Simulation::PairShareChunks(int share, int64_t count) {
  PairShare& ps = pair_shares_[share];
  ps.held.clear();
  ps.foreign.clear();
  ps.springs.clear();
  const int shares = threads_->size();
  const int64_t lo_q = scatter_begin_[share], hi_q = scatter_begin_[share + 1];
  if (lo_q >= hi_q) return;
  auto block_floor = [](int64_t q) { return q / kLawBlock * kLawBlock; };
  auto block_ceil = [](int64_t q) { return (q + kLawBlock - 1) / kLawBlock * kLawBlock; };
  const int64_t first = block_floor(lo_q), last = std::min(count, block_ceil(hi_q));
  // Rows whose springs this share writes at once: not in a block the previous
  // or the next share computes too.
  const int64_t springs_lo = share > 0 ? std::min(hi_q, std::min(count, block_ceil(lo_q))) : lo_q;
  const int64_t springs_hi = share + 1 < shares ? std::max(springs_lo, block_floor(hi_q)) : hi_q;
  PairScratch<kMixed>(share).Resize(kPairChunk);
  for (int64_t c0 = first; c0 < last; c0 += kPairChunk) {
    const int64_t c1 = std::min(last, c0 + kPairChunk);
    GatherPairs<kSliding, kRolling, kMixed>(c0, c1, c0, share);
    for (int64_t b = 0; b < c1 - c0; b += kLawBlock) {
      PairLaw<kSliding, kRolling, kClip, kMixed>(b, std::min(c1 - c0, b + kLawBlock), share);
    }
    ScatterShareRows<kSliding, kRolling, kMixed>(std::max(c0, lo_q), std::min(c1, hi_q), c0, share,
                                                 springs_lo, springs_hi);
  }
}

// Contacts [begin, end) of share `share` at its scratch rows from `base`: the
// terms onto its particles (held back for flagged ones), onto later shares'
// (kept for them), and the springs (held back outside [springs_lo, springs_hi)).
template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::ScatterShareRows(int64_t begin, int64_t end, int64_t base, int share,
                                  int64_t springs_lo, int64_t springs_hi) {
  auto& o = PairScratch<kMixed>(share);
  PairShare& ps = pair_shares_[share];
  const int32_t hi = scatter_first_[share + 1];
  const int32_t* owner = neighbors_.owner_.data();
  const int32_t* nbr = neighbors_.neighbors_.data();
  uint8_t* touching = neighbors_.touching_.data();
  const int32_t* contact = contacts_.data();
  const uint8_t* flagged = receives_foreign_.data();
  for (int64_t q = begin; q < end; ++q) {
    const int k = contact[q];
    const int i = owner[k], j = nbr[k];
    const size_t r = static_cast<size_t>(q - base);
    touching[k] = 1;
    const Vec3 f{o.fx[r], o.fy[r], o.fz[r]};
    Vec3 ti{}, tj{};
    if constexpr (kSliding || kRolling) {
      ti = Vec3{o.tix[r], o.tiy[r], o.tiz[r]};
      tj = Vec3{o.tjx[r], o.tjy[r], o.tjz[r]};
    }
    if (flagged[i]) {
      ps.held.push_back({i, 0, f, ti});
    } else {
      force_[i] += f;
      if constexpr (kSliding || kRolling) torque_[i] += ti;
    }
    if (j >= hi) {
      ps.foreign.push_back({j, 1, f, tj});
    } else if (flagged[j]) {
      ps.held.push_back({j, 1, f, tj});
    } else {
      force_[j] -= f;
      if constexpr (kSliding || kRolling) torque_[j] += tj;
    }
    Vec3 st{}, sr{};
    if constexpr (kSliding) st = Vec3{o.stx[r], o.sty[r], o.stz[r]};
    if constexpr (kRolling) sr = Vec3{o.srx[r], o.sry[r], o.srz[r]};
    if (q < springs_lo || q >= springs_hi) {
      ps.springs.push_back({k, st, sr});
    } else {
      StoreSprings<kSliding, kRolling, kMixed>(k, st, sr);
    }
  }
}

template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::StoreSprings(int32_t k, const Vec3& sliding, const Vec3& rolling) {
  if constexpr (kMixed) {  // the float law's increments, added in double
    if constexpr (kSliding) neighbors_.sliding_spring_[k] += sliding;
    if constexpr (kRolling) neighbors_.rolling_spring_[k] += rolling;
  } else {
    if constexpr (kSliding) neighbors_.sliding_spring_[k] = sliding;
    if constexpr (kRolling) neighbors_.rolling_spring_[k] = rolling;
  }
}

template <bool kSliding, bool kRolling, bool kMixed>
void Simulation::ApplyHeldTerms(int s) {
  const int32_t lo = scatter_first_[s], hi = scatter_first_[s + 1];
  auto apply = [this](const PairShare::Term& e) {
    if (e.minus)
      force_[e.particle] -= e.force;
    else
      force_[e.particle] += e.force;
    if constexpr (kSliding || kRolling) torque_[e.particle] += e.torque;
  };
  for (int t = 0; t < s; ++t) {
    for (const PairShare::Term& e : pair_shares_[t].foreign) {
      if (e.particle >= lo && e.particle < hi) apply(e);
    }
  }
  for (const PairShare::Term& e : pair_shares_[s].held) apply(e);
  for (const PairShare::Spring& e : pair_shares_[s].springs) {
    StoreSprings<kSliding, kRolling, kMixed>(e.contact, e.sliding, e.rolling);
  }
}

template <class T, bool kAligned>
void Simulation::ContactScratch<T, kAligned>::Resize(size_t n) {
  if (fx.size() >= n) return;
  n = n + n / 2 + 64;
  for (auto* v :
       {&dx, &dy,  &dz,  &dvx, &dvy, &dvz, &wix, &wiy, &wiz, &wjx, &wjy, &wjz, &fx,  &fy,
        &fz, &tix, &tiy, &tiz, &tjx, &tjy, &tjz, &stx, &sty, &stz, &srx, &sry, &srz, &delta}) {
    v->resize(n);
  }
}

// Same shape as the pair loop: a scalar pass over the wall candidates finds
// the contacts and gathers their inputs (normal, overlap, relative velocity at
// the contact point, relative spin, springs) into SoA scratch, the contact law
// runs vectorised over it, and a scalar pass scatters. Shared by particle:
// share s gathers the contacts of its particles [lo, hi) into its own scratch
// (kGather), and after the team has finished with them adds them to its
// particles (kScatter), after their pair terms, cylinder then left cap then
// right cap, as on one thread.
//
// The bits: one thread's law is one vectorised loop over all the wall contacts
// in wall order (cylinder, then caps), where contact q takes the vector body,
// except the last ones, which the loop's remainder computes. So every contact
// below T = count - count % kWallBlock is computed by the vector body of a loop
// over whole blocks (each share's contacts, padded), and the ones from T on
// (fewer than kWallBlock) are copied out (kTail, on the calling thread) and
// computed by one loop that ends as the whole loop would: the same path for
// every contact, whatever the thread count.
template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding>
void Simulation::WallForces(WallStage stage, int64_t lo, int64_t hi, int share) {
  WallShare& ws = wall_shares_[share];
  ContactScratch<double, true>& o = ws.o;
  if (stage == WallStage::kGather) {
    const double r = radius_;
    const double R = walls_.radius;
    const double inner2 = (R - r) * (R - r);
    const double left = walls_.LeftCapX(wall_offset_);
    const double right = walls_.RightCapX(wall_offset_);
    // Axial velocity of each wall's material (vibration.mode).
    const double axial[kWallCount] = {walls_.cylinder_axial_sign * wall_velocity_, wall_velocity_,
                                      walls_.right_cap_axial_sign * wall_velocity_};
    // This share's candidates: each list is in particle order.
    const int32_t* first[kWallCount];
    const int32_t* last[kWallCount];
    size_t candidates = 0;
    for (int w = 0; w < kWallCount; ++w) {
      const std::vector<int32_t>& list = wall_candidates_[w];
      first[w] = std::lower_bound(list.data(), list.data() + list.size(), static_cast<int32_t>(lo));
      last[w] = std::lower_bound(first[w], list.data() + list.size(), static_cast<int32_t>(hi));
      candidates += static_cast<size_t>(last[w] - first[w]);
    }
    o.Resize(candidates + 2 * kWallBlock);
    ws.slot.resize(candidates);
    int64_t count = 0;
    auto gather = [&](int i, int wall, Vec3 nrm, double delta) {
      const int slot = i * kWallCount + wall;
      if (delta <= 0) {
        if (wall_touching_[slot]) {  // the contact opened: its springs die with it
          wall_touching_[slot] = 0;
          wall_sliding_[slot] = Vec3{};
          wall_rolling_[slot] = Vec3{};
        }
        return;
      }
      const double lever = r - 0.5 * delta;
      const Vec3 cpt = pos_[i] - lever * nrm;
      const Vec3 u_wall = walls_.VelocityAt(cpt, axial[wall]);
      const Vec3 v_rel = vel_[i] - lever * Cross(omega_[i], nrm) - u_wall;
      const Vec3 w_rel = omega_[i] - Vec3{walls_.omega, 0, 0};
      const int64_t q = count++;
      ws.slot[q] = slot;
      o.dx[q] = nrm.x;
      o.dy[q] = nrm.y;
      o.dz[q] = nrm.z;
      o.delta[q] = delta;
      o.dvx[q] = v_rel.x;
      o.dvy[q] = v_rel.y;
      o.dvz[q] = v_rel.z;
      o.wix[q] = w_rel.x;
      o.wiy[q] = w_rel.y;
      o.wiz[q] = w_rel.z;
      if constexpr (kSliding) {
        o.stx[q] = wall_sliding_[slot].x;
        o.sty[q] = wall_sliding_[slot].y;
        o.stz[q] = wall_sliding_[slot].z;
      }
      if constexpr (kRolling) {
        o.srx[q] = wall_rolling_[slot].x;
        o.sry[q] = wall_rolling_[slot].y;
        o.srz[q] = wall_rolling_[slot].z;
      }
    };
    for (const int32_t* it = first[kCylinder]; it != last[kCylinder]; ++it) {
      const int32_t i = *it;
      const Vec3 p = pos_[i];
      const double rho2 = p.y * p.y + p.z * p.z;
      if (rho2 <= inner2) {
        gather(i, kCylinder, Vec3{}, 0.0);
        continue;
      }
      const double rho = std::sqrt(rho2);
      gather(i, kCylinder, Vec3{0, -p.y / rho, -p.z / rho}, r + rho - R);
    }
    ws.wall_count[kCylinder] = count;
    for (const int32_t* it = first[kLeftCap]; it != last[kLeftCap]; ++it)
      gather(*it, kLeftCap, Vec3{1, 0, 0}, r - (pos_[*it].x - left));
    ws.wall_count[kLeftCap] = count - ws.wall_count[kCylinder];
    for (const int32_t* it = first[kRightCap]; it != last[kRightCap]; ++it)
      gather(*it, kRightCap, Vec3{-1, 0, 0}, r - (right - pos_[*it].x));
    ws.wall_count[kRightCap] = count - ws.wall_count[kCylinder] - ws.wall_count[kLeftCap];
    ws.count = count;
    return;
  }
  ContactScratch<double, true>& tail = wall_tail_.o;
  if (stage == WallStage::kTail) {
    // Where each share's contacts of each wall start in the wall order of one
    // thread, and the contacts from T on copied behind kTailLead padding rows.
    // `hi` is the number of shares that gathered (1 when the team ran alone).
    const int shares = static_cast<int>(hi);
    int64_t q = 0;
    for (int w = 0; w < kWallCount; ++w) {
      for (int s = 0; s < shares; ++s) {
        wall_shares_[s].global_start[w] = q;
        q += wall_shares_[s].wall_count[w];
      }
    }
    const int64_t count = q;
    wall_tail_.begin = count - count % kWallBlock;
    const int64_t rows = kTailLead + (count - wall_tail_.begin);
    tail.Resize(rows);
    PadWallRows(&tail, 0, kTailLead, radius_);
    for (int s = 0; s < shares; ++s) {
      const WallShare& from = wall_shares_[s];
      int64_t local = 0;
      for (int w = 0; w < kWallCount; ++w) {
        for (int64_t k = 0; k < from.wall_count[w]; ++k, ++local) {
          const int64_t g = from.global_start[w] + k;
          if (g < wall_tail_.begin) continue;
          CopyWallRow(from.o, local, &tail, kTailLead + g - wall_tail_.begin);
        }
      }
    }
    WallLaw<kSliding, kRolling, kClip, kProjectSliding>(&tail, rows);
    return;
  }
  // kScatter: this share's law over whole blocks, then its sums.
  const int64_t count = ws.count;
  const int64_t padded = (count + kWallBlock - 1) / kWallBlock * kWallBlock;
  PadWallRows(&o, count, padded, radius_);
  if (padded > 0) WallLaw<kSliding, kRolling, kClip, kProjectSliding>(&o, padded);
  int64_t local = 0;
  for (int w = 0; w < kWallCount; ++w) {
    for (int64_t k = 0; k < ws.wall_count[w]; ++k, ++local) {
      const int64_t g = ws.global_start[w] + k;
      const ContactScratch<double, true>& src = g < wall_tail_.begin ? o : tail;
      const int64_t row = g < wall_tail_.begin ? local : kTailLead + g - wall_tail_.begin;
      const int slot = ws.slot[local];
      const int i = slot / kWallCount;
      wall_touching_[slot] = 1;
      force_[i] += Vec3{src.fx[row], src.fy[row], src.fz[row]};
      if constexpr (kSliding || kRolling)
        torque_[i] += Vec3{src.tix[row], src.tiy[row], src.tiz[row]};
      if constexpr (kSliding) wall_sliding_[slot] = {src.stx[row], src.sty[row], src.stz[row]};
      if constexpr (kRolling) wall_rolling_[slot] = {src.srx[row], src.sry[row], src.srz[row]};
    }
  }
}

void Simulation::PadWallRows(ContactScratch<double, true>* scratch, int64_t begin, int64_t end,
                             double radius) {
  ContactScratch<double, true>& o = *scratch;
  for (int64_t q = begin; q < end; ++q) {  // a resting touch of a cap; the result is unused
    o.dx[q] = 1;
    o.dy[q] = o.dz[q] = 0;
    o.delta[q] = 1e-3 * radius;
    o.dvx[q] = o.dvy[q] = o.dvz[q] = 0;
    o.wix[q] = o.wiy[q] = o.wiz[q] = 0;
    o.stx[q] = o.sty[q] = o.stz[q] = 0;
    o.srx[q] = o.sry[q] = o.srz[q] = 0;
  }
}

void Simulation::CopyWallRow(const ContactScratch<double, true>& from, int64_t row,
                             ContactScratch<double, true>* to, int64_t to_row) {
  for (auto member : {&ContactScratch<double, true>::dx, &ContactScratch<double, true>::dy,
                      &ContactScratch<double, true>::dz, &ContactScratch<double, true>::delta,
                      &ContactScratch<double, true>::dvx, &ContactScratch<double, true>::dvy,
                      &ContactScratch<double, true>::dvz, &ContactScratch<double, true>::wix,
                      &ContactScratch<double, true>::wiy, &ContactScratch<double, true>::wiz,
                      &ContactScratch<double, true>::stx, &ContactScratch<double, true>::sty,
                      &ContactScratch<double, true>::stz, &ContactScratch<double, true>::srx,
                      &ContactScratch<double, true>::sry, &ContactScratch<double, true>::srz}) {
    (to->*member)[to_row] = (from.*member)[row];
  }
}

// The wall contact law over rows [0, rows) of `o` (forces, torques and
// updated springs written back): one loop, vectorised.
template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding>
void Simulation::WallLaw(ContactScratch<double, true>* scratch, int64_t rows) {
  ContactScratch<double, true>& o = *scratch;
  const ContactCoefficients cc = params_.wall;
  const double dt = dt_;
  const double r = radius_;
  double* __restrict nx = o.dx.data();
  double* __restrict ny = o.dy.data();
  double* __restrict nz = o.dz.data();
  double* __restrict dl = o.delta.data();
  double* __restrict vx = o.dvx.data();
  double* __restrict vy = o.dvy.data();
  double* __restrict vz = o.dvz.data();
  double* __restrict wx = o.wix.data();
  double* __restrict wy = o.wiy.data();
  double* __restrict wz = o.wiz.data();
  double* __restrict fx = o.fx.data();
  double* __restrict fy = o.fy.data();
  double* __restrict fz = o.fz.data();
  double* __restrict tx = o.tix.data();
  double* __restrict ty = o.tiy.data();
  double* __restrict tz = o.tiz.data();
  double* __restrict stx = o.stx.data();
  double* __restrict sty = o.sty.data();
  double* __restrict stz = o.stz.data();
  double* __restrict srx = o.srx.data();
  double* __restrict sry = o.sry.data();
  double* __restrict srz = o.srz.data();
#pragma GCC ivdep
  for (int64_t q = 0; q < rows; ++q) {
    const Vec3 nrm{nx[q], ny[q], nz[q]};
    const double delta = dl[q];
    Vec3 st{stx[q], sty[q], stz[q]}, sr{srx[q], sry[q], srz[q]};
    const ContactForces f = EvaluateContact<kSliding, kRolling, kClip, kProjectSliding>(
        cc, dt, nrm, delta, Vec3{vx[q], vy[q], vz[q]}, Vec3{wx[q], wy[q], wz[q]}, r - 0.5 * delta,
        0.0, &st, &sr);
    fx[q] = f.force.x;
    fy[q] = f.force.y;
    fz[q] = f.force.z;
    tx[q] = f.torque_p.x;
    ty[q] = f.torque_p.y;
    tz[q] = f.torque_p.z;
    if constexpr (kSliding) {
      stx[q] = st.x;
      sty[q] = st.y;
      stz[q] = st.z;
    }
    if constexpr (kRolling) {
      srx[q] = sr.x;
      sry[q] = sr.y;
      srz[q] = sr.z;
    }
  }
}

Status Simulation::Step() {
  const int64_t n = static_cast<int64_t>(pos_.size());
  const double half_dt = 0.5 * dt_;
  if (needs_build_) {
    // First step: forces at the initial positions for the opening half kick.
    DRUM_RETURN_IF_ERROR(Rebuild());
    wall_velocity_ = walls_.AxialVelocity(time_);
    for (int64_t i = 0; i < n; ++i) {
      force_[i] = mass_ * gravity_;
      torque_[i] = Vec3{};
    }
    (this->*pair_kernel_)(/*kick=*/false);
  }
  auto t0 = Clock::now();
  // Per particle, shared: the first half kick and the drift (DriftRange).
  moved_.assign(threads_->size(), 0);
  ForParticleShares(
      n, [&](int64_t begin, int64_t end, int share) { moved_[share] = DriftRange(begin, end); });
  const double t_half = time_ + half_dt;
  ++step_count_;
  time_ = step_count_ * dt_;  // no accumulated round-off in the wall phase
  wall_offset_ = walls_.AxialOffset(time_);
  wall_velocity_ = walls_.AxialVelocity(t_half);
  auto t1 = Clock::now();
  for (uint8_t moved : moved_) needs_build_ |= moved != 0;
  if (needs_build_) DRUM_RETURN_IF_ERROR(Rebuild());
  auto t2 = Clock::now();
  // Pair and wall forces and the second half kick (timed into the profile there).
  (this->*pair_kernel_)(/*kick=*/true);
  profile_.integration += Seconds(t0, t1);
  profile_.neighbor_search += Seconds(t1, t2);
  ++profile_.steps;
  if (threads_->size() > 1 && govern_team_) {
    governor_.StepTook(Seconds(t0, Clock::now()));
    threads_->SetAlone(governor_.alone());
  }
  return Status::Ok();
}

Energies Simulation::ComputeEnergies() const {
  double kt = 0, kr = 0, rperp2 = 0, gx = 0;
  Vec3 sum{};
  for (size_t i = 0; i < pos_.size(); ++i) {
    kt += Norm2(vel_[i]);
    kr += Norm2(omega_[i]);
    rperp2 += pos_[i].y * pos_[i].y + pos_[i].z * pos_[i].z;
    gx += Dot(gravity_, pos_[i]);
    sum += pos_[i];
  }
  Energies e;
  e.kinetic_translational = 0.5 * mass_ * kt;
  e.kinetic_rotational = 0.5 * kr / inv_inertia_;
  e.kinetic_rigid = 0.5 * walls_.omega * walls_.omega * mass_ * rperp2;
  e.potential = -mass_ * gx;
  if (!pos_.empty()) e.center_of_mass = (1.0 / pos_.size()) * sum;
  return e;
}

ContactObservables Simulation::ComputeContactObservables() const {
  ContactObservables out;
  // Pairs: the same overlap test as the first pass of PairForces.
  const ContactCoefficients& c = params_.pair;
  const double d = 2 * radius_, d2 = d * d;
  const int64_t m = neighbors_.pair_count();
  for (int64_t k = 0; k < m; ++k) {
    const double dist2 = Norm2(pos_[neighbors_.owner_[k]] - pos_[neighbors_.neighbors_[k]]);
    if (!(dist2 < d2)) continue;
    const double delta = d - std::sqrt(dist2);
    out.elastic_energy += 0.5 * c.k_n * delta * delta +
                          0.5 * c.k_t * Norm2(neighbors_.sliding_spring_[k]) +
                          0.5 * c.k_r * Norm2(neighbors_.rolling_spring_[k]);
    ++out.pair_contacts;
  }
  // Walls: the same overlaps as WallForces, at the walls' current position.
  const ContactCoefficients& w = params_.wall;
  const double r = radius_, R = walls_.radius;
  const double inner2 = (R - r) * (R - r);
  const double left = walls_.LeftCapX(wall_offset_);
  const double right = walls_.RightCapX(wall_offset_);
  auto add = [&](int32_t i, int wall, double delta) {
    if (!(delta > 0)) return;
    const size_t slot = static_cast<size_t>(i) * kWallCount + wall;
    out.elastic_energy += 0.5 * w.k_n * delta * delta + 0.5 * w.k_t * Norm2(wall_sliding_[slot]) +
                          0.5 * w.k_r * Norm2(wall_rolling_[slot]);
    ++out.wall_contacts;
  };
  for (int32_t i : wall_candidates_[kCylinder]) {
    const Vec3 p = pos_[i];
    const double rho2 = p.y * p.y + p.z * p.z;
    if (rho2 > inner2) add(i, kCylinder, r + std::sqrt(rho2) - R);
  }
  for (int32_t i : wall_candidates_[kLeftCap]) add(i, kLeftCap, r - (pos_[i].x - left));
  for (int32_t i : wall_candidates_[kRightCap]) add(i, kRightCap, r - (right - pos_[i].x));
  return out;
}

double Simulation::SurfaceAngle() const {
  // "Horizontal" in the y-z plane: perpendicular to gravity's y-z projection.
  const double gy = gravity_.y, gz = gravity_.z;
  const double gn = std::hypot(gy, gz);
  if (gn == 0 || pos_.size() < 3) return 0;
  const double hy = -gz / gn, hz = gy / gn;   // horizontal unit vector
  const double uy = -gy / gn, uz = -gz / gn;  // up
  double mh = 0, mu = 0;
  for (const Vec3& p : pos_) {
    mh += p.y * hy + p.z * hz;
    mu += p.y * uy + p.z * uz;
  }
  mh /= pos_.size();
  mu /= pos_.size();
  double shh = 0, suu = 0, shu = 0;
  for (const Vec3& p : pos_) {
    const double h = p.y * hy + p.z * hz - mh, u = p.y * uy + p.z * uz - mu;
    shh += h * h;
    suu += u * u;
    shu += h * u;
  }
  // Major principal axis of the cross-section: along the free surface's chord.
  const double angle = 0.5 * std::atan2(2 * shu, shh - suu);
  return angle * 180.0 / std::numbers::pi;
}

}  // namespace drum::engine
