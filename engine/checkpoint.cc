#include "engine/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "engine/run_scene.h"

namespace drum::engine {

namespace {

constexpr uint64_t kMagic = 0x31504b434d555244ULL;  // "DRUMCKP1"
// 2: Sample gained elastic_energy and the coordination numbers (acc_sum and
// the samples are raw Sample bytes).
constexpr uint32_t kFormat = 3;  // 3: vibration_floor
constexpr uint64_t kMaxItems = uint64_t{1} << 32;

std::string Payload(const RunCheckpoint& c) {
  ByteWriter w;
  w.PutString(c.scene_fingerprint);
  w.PutString(BuildIdentity());  // stamped here, whatever c.build_version says
  w.Put(c.step);
  w.Put(c.sample_index);
  w.Put(c.acc_sum);
  w.Put(c.acc_count);
  for (double v :
       {c.energy_limit, c.wall_seconds, c.cpu_seconds, c.sampling_seconds, c.vibration_floor})
    w.Put(v);
  w.Put(c.settle_steps);
  w.Put(c.settle_wall_seconds);
  w.Put<uint8_t>(c.bed_from_cache ? 1 : 0);
  w.Put<uint64_t>(c.warnings.size());
  for (const std::string& s : c.warnings) w.PutString(s);
  w.PutVector(c.samples);
  w.Put<uint64_t>(c.snapshots.size());
  for (const auto& [time, file] : c.snapshots) {
    w.Put(time);
    w.PutString(file);
  }
  w.PutString(c.simulation_state);
  return w.bytes();
}

bool ParsePayload(const std::string& bytes, RunCheckpoint* c) {
  ByteReader r(bytes);
  r.GetString(&c->scene_fingerprint);
  r.GetString(&c->build_version);
  r.Get(&c->step);
  r.Get(&c->sample_index);
  r.Get(&c->acc_sum);
  r.Get(&c->acc_count);
  for (double* v : {&c->energy_limit, &c->wall_seconds, &c->cpu_seconds, &c->sampling_seconds,
                    &c->vibration_floor}) {
    r.Get(v);
  }
  r.Get(&c->settle_steps);
  r.Get(&c->settle_wall_seconds);
  uint8_t from_cache = 0;
  r.Get(&from_cache);
  c->bed_from_cache = from_cache != 0;
  uint64_t n = 0;
  if (!r.Get(&n) || n > 1000) return false;
  c->warnings.resize(n);
  for (std::string& s : c->warnings) r.GetString(&s);
  r.GetVector(&c->samples, kMaxItems);
  if (!r.Get(&n) || n > kMaxItems) return false;
  c->snapshots.resize(n);
  for (auto& [time, file] : c->snapshots) {
    r.Get(&time);
    r.GetString(&file);
  }
  std::vector<char> state;
  r.GetVector(&state, kMaxItems * 64);
  c->simulation_state.assign(state.begin(), state.end());
  return r.ok() && r.at_end();
}

}  // namespace

const std::string& BuildIdentity() {
  static const std::string identity = [] {
    std::ifstream exe("/proc/self/exe", std::ios::binary);
    std::ostringstream bytes;
    bytes << exe.rdbuf();
    return std::string(BuildVersion()) + "/" + HashHex(bytes.str());
  }();
  return identity;
}

std::string SceneFingerprint(const Scene& scene) { return HashHex(SceneToJson(scene).dump()); }

Status WriteCheckpoint(const std::string& path, const RunCheckpoint& checkpoint) {
  const std::string payload = Payload(checkpoint);
  ByteWriter header;
  header.Put(kMagic);
  header.Put(kFormat);
  header.Put<uint64_t>(payload.size());
  header.Put(Fnv1a64(payload));
  std::error_code ec;
  const std::filesystem::path p(path);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path(), ec);
  const std::string tmp = path + ".tmp";
  // 0600: a checkpoint holds a user's whole run state; only the daemon's user reads it.
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0)
    return Status::Unavailable("cannot write checkpoint " + tmp + ": " + std::strerror(errno));
  bool ok = true;
  for (const std::string* part : {&header.bytes(), &payload}) {
    size_t done = 0;
    while (ok && done < part->size()) {
      const ssize_t n = ::write(fd, part->data() + done, part->size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0)
        ok = false;
      else
        done += static_cast<size_t>(n);
    }
  }
  ok = ok && ::fsync(fd) == 0;
  const int saved_errno = errno;
  ::close(fd);
  if (!ok) {
    std::filesystem::remove(tmp, ec);
    return Status::Unavailable("cannot write checkpoint " + tmp + ": " +
                               std::strerror(saved_errno));
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) return Status::Unavailable("cannot rename checkpoint to " + path + ": " + ec.message());
  // Make the rename itself durable.
  const std::string dir = p.has_parent_path() ? p.parent_path().string() : ".";
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return Status::Ok();
}

StatusOr<RunCheckpoint> ReadCheckpoint(const std::string& path, const Scene& scene) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::NotFound("no checkpoint " + path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  const std::string bytes = buffer.str();
  ByteReader r(bytes);
  uint64_t magic = 0, size = 0, hash = 0;
  uint32_t format = 0;
  r.Get(&magic);
  r.Get(&format);
  r.Get(&size);
  r.Get(&hash);
  constexpr size_t kHeader = sizeof magic + sizeof format + sizeof size + sizeof hash;
  if (!r.ok() || magic != kMagic)
    return Status::DataLoss("checkpoint " + path + " is not a drumsim checkpoint");
  if (format != kFormat) {
    return Status::DataLoss("checkpoint " + path + " has format " + std::to_string(format) +
                            ", expected " + std::to_string(kFormat));
  }
  if (bytes.size() - kHeader != size) {
    return Status::DataLoss("checkpoint " + path + " is truncated (" +
                            std::to_string(bytes.size() - kHeader) + " of " + std::to_string(size) +
                            " payload bytes)");
  }
  const std::string payload = bytes.substr(kHeader);
  if (Fnv1a64(payload) != hash)
    return Status::DataLoss("checkpoint " + path + " fails its checksum");
  RunCheckpoint c;
  if (!ParsePayload(payload, &c)) return Status::DataLoss("checkpoint " + path + " is malformed");
  if (c.build_version != BuildIdentity()) {
    return Status::FailedPrecondition("checkpoint " + path + " was written by build " +
                                      c.build_version + ", this is " + BuildIdentity());
  }
  if (c.scene_fingerprint != SceneFingerprint(scene)) {
    return Status::FailedPrecondition("checkpoint " + path + " belongs to another scene");
  }
  return c;
}

}  // namespace drum::engine
