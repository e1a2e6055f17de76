#include "server/exec/worker_session.h"

#include <chrono>
#include <cstdio>
#include <random>
#include <utility>

namespace drum::server {

std::string NewWorkerSecret() {
  unsigned char bytes[16] = {0};
  std::FILE* f = std::fopen("/dev/urandom", "rb");
  size_t got = f != nullptr ? std::fread(bytes, 1, sizeof(bytes), f) : 0;
  if (f != nullptr) std::fclose(f);
  if (got != sizeof(bytes)) {
    // No /dev/urandom (a chroot): the OS's random_device is the fallback.
    std::random_device rd;
    for (unsigned char& b : bytes) b = static_cast<unsigned char>(rd());
  }
  static const char* const kHex = "0123456789abcdef";
  std::string out;
  for (unsigned char b : bytes) {
    out.push_back(kHex[b >> 4]);
    out.push_back(kHex[b & 15]);
  }
  return out;
}

WorkerSession::WorkerSession(std::string secret, RunAttempt* attempt,
                             drum::v1::WorkAssignment assignment)
    : secret_(std::move(secret)), attempt_(attempt), assignment_(std::move(assignment)) {}

bool WorkerSession::SecretMatches(const std::string& secret) const {
  if (secret.size() != secret_.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < secret.size(); ++i)
    diff |= static_cast<unsigned char>(secret[i] ^ secret_[i]);
  return diff == 0;
}

bool WorkerSession::Attach(Writer writer) {
  MutexLock lock(mu_);
  if (attached_ever_ || closed_) return false;
  if (on_attach_ && !on_attach_().ok()) return false;
  attached_ever_ = true;
  writer_ = std::move(writer);
  drum::v1::DaemonMessage m;
  *m.mutable_assignment() = assignment_;
  bool ok = writer_(m);
  if (ok && stop_.has_value()) {
    drum::v1::DaemonMessage stop;
    stop.mutable_stop()->set_checkpoint(*stop_);
    ok = writer_(stop);
  }
  return ok;
}

bool WorkerSession::Send(const drum::v1::DaemonMessage& message) {
  MutexLock lock(mu_);
  return writer_ && writer_(message);
}

void WorkerSession::SetResult(const drum::v1::WorkerResult& result) {
  MutexLock lock(mu_);
  if (!result_.has_value()) result_ = result;
}

bool WorkerSession::Feed(const std::function<void(RunAttempt*)>& fn) {
  MutexLock lock(feed_mu_);
  if (abandoned_) return false;
  fn(attempt_);
  return true;
}

void WorkerSession::Abandon() {
  MutexLock lock(feed_mu_);
  abandoned_ = true;
}

void WorkerSession::Detach() {
  {
    MutexLock lock(mu_);
    writer_ = nullptr;
  }
  cv_.notify_all();
}

void WorkerSession::RequestStop(bool checkpoint) {
  MutexLock lock(mu_);
  // A cancel wins over a checkpoint request: once the user cancelled, the
  // run ends whatever a drain would have wanted.
  stop_ = stop_.has_value() ? (*stop_ && checkpoint) : checkpoint;
  if (writer_) {
    drum::v1::DaemonMessage m;
    m.mutable_stop()->set_checkpoint(*stop_);
    writer_(m);
  }
}

std::optional<drum::v1::WorkerResult> WorkerSession::Close(double timeout_seconds) {
  MutexLock lock(mu_);
  closed_ = true;
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(timeout_seconds));
  while (writer_) {
    if (cv_.wait_until(lock.native(), deadline) == std::cv_status::timeout) break;
  }
  return result_;
}

bool WorkerSession::ever_attached() const {
  MutexLock lock(mu_);
  return attached_ever_;
}

bool WorkerSession::finished() const {
  MutexLock lock(mu_);
  return attached_ever_ && !writer_;
}

bool WorkerSession::has_result() const {
  MutexLock lock(mu_);
  return result_.has_value();
}

void WorkerSessions::Add(const std::shared_ptr<WorkerSession>& session) {
  MutexLock lock(mu_);
  sessions_[session->run_id()] = session;
}

void WorkerSessions::Remove(const std::string& run_id) {
  MutexLock lock(mu_);
  sessions_.erase(run_id);
}

std::shared_ptr<WorkerSession> WorkerSessions::Find(const std::string& run_id) const {
  MutexLock lock(mu_);
  auto it = sessions_.find(run_id);
  return it == sessions_.end() ? nullptr : it->second;
}

}  // namespace drum::server
