// StoreLock: one daemon per store. drumsimd takes an exclusive flock(2) on
// `<store>.lock` (created 0600) for its whole life and writes its pid into the
// file; a second daemon on the same store fails to take it and names the pid
// that holds it, instead of requeueing (and recomputing) the first one's
// running runs. The kernel releases the lock when the process dies (kill -9
// included), so a stale lock file never blocks a restart.
//
// Ownership and thread-safety: the StoreLock object owns the lock file's
// descriptor; destroying it releases the lock. Not copyable; no shared state.
#ifndef DRUM_STORAGE_STORE_LOCK_H_
#define DRUM_STORAGE_STORE_LOCK_H_

#include <memory>
#include <string>

#include "base/status.h"

namespace drum::storage {

class StoreLock {
 public:
  // Takes the lock on `<store_path>.lock` without waiting. FAILED_PRECONDITION
  // naming the holder's pid if another process holds it; UNAVAILABLE if the
  // lock file cannot be created.
  static StatusOr<std::unique_ptr<StoreLock>> Acquire(const std::string& store_path);

  ~StoreLock();
  StoreLock(const StoreLock&) = delete;
  StoreLock& operator=(const StoreLock&) = delete;

  const std::string& path() const { return path_; }

 private:
  StoreLock(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  const std::string path_;
  const int fd_;
};

}  // namespace drum::storage

#endif  // DRUM_STORAGE_STORE_LOCK_H_
