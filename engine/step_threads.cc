#include "engine/step_threads.h"

#include <algorithm>
#include <chrono>
#include <climits>

#if defined(__linux__)
#include <linux/futex.h>
#include <sys/syscall.h>
#include <unistd.h>
#endif

namespace drum::engine {

namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

// How long a thread spins before it sleeps: longer than the gaps between the
// loops of one step on an idle machine (so the team never sleeps inside a
// step there), short against a scheduler time slice (so a thread whose
// partner was descheduled gives its core back soon).
constexpr int64_t SpinNanos() { return 50000; }

// Spins until done() or about SpinNanos(); true when done() became true.
template <typename Done>
bool SpinUntil(const Done& done) {
  if (done()) return true;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::nanoseconds(SpinNanos());
  while (true) {
    for (int k = 0; k < 32; ++k) {
      CpuRelax();
      if (done()) return true;
    }
    if (std::chrono::steady_clock::now() >= deadline) return false;
  }
}

// Sleeps while *word == expected (spurious returns are allowed).
void FutexWait(std::atomic<uint32_t>* word, uint32_t expected) {
#if defined(__linux__)
  syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), FUTEX_WAIT_PRIVATE, expected, nullptr,
          nullptr, 0);
#else
  word->wait(expected, std::memory_order_seq_cst);
#endif
}

void FutexWake(std::atomic<uint32_t>* word, int count) {
#if defined(__linux__)
  syscall(SYS_futex, reinterpret_cast<uint32_t*>(word), FUTEX_WAKE_PRIVATE, count, nullptr, nullptr,
          0);
#else
  if (count == 1)
    word->notify_one();
  else
    word->notify_all();
#endif
}

}  // namespace

StepThreads::StepThreads(int threads) : size_(std::max(1, threads)), claims_(size_) {
  for (int s = 1; s < size_; ++s) helpers_.emplace_back([this, s] { HelperLoop(s); });
}

StepThreads::~StepThreads() {
  stop_.store(true, std::memory_order_seq_cst);
  // A new generation: every helper wakes, sees stop_ and returns.
  generation_.fetch_add(1, std::memory_order_seq_cst);
  job_seq_.fetch_add(1, std::memory_order_seq_cst);
  FutexWake(&job_seq_, INT_MAX);
  for (auto& t : helpers_) t.join();
}

void StepThreads::Run(int64_t n, Thunk thunk, const void* ctx) {
  ++loops_;
  if (alone_) {
    ++alone_loops_;
    for (int s = 0; s < size_; ++s) thunk(ctx, ShareBegin(n, s), ShareBegin(n, s + 1), s);
    return;
  }
  ForcedBackOff();
  if (solo_left_ > 0) {
    --solo_left_;
    ++solo_loops_;
    for (int s = 0; s < size_; ++s) thunk(ctx, ShareBegin(n, s), ShareBegin(n, s + 1), s);
    return;
  }
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  thunk_ = thunk;
  ctx_ = ctx;
  n_ = n;
  remaining_.store(size_, std::memory_order_relaxed);
  helper_share_nanos_.store(0, std::memory_order_relaxed);
  const uint32_t generation = generation_.load(std::memory_order_relaxed) + 1;
  // seq_cst store and load: either a helper about to sleep sees the new job,
  // or this thread sees it sleeping and wakes it.
  generation_.store(generation, std::memory_order_seq_cst);
  if (sleeping_helpers_.load(std::memory_order_seq_cst) > 0) {
    job_seq_.fetch_add(1, std::memory_order_seq_cst);
    FutexWake(&job_seq_, INT_MAX);
  }
  const int ran = RunShares(generation, /*self=*/0);
  const auto busy_end = Clock::now();
  // Wait for the shares the helpers are still running.
  auto done = [this] { return remaining_.load(std::memory_order_acquire) == 0; };
  if (!SpinUntil(done)) {
    while (!done()) {
      const uint32_t seq = done_seq_.load(std::memory_order_seq_cst);
      caller_sleeping_.store(true, std::memory_order_seq_cst);
      if (!done()) FutexWait(&done_seq_, seq);
      caller_sleeping_.store(false, std::memory_order_relaxed);
    }
  }
  // A stall: a helper's share took more than twice the caller's mean share
  // plus a scheduler wake-up's worth (the helper was descheduled inside it).
  // Shares differ in cost, and a helper that claimed late is no stall.
  const double busy_ns = std::chrono::duration<double, std::nano>(busy_end - start).count();
  const double helper_ns = static_cast<double>(helper_share_nanos_.load(std::memory_order_relaxed));
  if (ran > 0 && ran < size_ && helper_ns > 2.0 * busy_ns / ran + kStallSlackNanos) {
    ++stalls_;
    solo_left_ = backoff_;
    backoff_ = std::min(2 * backoff_, kMaxBackoff);
  } else {
    backoff_ = kMinBackoff;
  }
}

