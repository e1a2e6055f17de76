#include "server/run_files.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

namespace drum::server {

namespace {

bool ServableName(const std::string& name) {
  if (name.empty() || name.size() > 128 || name == "." || name == "..") return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

}  // namespace

StatusOr<std::vector<RunFileInfo>> ListRunFiles(const std::string& dir) {
  std::vector<RunFileInfo> files;
  DIR* d = ::opendir(dir.c_str());
  if (d == nullptr) {
    if (errno == ENOENT) return files;
    return Status::Unavailable("cannot list the run's files: " + std::string(std::strerror(errno)));
  }
  const int dfd = ::dirfd(d);
  while (const dirent* e = ::readdir(d)) {
    const std::string name = e->d_name;
    if (!ServableName(name)) continue;
    struct stat st;
    if (::fstatat(dfd, name.c_str(), &st, AT_SYMLINK_NOFOLLOW) != 0 || !S_ISREG(st.st_mode)) {
      continue;
    }
    files.push_back({name, static_cast<int64_t>(st.st_size)});
  }
  ::closedir(d);
  std::sort(files.begin(), files.end(),
            [](const RunFileInfo& a, const RunFileInfo& b) { return a.name < b.name; });
  return files;
}

StatusOr<RunFileChunk> ReadRunFile(const std::string& dir, const std::string& name, int64_t offset,
                                   int64_t max_bytes) {
  const std::string shown = name.substr(0, 128);
  if (!ServableName(name)) {
    return Status::NotFound("name \"" + shown + "\" is not one of the run's files (ListRunFiles)");
  }
  if (offset < 0) {
    return Status::InvalidArgument("offset: value " + std::to_string(offset) +
                                   " is out of range; allowed >= 0");
  }
  const int64_t want = max_bytes <= 0 ? kMaxRunFileChunk : std::min(max_bytes, kMaxRunFileChunk);
  const std::string path = dir + "/" + name;
  const int fd = ::open(path.c_str(), O_RDONLY | O_NOFOLLOW | O_CLOEXEC);
  if (fd < 0) return Status::NotFound("the run has no file \"" + shown + "\"");
  struct stat st;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return Status::NotFound("the run has no file \"" + shown + "\"");
  }
  RunFileChunk chunk;
  chunk.size = st.st_size;
  if (offset > chunk.size) {
    ::close(fd);
    return Status::InvalidArgument("offset: value " + std::to_string(offset) +
                                   " is past the end of " + shown + " (" +
                                   std::to_string(chunk.size) + " bytes)");
  }
  chunk.data.resize(static_cast<size_t>(std::min(want, chunk.size - offset)));
  size_t done = 0;
  while (done < chunk.data.size()) {
    const ssize_t n = ::pread(fd, chunk.data.data() + done, chunk.data.size() - done,
                              static_cast<off_t>(offset + static_cast<int64_t>(done)));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // the file shrank meanwhile: return what there is
    done += static_cast<size_t>(n);
  }
  ::close(fd);
  chunk.data.resize(done);
  chunk.eof = offset + static_cast<int64_t>(done) >= chunk.size;
  return chunk;
}

}  // namespace drum::server
