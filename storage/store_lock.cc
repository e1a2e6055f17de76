#include "storage/store_lock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>

namespace drum::storage {

StatusOr<std::unique_ptr<StoreLock>> StoreLock::Acquire(const std::string& store_path) {
  const std::string path = store_path + ".lock";
  // The store's directory may not exist yet (RunStore::Open creates it too): 0700.
  std::filesystem::path partial;
  for (const std::filesystem::path& part : std::filesystem::path(store_path).parent_path()) {
    partial /= part;
    if (::mkdir(partial.c_str(), 0700) != 0 && errno != EEXIST) {
      return Status::Unavailable("cannot create directory " + partial.string() + ": " +
                                 std::strerror(errno));
    }
  }
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0600);
  if (fd < 0) {
    return Status::Unavailable("cannot create the store lock " + path + ": " +
                               std::strerror(errno));
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    std::string holder;
    char buf[32] = {0};
    const ssize_t n = ::pread(fd, buf, sizeof(buf) - 1, 0);
    for (ssize_t i = 0; i < n && buf[i] >= '0' && buf[i] <= '9'; ++i) holder += buf[i];
    ::close(fd);
    if (err == EWOULDBLOCK) {
      return Status::FailedPrecondition("the store " + store_path +
                                        " is in use by another drumsimd (pid " +
                                        (holder.empty() ? std::string("unknown") : holder) +
                                        ", lock " + path + "); one daemon per store");
    }
    return Status::Unavailable("cannot lock " + path + ": " + std::strerror(err));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd, 0) != 0 ||
      ::pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    const int err = errno;
    ::close(fd);
    return Status::Unavailable("cannot write the pid into " + path + ": " + std::strerror(err));
  }
  return std::unique_ptr<StoreLock>(new StoreLock(path, fd));
}

StoreLock::~StoreLock() {
  // Truncate first so the file never names a process that no longer holds it.
  if (::ftruncate(fd_, 0) != 0) {
  }
  ::close(fd_);
}

}  // namespace drum::storage
