// RunFiles: the files a run leaves in its folder on the daemon's disk
// (<snapshots>/<run id>/: particles.csv and the ParaView series), listed and
// read in pages for ListRunFiles / ReadRunFile.
//
// Only regular files directly in the folder whose names are [A-Za-z0-9._-]+
// are served. The folder is opened relative to the root with
// openat(O_DIRECTORY | O_NOFOLLOW) and each file with openat(O_NOFOLLOW |
// O_NONBLOCK) after an fstatat(AT_SYMLINK_NOFOLLOW), then checked with fstat:
// a planted symlink (the run folder or a file in it), a FIFO, a socket or a
// device is NOT_FOUND at once and is never opened for reading, so a name can
// reach nothing outside the run's folder and no open() can block.
//
// RunFileReader runs these reads off the gRPC threads, on a few threads of its
// own, and answers every request by a deadline even if the disk hangs
// (docs/security.md).
#ifndef DRUM_SERVER_RECORDS_RUN_FILES_H_
#define DRUM_SERVER_RECORDS_RUN_FILES_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"

namespace drum::server {

inline constexpr int64_t kMaxRunFileChunk = 1 << 20;  // bytes per ReadRunFile

// The folder of run `run_id` under `root` (the daemon's --snapshots), "" when
// root is "" (no run folders); and the final particle state's file in it.
// The executors write there and ListRunFiles / ReadRunFile serve it.
inline std::string RunFolderPath(const std::string& root, const std::string& run_id) {
  return root.empty() ? std::string() : root + "/" + run_id;
}
inline std::string ParticlesPath(const std::string& run_folder) {
  return run_folder.empty() ? std::string() : run_folder + "/particles.csv";
}

struct RunFileInfo {
  std::string name;
  int64_t size = 0;  // bytes
};

struct RunFileChunk {
  std::string data;
  int64_t size = 0;  // the file's size when read
  bool eof = false;
};

// The servable files of the folder `run_id` under `root`, sorted by name; empty
// if the folder does not exist. NOT_FOUND if it is not a directory (a planted
// symlink, a file).
StatusOr<std::vector<RunFileInfo>> ListRunFiles(const std::string& root, const std::string& run_id);

// Up to `max_bytes` (clamped to [1, kMaxRunFileChunk]; 0 = the cap) of `name`
// in the folder `run_id` under `root`, from `offset`. NOT_FOUND for a name that
// is not a servable regular file (or a run folder that is not a directory),
// INVALID_ARGUMENT for a negative offset or one past the end.
StatusOr<RunFileChunk> ReadRunFile(const std::string& root, const std::string& run_id,
                                   const std::string& name, int64_t offset, int64_t max_bytes);

// A few threads that run file reads for the gRPC handlers. Submit() queues a
// job and returns at once; exactly one of these calls `done` once: the job's
// own status when it finishes before `deadline`, RESOURCE_EXHAUSTED at once
// when `max_queued` jobs already wait,
// UNAVAILABLE when the deadline passes first (its thread may still be stuck in
// the kernel; its result is then dropped) or the reader is shutting down.
// `done` runs inside Submit (a refusal), on a reader thread or on the deadline
// thread, and must not block.
//
// Thread-safety: Submit may be called from any thread. The destructor waits
// for the threads (a job stuck in the kernel keeps the destructor waiting:
// call it only at exit, after the gRPC server has shut down).
class RunFileReader {
 public:
  struct Options {
    int threads = 2;
    size_t max_queued = 64;
    std::chrono::milliseconds deadline{5000};
  };
  // The job: the work to do and where its answer goes (`done` gets the job's
  // status; the job writes its result only into storage it owns).
  using Job = std::function<Status()>;
  using Done = std::function<void(const Status&)>;

  explicit RunFileReader(Options options);
  ~RunFileReader();
  RunFileReader(const RunFileReader&) = delete;
  RunFileReader& operator=(const RunFileReader&) = delete;

  void Submit(Job job, Done done);

 private:
  struct Pending;
  void ReaderLoop();
  void DeadlineLoop();

  const Options options_;
  Mutex mu_;
  std::condition_variable work_cv_;
  std::condition_variable deadline_cv_;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::deque<std::shared_ptr<Pending>> queue_ ABSL_GUARDED_BY(mu_);
  // Every job not yet answered, in deadline order (Submit appends; deadlines are
  // now + a constant, so the order holds).
  std::deque<std::shared_ptr<Pending>> open_ ABSL_GUARDED_BY(mu_);
  std::vector<std::thread> threads_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_RECORDS_RUN_FILES_H_
