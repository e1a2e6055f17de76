// Simulation: the DEM state of one drum and its fixed, timed step pipeline.
//
// Step() is velocity Verlet as in MercuryDPM (docs/science.md section 3):
//   1. integration:     v += F/m dt/2, w += T/I dt/2, x += v dt, t += dt
//   2. neighbor search: rebuild the Verlet list when any particle moved more
//                       than skin/2 since the last build (checks NaN/escape)
//   3. pair forces:     gravity, then particle-particle contacts (half list)
//   4. wall forces:     cylinder and caps, candidates listed at rebuild
//   5. integration:     v += F/m dt/2, w += T/I dt/2
// Velocity-dependent forces see the half-step velocities; the walls are at
// their t+dt position and move with their t+dt/2 velocity. Each stage's wall
// time accumulates in profile() (box2d's b2Profile).
//
// Data layout: one contiguous array per quantity (positions, velocities, ...)
// of Vec3; the monodisperse mass, radius and inertia are scalars. At N = 4500
// all of it fits in L2; particles are put in cell order once by SortByCell().
//
// Not thread-safe: one Simulation is driven by one thread.
#ifndef DRUM_ENGINE_SIMULATION_H_
#define DRUM_ENGINE_SIMULATION_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <type_traits>
#include <vector>

#include "base/status.h"
#include "engine/contact_params.h"
#include "engine/drum_walls.h"
#include "engine/neighbor_list.h"
#include "engine/particle_state.h"
#include "engine/scene.h"
#include "engine/step_profile.h"
#include "engine/step_threads.h"
#include "engine/team_governor.h"

namespace drum::engine {

// Instantaneous observables of the whole bed.
struct Energies {
  double kinetic_translational = 0;  // J
  double kinetic_rotational = 0;     // J
  double kinetic_rigid = 0;          // J, 1/2 Omega^2 sum m r_perp^2
  double potential = 0;              // J, -sum m g.x
  Vec3 center_of_mass;               // m
};

// The contact network at the current positions: after a Step(), exactly the
// contacts (and the springs) its force passes used; empty before the first.
struct ContactObservables {
  // J: normal 1/2 k_n delta^2 + sliding 1/2 k_t |xi|^2 + rolling 1/2 k_r |xi_r|^2,
  // summed over pair and wall contacts (MercuryDPM's elastic energy).
  double elastic_energy = 0;
  int64_t pair_contacts = 0;  // overlapping pairs, each counted once
  int64_t wall_contacts = 0;  // overlaps with the cylinder or a cap
};

// Bytes of the neighbour grid a Simulation of `scene` allocates at its first
// rebuild (NeighborList::GridBytes of the box ConfigureGrid covers: the drum with
// its vibration amplitude, a particle and a skin of margin), computed without
// allocating. INT64_MAX when it overflows. Callers refuse scenes above what fits
// (engine/cost_limits.h, CostLimits::max_grid_bytes) before constructing one.
int64_t NeighborGridBytes(const Scene& scene);

class Simulation {
 public:
  // Copies what it needs from the scene; particles come from SetState().
  explicit Simulation(const Scene& scene);
  ~Simulation();

  void SetState(const std::vector<ParticleState>& state);
  std::vector<ParticleState> State() const;
  // The complete dynamic state (particles, last forces, Verlet list and contact
  // history, wall contact history, time and step) as opaque bytes for a
  // checkpoint, and back: a Simulation of the same scene that loads them steps
  // on bit-identically (no SetState needed before). LoadState refuses bytes of
  // another particle count or that do not parse (DataLoss) and then leaves the
  // Simulation unchanged.
  std::string SaveState() const;
  Status LoadState(const std::string& bytes, int64_t particle_count);
  // Reorders particles along the cell grid (memory locality). Call before
  // contacts exist (it drops the contact history).
  void SortByCell();

