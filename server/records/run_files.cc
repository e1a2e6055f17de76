#include "server/records/run_files.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <utility>

namespace drum::server {

namespace {

bool ServableName(const std::string& name) {
  if (name.empty() || name.size() > 128 || name == "." || name == "..") return false;
  return std::all_of(name.begin(), name.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
           c == '_' || c == '-';
  });
}

// Closes a descriptor on scope exit.
class Fd {
 public:
  explicit Fd(int fd) : fd_(fd) {}
  ~Fd() {
    if (fd_ >= 0) ::close(fd_);
  }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }
  int release() { return std::exchange(fd_, -1); }

 private:
  int fd_;
};

// The run's folder as a directory descriptor: the root may be a symlink (the
// administrator's choice), the run's folder must be a real directory. -1 with
// errno ENOENT when it does not exist (nothing written yet).
StatusOr<int> OpenRunFolder(const std::string& root, const std::string& run_id) {
  if (!ServableName(run_id)) return Status::NotFound("no run folder for \"" + run_id + "\"");
  Fd root_fd(::open(root.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC));
  if (root_fd.get() < 0) {
    if (errno == ENOENT) return -1;
    return Status::Unavailable("cannot open the run files' root: " +
                               std::string(std::strerror(errno)));
  }
  const int fd = ::openat(root_fd.get(), run_id.c_str(),
                          O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC);
  if (fd >= 0) return fd;
  if (errno == ENOENT) return -1;
  // ELOOP (a symlink), ENOTDIR (a file, a FIFO, ...): not a run folder.
  return Status::NotFound("run " + run_id +
                          " has no folder of files (its path is not a directory)");
}

}  // namespace

