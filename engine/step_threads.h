// StepThreads: a fixed team of threads that runs one loop of the step pipeline
// at a time (a fork-join per loop) over a fixed set of contiguous shares of
// the index range. Nothing is reduced across shares: every loop the engine
// runs here writes only its own elements (the contacts' forces, a particle's
// kick, the sums onto the particles a share owns, each taken in list order),
// so a run's results are bit-identical for any thread count
// (tests/engine/threads_test.cc).
//
// Shares are claimed, not assigned: thread t (the caller is 0) claims share t
// first, then any share still unclaimed, so a share never waits for a thread
// that is not running. When another process holds a core, the caller runs the
// shares its descheduled helper has not started, and a loop costs at most
// what it costs on one thread plus the share in progress. On a running team
// share t stays on thread t from loop to loop: the particles and contacts a
// share touches stay in that core's caches (on a VM whose vCPUs sit on
// different L3 slices a cache line moved between them costs about 100 ns).
//
// A team that stalls backs off: when a helper's share took much longer than
// the caller's shares of the same loop (the helper descheduled in the middle
// of it, the caller waiting), the caller runs the next loops alone, all shares
// in order (the same results), for a number of loops that doubles at each
// stall in a row (kMinBackoff .. kMaxBackoff), then tries the team again. A
// helper that claims its share late (it was asleep and is waking) is no
// stall: the caller has taken what it had not claimed. On a machine with more
// runnable threads than cores a run so costs about what one thread costs, not
// a scheduler round trip per loop. A stage with a faster one-thread path asks
// RunsAlone() and takes it while the team backs off.
//
// Waiting is passive after a short spin (OpenMP's passive wait policy): a
// helper with no work, and the caller waiting for a share in progress, spin
// for about kSpinNanos and then sleep on a futex. A sleeping thread leaves its
// core to whoever needs it (the scheduler moves a preempted team member onto
// the core a sleeping one freed), and an idle team costs nothing. Wake-ups
// cost a system call only when a thread sleeps.
//
// Thread-safety: one caller at a time (the simulation's thread); the team is
// not shared.
#ifndef DRUM_ENGINE_STEP_THREADS_H_
#define DRUM_ENGINE_STEP_THREADS_H_

#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

namespace drum::engine {

class StepThreads {
 public:
  // `threads` >= 1 (clamped); 1 starts no helper thread.
  explicit StepThreads(int threads);
  ~StepThreads();
  StepThreads(const StepThreads&) = delete;
  StepThreads& operator=(const StepThreads&) = delete;

  // Threads, and shares of every loop (share s runs on whichever thread claims it).
  int size() const { return size_; }
  // Share `share` of [0, n): [n share / size, n (share + 1) / size).
  int64_t ShareBegin(int64_t n, int share) const { return n * share / size_; }

  // Runs body(begin, end, share) once for every share of [0, n) and returns
  // when all have finished. Below `serial_below` elements the caller runs the
  // whole range as one share (share 0 = [0, n), the others empty), which gives
  // the same results: use it where the fork-join would cost more than the loop.
  template <typename Body>
  void For(int64_t n, const Body& body, int64_t serial_below = 0) {
    if (size_ == 1 || n < serial_below) {
      body(int64_t{0}, n, 0);
      for (int s = 1; s < size_; ++s) body(n, n, s);
      return;
    }
    Run(
        n,
        [](const void* ctx, int64_t b, int64_t e, int s) {
          (*static_cast<const Body*>(ctx))(b, e, s);
        },
        &body);
  }

  // True when the next `loops` loops run alone (the team backs off after a
  // stall, or has one thread); those loops are then counted as run, and the
  // caller runs the stage's work itself, in share order or by a one-thread
  // path with the same results.
  bool RunsAlone(int loops);

  // While set, every loop runs alone (the caller runs all shares in order,
  // helpers sleep) and RunsAlone() says so: a TeamGovernor's choice.
  void SetAlone(bool alone) { alone_ = alone; }
  bool alone() const { return alone_; }

  // For tests: every `period` loops (0: never) the team backs off for
  // kMinBackoff loops as after a stall (not counted as one), so that the
  // stages' paths for a team running alone run on every machine.
  void BackOffEvery(int period) { backoff_period_ = period; }

  // Shares the caller ran that a helper could have taken: over the team's
  // life, how often a helper was late (descheduled or asleep). For tests and
  // benchmarks.
  int64_t shares_taken_over() const { return taken_over_; }
  // Loops the team stalled on, and loops the caller then ran alone.
  int64_t stalls() const { return stalls_; }
  int64_t solo_loops() const { return solo_loops_; }
  // Loops run alone while SetAlone(true).
  int64_t alone_loops() const { return alone_loops_; }
  // Loops run through the team (solo ones included), below serial_below not.
  int64_t loops() const { return loops_; }

  static constexpr int kMinBackoff = 16;    // loops
  static constexpr int kMaxBackoff = 8192;  // loops (about 1000 steps)
  // Beyond twice the caller's share time, a helper's share counts as a stall
  // past this: a descheduled thread is out for a time slice (milliseconds),
  // a hypervisor's or interrupt's hiccup for microseconds.
  static constexpr int64_t kStallSlackNanos = 50000;

 private:
  using Thunk = void (*)(const void* ctx, int64_t begin, int64_t end, int share);
  void Run(int64_t n, Thunk thunk, const void* ctx);
  void HelperLoop(int self);  // helper `self` (1 .. size - 1)
  // Claims and runs shares of job `generation` until none is left, share
  // `self` first. Returns the shares it ran.
  int RunShares(uint32_t generation, int self);
  // Runs share `share` of the current job if this thread claims it.
  bool TryShare(uint32_t generation, int share, bool timed);
  void FinishShare();
  void ForcedBackOff();  // BackOffEvery's clock, one tick per loop

  const int size_;
  std::vector<std::thread> helpers_;
  // The current job, published by `generation_` (seq_cst) and read by a
  // thread after it has seen that generation (acquire).
  Thunk thunk_ = nullptr;
  const void* ctx_ = nullptr;
  int64_t n_ = 0;
  alignas(64) std::atomic<uint32_t> generation_{0};  // of the job posted last
  // Per share, the last generation it was claimed for: a claim moves it from
  // generation - 1 to generation (a compare-and-swap), so a thread still on
  // an older job never claims a share of a newer one.
  struct alignas(64) Claim {
    std::atomic<uint32_t> generation{0};
  };
  std::vector<Claim> claims_;
  alignas(64) std::atomic<int> remaining_{0};  // shares of the job not finished
  // The helpers' longest share of the job (ns, from claim to end), written
  // before their FinishShare and read by the caller after the last one.
  std::atomic<int64_t> helper_share_nanos_{0};
  // Futex words and who sleeps on them.
  alignas(64) std::atomic<uint32_t> job_seq_{0};  // bumped when a job is posted to sleepers
  std::atomic<int> sleeping_helpers_{0};
  alignas(64) std::atomic<uint32_t> done_seq_{0};  // bumped when the last share ends
  std::atomic<bool> caller_sleeping_{false};
  std::atomic<bool> stop_{false};
  // The caller's thread only.
  int64_t taken_over_ = 0;
  int64_t stalls_ = 0;
  int64_t solo_loops_ = 0;
  int64_t alone_loops_ = 0;
  bool alone_ = false;
  int64_t loops_ = 0;
  int solo_left_ = 0;  // loops still to run alone
  int backoff_ = kMinBackoff;
  int backoff_period_ = 0;
  int loops_to_forced_backoff_ = 0;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_STEP_THREADS_H_