  // Advances one step. DIVERGED when a particle is non-finite or outside the drum.
  Status Step();
  // Threads that share the step's loops (engine/step_threads.h): the kicks
  // and drift with the displacement check, the neighbour rebuild (state check,
  // Verlet rows, history migration, wall candidates), the pair contacts'
  // detection, gathering, contact law and scatter, and the wall forces. Any
  // count gives the same bits (each particle's sum over its contacts is taken
  // in list order, then its wall terms, by the share that owns it); 1 (the
  // default) starts no thread. A run option, not a scene key.
  void SetThreads(int threads);
  // For tests: the team backs off every `period` loops (StepThreads::BackOffEvery).
  void SetTeamBackOffPeriod(int period) { threads_->BackOffEvery(period); }
  // Whether a TeamGovernor chooses, from the measured time per step, between
  // the team and the caller alone (default on; either way gives the same bits).
  void SetTeamGoverned(bool governed) {
    govern_team_ = governed;
    if (!governed) threads_->SetAlone(false);
  }
  const TeamGovernor& team_governor() const { return governor_; }
  // For tests: the contacts from which the team's pair pass is chunked
  // (default 32768; 0 keeps it), so that small beds run the chunked pass too.
  void SetChunkedTeamContacts(int64_t contacts) {
    if (contacts > 0) chunked_team_contacts_ = contacts;
  }
  int threads() const;

  Energies ComputeEnergies() const;
  // O(Verlet pairs + wall candidates): for sampling, never in the step loop.
  ContactObservables ComputeContactObservables() const;
  // Tilt (degrees) of the bed's cross-section principal axis from the horizontal.
  double SurfaceAngle() const;

  double time() const { return time_; }
  int64_t step_count() const { return step_count_; }
  int64_t particle_count() const { return static_cast<int64_t>(pos_.size()); }
  // The stage times since ResetProfile, with the team's counters over them.
  StepProfile profile() const;
  void ResetProfile();
  const ContactParams& contact_params() const { return params_; }
  const DrumWalls& walls() const { return walls_; }
  // Positions in slot order: the SetState order until a reordering
  // (numerics.reorder_interval) renumbers the slots; State() is always in the
  // SetState order.
  const std::vector<Vec3>& positions() const { return pos_; }
  int64_t reorders() const { return reorders_; }

 private:
  Status Rebuild();
  // Renumbers the slots in the neighbour grid's cell order (x fastest, as the
  // filling leaves a bed; numerics.reorder_interval): every per-particle array,
  // the wall history and the Verlet list's history.
  void Reorder();
  // The forces at the current positions: pair contacts, then wall contacts
  // (wall_kernel_); with `kick` also the second half kick, timed into the
  // profile. kMixed: the contact law in float (numerics.precision = "mixed"),
  // with the state, the sums onto particles and the springs in double.
  template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
  void PairForces(bool kick);
  // v += F/m dt/2, w += T/I dt/2 for particles [lo, hi).
  // Per-particle stages over [lo, hi). Each is compiled once (noinline) and
  // called by every path and share: a copy inlined into another caller could
  // contract its multiply-adds differently (FMA) and change the bits.
  [[gnu::noinline]] void KickRange(int64_t lo, int64_t hi);
  // The first half kick and the drift, the forces reset to the weight (the
  // old ones are used up), and the displacement check (negated, so that a
  // NaN displacement forces a rebuild, which reports it): true when a
  // particle moved more than skin/2 since the last rebuild.
  [[gnu::noinline]] bool DriftRange(int64_t lo, int64_t hi);
  // Contacts [begin, end) of contacts_, at rows [begin - base, end - base) of
  // the pair scratch.
  template <bool kSliding, bool kRolling, bool kMixed>
  void GatherPairs(int64_t begin, int64_t end, int64_t base, int share);
  template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
  void PairLaw(int64_t begin, int64_t end, int share);  // rows of share `share`'s scratch
  template <bool kSliding, bool kRolling, bool kMixed>
  void ScatterPairs(int64_t begin, int64_t end, int64_t base, int32_t hi);
  // The team's pair pass, shares by particle (SplitScatter's comment): the
  // shares' particles and first contacts; per share the later shares'
  // particles its contacts reach; its chunks (gather, law, scatter, with the
  // terms and springs that must wait held back); and after the join the held
  // terms, in list order.
  void SplitScatter(int64_t count);
  void CollectForeign(int share);
  template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
  void PairShareChunks(int share, int64_t count);
  template <bool kSliding, bool kRolling, bool kMixed>
  void ScatterShareRows(int64_t begin, int64_t end, int64_t base, int share, int64_t springs_lo,
                        int64_t springs_hi);
  template <bool kSliding, bool kRolling, bool kMixed>
  void ApplyHeldTerms(int share);
  // A contact's springs from the law: assigned (double) or added (mixed: the
  // float law's increments).
  template <bool kSliding, bool kRolling, bool kMixed>
  void StoreSprings(int32_t k, const Vec3& sliding, const Vec3& rolling);
  void ResizeShares(int shares);
  void WeighShares();
  template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
  void PairPassWhole(int64_t count);
  template <bool kSliding, bool kRolling, bool kMixed>
  void ScatterWholeShare(int share);
  template <bool kSliding, bool kRolling, bool kClip, bool kMixed>
  void PairPassChunked(int64_t count);
  // Wall contacts of particles [lo, hi) (the candidates listed at rebuild),
  // in three stages: each share gathers its contacts (kGather); the caller
  // computes the last ones of the wall order (kTail; `hi` = the shares that
  // gathered, 1 when the team runs alone); each share computes the
  // rest of its own and adds them to its particles (kScatter), after their
  // pair terms, cylinder then left cap then right cap, as on one thread.
  enum class WallStage { kGather, kTail, kScatter };
  template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding>
  void WallForces(WallStage stage, int64_t lo, int64_t hi, int share);
  template <class T, bool kAligned>
  struct ContactScratch;
  template <bool kSliding, bool kRolling, bool kClip, bool kProjectSliding>
  void WallLaw(ContactScratch<double, true>* scratch, int64_t rows);
  static void PadWallRows(ContactScratch<double, true>* scratch, int64_t begin, int64_t end,
                          double radius);
  static void CopyWallRow(const ContactScratch<double, true>& from, int64_t row,
                          ContactScratch<double, true>* to, int64_t to_row);
  void SelectKernels(const Scene& scene);
  void ConfigureGrid();