StatusOr<std::vector<RunFileInfo>> ListRunFiles(const std::string& root,
                                                const std::string& run_id) {
  std::vector<RunFileInfo> files;
  StatusOr<int> folder = OpenRunFolder(root, run_id);
  if (!folder.ok()) return folder.status();
  if (*folder < 0) return files;
  DIR* d = ::fdopendir(*folder);  // owns the descriptor from here
  if (d == nullptr) {
    ::close(*folder);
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

StatusOr<RunFileChunk> ReadRunFile(const std::string& root, const std::string& run_id,
                                   const std::string& name, int64_t offset, int64_t max_bytes) {
  const std::string shown = name.substr(0, 128);
  if (!ServableName(name)) {
    return Status::NotFound("name \"" + shown + "\" is not one of the run's files (ListRunFiles)");
  }
  if (offset < 0) {
    return Status::InvalidArgument("offset: value " + std::to_string(offset) +
                                   " is out of range; allowed >= 0");
  }
  const int64_t want = max_bytes <= 0 ? kMaxRunFileChunk : std::min(max_bytes, kMaxRunFileChunk);
  const Status no_such_file = Status::NotFound("the run has no file \"" + shown + "\"");
  StatusOr<int> folder = OpenRunFolder(root, run_id);
  if (!folder.ok()) return folder.status();
  if (*folder < 0) return no_such_file;
  Fd dir(*folder);
  // Only a regular file is opened at all (a device's open may act; a FIFO's
  // blocks); O_NONBLOCK covers a swap between the check and the open, and the
  // fstat decides.
  struct stat st;
  if (::fstatat(dir.get(), name.c_str(), &st, AT_SYMLINK_NOFOLLOW) != 0 || !S_ISREG(st.st_mode)) {
    return no_such_file;
  }
  Fd file(::openat(dir.get(), name.c_str(), O_RDONLY | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC));
  if (file.get() < 0) return no_such_file;
  if (::fstat(file.get(), &st) != 0 || !S_ISREG(st.st_mode)) return no_such_file;
  RunFileChunk chunk;
  chunk.size = st.st_size;
  if (offset > chunk.size) {
    return Status::InvalidArgument("offset: value " + std::to_string(offset) +
                                   " is past the end of " + shown + " (" +
                                   std::to_string(chunk.size) + " bytes)");
  }
  chunk.data.resize(static_cast<size_t>(std::min(want, chunk.size - offset)));
  size_t done = 0;
  while (done < chunk.data.size()) {
    const ssize_t n = ::pread(file.get(), chunk.data.data() + done, chunk.data.size() - done,
                              static_cast<off_t>(offset + static_cast<int64_t>(done)));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;  // the file shrank meanwhile: return what there is
    done += static_cast<size_t>(n);
  }
  chunk.data.resize(done);
  chunk.eof = offset + static_cast<int64_t>(done) >= chunk.size;
  return chunk;
}

// ---- RunFileReader ----

struct RunFileReader::Pending {
  Job job;
  Done done;
  std::chrono::steady_clock::time_point deadline;
  std::atomic<bool> answered{false};

  // The first answer wins; later ones are dropped.
  void Answer(const Status& status) {
    if (answered.exchange(true)) return;
    Done call = std::move(done);
    call(status);
  }
};

RunFileReader::RunFileReader(Options options) : options_(options) {
  const int n = std::max(1, options_.threads);
  for (int i = 0; i < n; ++i) threads_.emplace_back([this] { ReaderLoop(); });
  threads_.emplace_back([this] { DeadlineLoop(); });
}

RunFileReader::~RunFileReader() {
  std::deque<std::shared_ptr<Pending>> left;
  {
    MutexLock lock(mu_);
    stopping_ = true;
    left.swap(queue_);
  }
  work_cv_.notify_all();
  deadline_cv_.notify_all();
  for (const auto& p : left) p->Answer(Status::Unavailable("drumsimd is shutting down"));
  for (std::thread& t : threads_) t.join();
}

void RunFileReader::Submit(Job job, Done done) {
  auto pending = std::make_shared<Pending>();
  pending->job = std::move(job);
  pending->done = std::move(done);
  pending->deadline = std::chrono::steady_clock::now() + options_.deadline;
  Status refused;
  {
    MutexLock lock(mu_);
    if (stopping_) {
      refused = Status::Unavailable("drumsimd is shutting down");
    } else if (queue_.size() >= options_.max_queued) {
      refused = Status::ResourceExhausted(
          "too many run-file reads waiting (" + std::to_string(queue_.size()) +
          "); the disk under the run folders is slow or stuck: retry later");
    } else {
      queue_.push_back(pending);
      open_.push_back(pending);
    }
  }
  if (!refused.ok()) {
    pending->Answer(refused);
    return;
  }
  work_cv_.notify_one();
  deadline_cv_.notify_one();
}

void RunFileReader::ReaderLoop() {
  while (true) {
    std::shared_ptr<Pending> p;
    {
      MutexLock lock(mu_);
      while (!stopping_ && queue_.empty()) work_cv_.wait(lock.native());
      if (stopping_) return;
      p = std::move(queue_.front());
      queue_.pop_front();
    }
    if (p->answered.load()) continue;  // its deadline passed while it waited
    const Status status = p->job();
    p->Answer(status);
  }
}

void RunFileReader::DeadlineLoop() {
  const std::string message = "reading the run's files did not finish within " +
                              std::to_string(options_.deadline.count()) +
                              " ms (the disk under the run folders is slow or stuck); retry later";
  MutexLock lock(mu_);
  while (!stopping_) {
    // Drop answered jobs from the front; answer the expired ones.
    const auto now = std::chrono::steady_clock::now();
    std::vector<std::shared_ptr<Pending>> expired;
    while (!open_.empty() && (open_.front()->answered.load() || open_.front()->deadline <= now)) {
      if (!open_.front()->answered.load()) expired.push_back(open_.front());
      open_.pop_front();
    }
    if (!expired.empty()) {
      lock.native().unlock();
      for (const auto& p : expired) p->Answer(Status::Unavailable(message));
      lock.native().lock();
      continue;
    }
    if (open_.empty()) {
      deadline_cv_.wait(lock.native());
    } else {
      deadline_cv_.wait_until(lock.native(), open_.front()->deadline);
    }
  }
}

}  // namespace drum::server
