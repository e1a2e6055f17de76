// Checkpoints: the complete state of a run's rotating phase, written so that
// a run interrupted by a drain or a crash continues bit-identically (same
// samples, same final state) instead of starting again.
//
// What a checkpoint holds: the Simulation's state (positions, velocities,
// spins, the forces of the last step for the opening half kick, the Verlet
// list with its contact history, the wall contact history; SimulationState),
// and the driver's: the step reached, the partial sample interval's sums, the
// samples so far (the end-of-run analysis needs them), the energy limit fixed
// at the start, the time already spent, the settling summary and the snapshot
// index. Not held: scratch buffers and profile timers.
//
// A checkpoint belongs to one resolved scene and one build: it is refused
// (NotFound/DataLoss/FailedPrecondition, the run then starts from the
// beginning) when the scene fingerprint, the build version or the format
// differs, or the file is short or corrupt (a checksum covers the payload).
// Files are written to a temporary name, fsync'ed and renamed over the old
// one, so a crash mid-write leaves the previous checkpoint intact.
//
// Binary, native endianness (same machine and build by construction).
// Thread safety: the functions are reentrant; one writer per file.
#ifndef DRUM_ENGINE_CHECKPOINT_H_
#define DRUM_ENGINE_CHECKPOINT_H_

#include <cstdint>
#include <cstring>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "base/status.h"
#include "engine/sample.h"
#include "engine/scene.h"

namespace drum::engine {

// Append-only byte buffer for trivially copyable values and vectors of them.
class ByteWriter {
 public:
  template <typename T>
  void Put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const size_t at = bytes_.size();
    bytes_.resize(at + sizeof(T));
    std::memcpy(bytes_.data() + at, &v, sizeof(T));
  }
  template <typename T>
  void PutVector(const std::vector<T>& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    Put<uint64_t>(v.size());
    const size_t at = bytes_.size();
    bytes_.resize(at + v.size() * sizeof(T));
    if (!v.empty()) std::memcpy(bytes_.data() + at, v.data(), v.size() * sizeof(T));
  }
  void PutString(const std::string& s) { PutVector(std::vector<char>(s.begin(), s.end())); }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

// Reads what ByteWriter wrote; every read checks the remaining length, and
// ok() turns false (and stays false) on the first short read.
class ByteReader {
 public:
  explicit ByteReader(const std::string& bytes) : bytes_(bytes) {}
  template <typename T>
  bool Get(T* v) {
    static_assert(std::is_trivially_copyable_v<T>);
    if (!ok_ || bytes_.size() - at_ < sizeof(T)) return ok_ = false;
    std::memcpy(v, bytes_.data() + at_, sizeof(T));
    at_ += sizeof(T);
    return true;
  }
  template <typename T>
  bool GetVector(std::vector<T>* v, uint64_t max_count) {
    uint64_t n = 0;
    if (!Get(&n) || n > max_count || (bytes_.size() - at_) / sizeof(T) < n) return ok_ = false;
    v->resize(n);
    if (n > 0) std::memcpy(v->data(), bytes_.data() + at_, n * sizeof(T));
    at_ += n * sizeof(T);
    return true;
  }
  bool GetString(std::string* s) {
    std::vector<char> chars;
    if (!GetVector(&chars, 1 << 20)) return false;
    s->assign(chars.begin(), chars.end());
    return true;
  }
  bool ok() const { return ok_; }
  bool at_end() const { return at_ == bytes_.size(); }

 private:
  const std::string& bytes_;
  size_t at_ = 0;
  bool ok_ = true;
};

// The driver's part of a checkpoint (the Simulation's part is opaque bytes).
struct RunCheckpoint {
  std::string scene_fingerprint;  // SceneFingerprint() of the run's scene
  std::string build_version;  // set by WriteCheckpoint: BuildVersion() + a hash of the executable
  int64_t step = 0;           // rotating-phase steps done
  int64_t sample_index = 0;   // index of the next sample
  // The open sample interval (SampleAccumulator in run_scene.cc): the sums of
  // the kMean fields of kSampleFields (its other fields unused) over acc_count steps.
  Sample acc_sum;
  int64_t acc_count = 0;
  double energy_limit = 0;  // J, fixed at the run's start
  double wall_seconds = 0;  // rotating-phase wall time spent before this checkpoint
  double cpu_seconds = 0;
  double sampling_seconds = 0;
  double vibration_floor = 0;  // J, the probe's result (NaN: none); RunSummary::vibration_floor
  int64_t settle_steps = 0;
  double settle_wall_seconds = 0;
  bool bed_from_cache = false;
  std::vector<std::string> warnings;
  std::vector<Sample> samples;  // every sample so far, index 0 .. sample_index-1
  std::vector<std::pair<double, std::string>> snapshots;  // VTK series index so far
  std::string simulation_state;                           // Simulation::SaveState bytes
};

// This binary's identity: BuildVersion() + "/" + a hash of the executable. Two
// processes with the same identity run the same code, so the same scene gives
// the same result bit for bit (checkpoints and reused results rely on it).
const std::string& BuildIdentity();

// A stable hash (FNV-1a 64, hex) of the resolved scene: a checkpoint resumes
// only the scene it was written for.
std::string SceneFingerprint(const Scene& scene);

Status WriteCheckpoint(const std::string& path, const RunCheckpoint& checkpoint);
// NotFound when there is no file; DataLoss when it is short, corrupt or of
// another format; FailedPrecondition when it belongs to another scene or build.
StatusOr<RunCheckpoint> ReadCheckpoint(const std::string& path, const Scene& scene);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_CHECKPOINT_H_