  // Constants (SI).
  double dt_, radius_, mass_, inv_mass_, inv_inertia_, skin_;
  Vec3 gravity_;
  ContactParams params_;
  DrumWalls walls_;

  // Hot state, one entry per particle.
  std::vector<Vec3> pos_, vel_, omega_, force_, torque_;
  std::vector<Vec3> pos_at_build_;  // positions at the last rebuild
  std::vector<int32_t> id_;         // id_[slot]: the particle's index in SetState order

  NeighborList neighbors_;
  std::vector<int32_t> wall_candidates_[kWallCount];
  std::vector<int32_t> contacts_;         // scratch: list slots k of the pairs in contact
  std::unique_ptr<StepThreads> threads_;  // never null; size 1 by default
  TeamGovernor governor_;
  // From this many contacts the team's pair pass is chunked (PairPassChunked);
  // below, one scratch for all contacts fits the caches and the pass is faster
  // whole (PairPassWhole): at N = 4500 (about 9400 contacts) whole was 5-10%
  // faster, at N = 81000 (about 170000) chunked 22% (docs/performance.md).
  int64_t chunked_team_contacts_ = 32768;
  bool govern_team_ = true;
  std::vector<int64_t> share_count_;  // scratch: contacts found per share (pass 1)
  // Scratch of the team's scatter (SplitScatter): per share its first
  // particle and first contact, and its contacts whose j a later share owns.
  // body(begin, end, share) over the particles [0, n) by the last force
  // pass's particle shares (scatter_first_), so that a share's particles stay
  // on the thread whose scatter wrote their forces; by equal shares before
  // the first team pass.
  template <typename Body>
  void ForParticleShares(int64_t n, const Body& body);
  std::vector<int32_t> scatter_first_;
  std::vector<int64_t> scatter_begin_;
  // Per share of the team's pair pass (SplitScatter's comment): the particles
  // of later shares its contacts reach, the terms it keeps for them and holds
  // back for its own flagged particles (list order), and its held spring writes.
  struct PairShare {
    struct Term {
      int32_t particle;
      uint8_t minus;  // force -= (a pair's j) rather than += (its i)
      Vec3 force, torque;
    };
    struct Spring {
      int32_t contact;
      Vec3 sliding, rolling;
    };
    std::vector<int32_t> foreign_j;
    std::vector<Term> foreign, held;
    std::vector<Spring> springs;
  };
  std::vector<PairShare> pair_shares_;
  std::vector<uint8_t> receives_foreign_;  // per particle: flagged for this pass
  std::vector<double> share_seconds_;      // per share: its chunks' wall time this pass
  std::vector<double> share_weight_;       // per share: its fraction of the contacts
  std::vector<std::vector<int64_t>>
      whole_foreign_;  // PairPassWhole: per share, rows whose j is later
  // Scratch, one entry per contact (SoA so the force pass vectorises): force on
  // i, torques on i and j, updated sliding and rolling springs. For wall
  // contacts dx/dy/dz hold the unit normal, dv the relative velocity at the
  // contact point, wi the spin relative to the wall, delta the overlap. T is
  // the law's arithmetic: double, or float for the mixed pair kernel, where the
  // springs out are the springs' increments and delta holds d^2 - |x_i - x_j|^2
  // (m^2, formed in double so that the overlap keeps its digits).
  // Arrays of 64-byte aligned storage (the wall law's blocks start aligned).
  template <class T>
  struct AlignedAllocator {
    using value_type = T;
    AlignedAllocator() = default;
    template <class U>
    AlignedAllocator(const AlignedAllocator<U>&) {}
    T* allocate(size_t n) {
      return static_cast<T*>(::operator new (n * sizeof(T), std::align_val_t{64}));
    }
    void deallocate(T* p, size_t) { ::operator delete (p, std::align_val_t{64}); }
    bool operator==(const AlignedAllocator&) const { return true; }
  };
  template <class T, bool kAligned>
  struct ContactScratch {
    using Array = std::conditional_t<kAligned, std::vector<T, AlignedAllocator<T>>, std::vector<T>>;
    // gathered inputs: x_i - x_j, v_i - v_j, w_i, w_j
    Array dx, dy, dz, dvx, dvy, dvz, wix, wiy, wiz, wjx, wjy, wjz;
    Array fx, fy, fz, tix, tiy, tiz, tjx, tjy, tjz;
    Array stx, sty, stz, srx, sry, srz;  // springs in, updated springs out
    Array delta;                         // m (wall contacts)
    void Resize(size_t n);
  };
  // The pair scratch of each share (one thread uses share 0's).
  std::vector<ContactScratch<double, false>> scratch_;
  // Per share: the wall contacts' scratch, the slot of each wall contact, the
  // contacts per wall and where they start in the wall order of one thread.
  struct WallShare {
    ContactScratch<double, true> o;
    std::vector<int32_t> slot;
    int64_t count = 0;
    int64_t wall_count[kWallCount] = {};
    int64_t global_start[kWallCount] = {};
  };
  std::vector<WallShare> wall_shares_;
  // The wall order's last contacts (from `begin`), behind padding rows.
  struct WallTail {
    ContactScratch<double, true> o;
    int64_t begin = 0;
  };
  WallTail wall_tail_;
  std::vector<uint8_t> moved_;      // per share: a particle moved more than skin/2
  std::vector<int64_t> first_bad_;  // per share: first non-finite or escaped particle
  std::vector<std::vector<int32_t>> share_candidates_;   // per share and wall (rebuild)
  std::vector<ContactScratch<float, false>> scratch_f_;  // the mixed pair kernel's
  template <bool kMixed>
  auto& PairScratch(int share) {
    if constexpr (kMixed)
      return scratch_f_[share];
    else
      return scratch_[share];
  }
  // Wall contact history: fixed slots [particle * kWallCount + wall].
  std::vector<Vec3> wall_sliding_, wall_rolling_;
  std::vector<uint8_t> wall_touching_;

  double time_ = 0;           // s
  double wall_velocity_ = 0;  // m/s, axial wall velocity at the current half step
  double wall_offset_ = 0;    // m, axial wall position at the current time
  int64_t step_count_ = 0;
  int64_t reorder_interval_ = 0;   // steps; 0: never
  int64_t last_reorder_step_ = 0;  // step_count_ at the last reordering
  int64_t reorders_ = 0;
  bool needs_build_ = true;
  StepProfile profile_;
  StepProfile team_base_;  // the team's counters at ResetProfile (or SetThreads)

  void (Simulation::*pair_kernel_)(bool) = nullptr;
  void (Simulation::*wall_kernel_)(WallStage, int64_t, int64_t, int) = nullptr;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_SIMULATION_H_