void StepThreads::ForcedBackOff() {
  if (backoff_period_ > 0 && ++loops_to_forced_backoff_ >= backoff_period_) {
    loops_to_forced_backoff_ = 0;
    solo_left_ = std::max(solo_left_, kMinBackoff);
  }
}

bool StepThreads::RunsAlone(int loops) {
  if (size_ == 1) return true;
  if (alone_) {
    alone_loops_ += loops;
    loops_ += loops;
    return true;
  }
  ForcedBackOff();
  if (solo_left_ <= 0) return false;
  const int run = std::min(solo_left_, loops);
  solo_left_ -= run;
  solo_loops_ += run;
  loops_ += run;
  return true;
}

int StepThreads::RunShares(uint32_t generation, int self) {
  const bool caller = self == 0;
  int ran = TryShare(generation, self, !caller) ? 1 : 0;
  for (int share = 0; share < size_; ++share) {
    if (share == self || !TryShare(generation, share, !caller)) continue;
    if (caller) ++taken_over_;
    ++ran;
  }
  return ran;
}

bool StepThreads::TryShare(uint32_t generation, int share, bool timed) {
  std::atomic<uint32_t>& claim = claims_[share].generation;
  uint32_t before = generation - 1;
  if (claim.load(std::memory_order_relaxed) != before ||
      !claim.compare_exchange_strong(before, generation, std::memory_order_acq_rel,
                                     std::memory_order_relaxed)) {
    return false;
  }
  const auto t0 =
      timed ? std::chrono::steady_clock::now() : std::chrono::steady_clock::time_point();
  thunk_(ctx_, ShareBegin(n_, share), ShareBegin(n_, share + 1), share);
  if (timed) {
    const int64_t ns =
        std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0)
            .count();
    int64_t longest = helper_share_nanos_.load(std::memory_order_relaxed);
    while (ns > longest &&
           !helper_share_nanos_.compare_exchange_weak(longest, ns, std::memory_order_relaxed)) {
    }
  }
  FinishShare();
  return true;
}

void StepThreads::FinishShare() {
  if (remaining_.fetch_sub(1, std::memory_order_seq_cst) == 1 &&
      caller_sleeping_.load(std::memory_order_seq_cst)) {
    done_seq_.fetch_add(1, std::memory_order_seq_cst);
    FutexWake(&done_seq_, 1);
  }
}

void StepThreads::HelperLoop(int self) {
  uint32_t seen = 0;
  while (true) {
    auto posted = [&] { return generation_.load(std::memory_order_acquire) != seen; };
    if (!SpinUntil(posted)) {
      while (!posted()) {
        const uint32_t seq = job_seq_.load(std::memory_order_seq_cst);
        sleeping_helpers_.fetch_add(1, std::memory_order_seq_cst);
        if (!posted()) FutexWait(&job_seq_, seq);
        sleeping_helpers_.fetch_sub(1, std::memory_order_seq_cst);
      }
    }
    seen = generation_.load(std::memory_order_acquire);
    if (stop_.load(std::memory_order_seq_cst)) return;
    RunShares(seen, self);
  }
}

}  // namespace drum::engine
