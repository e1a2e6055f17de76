// Mutex and MutexLock: std::mutex and a scoped lock that clang's
// -Wthread-safety analysis understands (leveldb's port/thread_annotations.h
// habit, with abseil's macros from absl/base/thread_annotations.h, installed
// with gRPC). libstdc++'s std::mutex carries no capability attributes, so
// members annotated ABSL_GUARDED_BY(mu_) need mu_ to be a drum::Mutex.
//
// Condition variables: MutexLock::native() is the std::unique_lock a
// std::condition_variable waits on. A wait releases and re-acquires the mutex
// inside the call; the analysis treats the mutex as held throughout, which is
// what the code around the wait sees. Write waits as
// `while (!condition) cv.wait(lock.native());` so the condition is checked with
// the analysis (a predicate lambda is analysed as a function of its own).
//
// ci/thread-safety-build.sh checks the annotated libraries with clang.
// Header only; GCC ignores the annotations.
#ifndef DRUM_BASE_MUTEX_H_
#define DRUM_BASE_MUTEX_H_

#include <absl/base/thread_annotations.h>

#include <mutex>

namespace drum {

class ABSL_LOCKABLE Mutex {
 public:
  Mutex() = default;
  Mutex(const Mutex&) = delete;
  Mutex& operator=(const Mutex&) = delete;

  void lock() ABSL_EXCLUSIVE_LOCK_FUNCTION() { mu_.lock(); }
  void unlock() ABSL_UNLOCK_FUNCTION() { mu_.unlock(); }
  // Tells the analysis (not the program) that the caller holds the mutex.
  void AssertHeld() const ABSL_ASSERT_EXCLUSIVE_LOCK() {}

  std::mutex& native() { return mu_; }

 private:
  std::mutex mu_;
};

// Holds `mu` for its lifetime (std::lock_guard).
class ABSL_SCOPED_LOCKABLE MutexLock {
 public:
  explicit MutexLock(Mutex& mu) ABSL_EXCLUSIVE_LOCK_FUNCTION(mu) : lock_(mu.native()) {}
  ~MutexLock() ABSL_UNLOCK_FUNCTION() {}
  MutexLock(const MutexLock&) = delete;
  MutexLock& operator=(const MutexLock&) = delete;

  // For std::condition_variable::wait (see the header comment).
  std::unique_lock<std::mutex>& native() { return lock_; }

 private:
  std::unique_lock<std::mutex> lock_;
};

}  // namespace drum

#endif  // DRUM_BASE_MUTEX_H_
