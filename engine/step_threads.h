// StepThreads: a fixed team of threads that runs one loop of the step pipeline
// at a time (a fork-join per loop), each thread on a fixed contiguous share of
// the index range; the calling thread takes share 0. Nothing is reduced across
// shares: every loop the engine runs here writes only its own elements (the
// contacts' forces, a particle's kick, the sums onto the particles a share
// owns, each taken in list order), so a run's results are bit-identical for
// any thread count (tests/engine/threads_test.cc).
//
// Waiting: helpers spin briefly, then sleep on the generation counter
// (std::atomic::wait, a futex), so an idle team costs nothing. Thread-safety:
// one caller at a time (the simulation's thread); the team is not shared.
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

  int size() const { return size_; }
  // Share `share` of [0, n): [n share / size, n (share + 1) / size).
  int64_t ShareBegin(int64_t n, int share) const { return n * share / size_; }

  // Runs body(begin, end, share) for every share of [0, n) and returns when
  // all have finished. Below `serial_below` elements the caller runs the whole
  // range as one share (share 0 = [0, n), the others empty), which gives the
  // same results: use it where the fork-join would cost more than the loop.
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

 private:
  using Thunk = void (*)(const void* ctx, int64_t begin, int64_t end, int share);
  void Run(int64_t n, Thunk thunk, const void* ctx);
  void HelperLoop(int share);

  const int size_;
  std::vector<std::thread> helpers_;
  // The current job, published by `generation_` (release) and read by the
  // helpers after they see it change (acquire).
  Thunk thunk_ = nullptr;
  const void* ctx_ = nullptr;
  int64_t n_ = 0;
  std::atomic<uint64_t> generation_{0};
  std::atomic<int> pending_{0};  // helpers still working on the current job
  std::atomic<bool> stop_{false};
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_STEP_THREADS_H_
