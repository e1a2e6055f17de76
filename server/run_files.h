// RunFiles: the files a run leaves in its folder on the daemon's disk
// (<snapshots>/<run id>/: particles.csv and the ParaView series), listed and
// read in pages for ListRunFiles / ReadRunFile. Only regular files directly in
// the folder whose names are [A-Za-z0-9._-]+ are served; symlinks are neither
// listed nor followed (opened with O_NOFOLLOW), so a name can reach nothing
// outside the run's folder. Stateless; thread-safe.
#ifndef DRUM_SERVER_RUN_FILES_H_
#define DRUM_SERVER_RUN_FILES_H_

#include <cstdint>
#include <string>
#include <vector>

#include "engine/status.h"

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

// The servable files of `dir`, sorted by name; empty if `dir` does not exist.
StatusOr<std::vector<RunFileInfo>> ListRunFiles(const std::string& dir);

// Up to `max_bytes` (clamped to [1, kMaxRunFileChunk]; 0 = the cap) of `name`
// in `dir` from `offset`. NOT_FOUND for a name that is not a servable file,
// INVALID_ARGUMENT for a negative offset or one past the end.
StatusOr<RunFileChunk> ReadRunFile(const std::string& dir, const std::string& name, int64_t offset,
                                   int64_t max_bytes);

}  // namespace drum::server

#endif  // DRUM_SERVER_RUN_FILES_H_
