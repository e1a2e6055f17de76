#include "engine/step_threads.h"

#include <algorithm>

namespace drum::engine {

namespace {

inline void CpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}

constexpr int kSpins = 4000;  // ~10-40 us of spinning before sleeping

}  // namespace

StepThreads::StepThreads(int threads) : size_(std::max(1, threads)) {
  for (int s = 1; s < size_; ++s) helpers_.emplace_back([this, s] { HelperLoop(s); });
}

StepThreads::~StepThreads() {
  stop_.store(true, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  for (auto& t : helpers_) t.join();
}

void StepThreads::Run(int64_t n, Thunk thunk, const void* ctx) {
  thunk_ = thunk;
  ctx_ = ctx;
  n_ = n;
  pending_.store(size_ - 1, std::memory_order_relaxed);
  generation_.fetch_add(1, std::memory_order_release);
  generation_.notify_all();
  thunk(ctx, ShareBegin(n, 0), ShareBegin(n, 1), 0);
  for (int spin = 0; pending_.load(std::memory_order_acquire) != 0; ++spin) {
    if (spin < kSpins) {
      CpuRelax();
    } else {
      std::this_thread::yield();
    }
  }
}

void StepThreads::HelperLoop(int share) {
  uint64_t seen = 0;
  while (true) {
    uint64_t g = generation_.load(std::memory_order_acquire);
    for (int spin = 0; g == seen && spin < kSpins; ++spin) {
      CpuRelax();
      g = generation_.load(std::memory_order_acquire);
    }
    while (g == seen) {
      generation_.wait(seen, std::memory_order_acquire);
      g = generation_.load(std::memory_order_acquire);
    }
    seen = g;
    if (stop_.load(std::memory_order_relaxed)) return;
    thunk_(ctx_, ShareBegin(n_, share), ShareBegin(n_, share + 1), share);
    pending_.fetch_sub(1, std::memory_order_acq_rel);
  }
}

}  // namespace drum::engine
