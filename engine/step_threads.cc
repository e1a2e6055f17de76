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

constexpr uint32_t Generation(uint64_t work) { return static_cast<uint32_t>(work >> 32); }
constexpr uint32_t NextShare(uint64_t work) { return static_cast<uint32_t>(work); }

}  // namespace

StepThreads::StepThreads(int threads) : size_(std::max(1, threads)) {
  for (int s = 1; s < size_; ++s) helpers_.emplace_back([this] { HelperLoop(); });
}

StepThreads::~StepThreads() {
  stop_.store(true, std::memory_order_seq_cst);
  // A new generation with no shares left: every helper wakes, sees stop_ and returns.
  work_.store((static_cast<uint64_t>(Generation(work_.load()) + 1) << 32) | uint64_t(size_),
              std::memory_order_seq_cst);
  job_seq_.fetch_add(1, std::memory_order_seq_cst);
  FutexWake(&job_seq_, INT_MAX);
  for (auto& t : helpers_) t.join();
}

void StepThreads::Run(int64_t n, Thunk thunk, const void* ctx) {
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
  const uint32_t generation = Generation(work_.load(std::memory_order_relaxed)) + 1;
  // seq_cst store and load: either a helper about to sleep sees the new job,
  // or this thread sees it sleeping and wakes it.
  work_.store(static_cast<uint64_t>(generation) << 32, std::memory_order_seq_cst);
  if (sleeping_helpers_.load(std::memory_order_seq_cst) > 0) {
    job_seq_.fetch_add(1, std::memory_order_seq_cst);
    FutexWake(&job_seq_, INT_MAX);
  }
  const int ran = RunShares(generation, /*caller=*/true);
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
  // A stall: the loop took longer than the caller alone would have (its time
  // per share times the shares, with a margin for the measurement).
  const double busy = std::chrono::duration<double>(busy_end - start).count();
  const double took = std::chrono::duration<double>(Clock::now() - start).count();
  if (ran > 0 && took > 1.25 * busy * size_ / ran) {
    ++stalls_;
    solo_left_ = backoff_;
    backoff_ = std::min(2 * backoff_, kMaxBackoff);
  } else {
    backoff_ = kMinBackoff;
  }
}

int StepThreads::RunShares(uint32_t generation, bool caller) {
  int claimed = 0;
  uint64_t w = work_.load(std::memory_order_acquire);
  while (Generation(w) == generation && NextShare(w) < static_cast<uint32_t>(size_)) {
    if (!work_.compare_exchange_weak(w, w + 1, std::memory_order_acq_rel,
                                     std::memory_order_acquire)) {
      continue;  // w reloaded
    }
    const int share = static_cast<int>(NextShare(w));
    if (caller && claimed > 0) ++taken_over_;
    ++claimed;
    thunk_(ctx_, ShareBegin(n_, share), ShareBegin(n_, share + 1), share);
    FinishShare();
    w = work_.load(std::memory_order_acquire);
  }
  return claimed;
}

void StepThreads::FinishShare() {
  if (remaining_.fetch_sub(1, std::memory_order_seq_cst) == 1 &&
      caller_sleeping_.load(std::memory_order_seq_cst)) {
    done_seq_.fetch_add(1, std::memory_order_seq_cst);
    FutexWake(&done_seq_, 1);
  }
}

void StepThreads::HelperLoop() {
  uint32_t seen = 0;
  while (true) {
    auto posted = [&] { return Generation(work_.load(std::memory_order_acquire)) != seen; };
    if (!SpinUntil(posted)) {
      while (!posted()) {
        const uint32_t seq = job_seq_.load(std::memory_order_seq_cst);
        sleeping_helpers_.fetch_add(1, std::memory_order_seq_cst);
        if (!posted()) FutexWait(&job_seq_, seq);
        sleeping_helpers_.fetch_sub(1, std::memory_order_seq_cst);
      }
    }
    seen = Generation(work_.load(std::memory_order_acquire));
    if (stop_.load(std::memory_order_seq_cst)) return;
    RunShares(seen, /*caller=*/false);
  }
}

}  // namespace drum::engine
