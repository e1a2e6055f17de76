#include "server/guard/stream_quota.h"

namespace drum::server {

void StreamQuota::Ticket::Release() {
  if (quota_ == nullptr) return;
  MutexLock lock(quota_->mu_);
  auto it = quota_->open_.find(client_);
  if (it != quota_->open_.end() && --it->second <= 0) quota_->open_.erase(it);
  quota_ = nullptr;
}

StatusOr<StreamQuota::Ticket> StreamQuota::Acquire(const std::string& client) {
  MutexLock lock(mu_);
  int64_t& n = open_[client];
  if (per_client_ > 0 && n >= per_client_) {
    if (n == 0) open_.erase(client);
    return Status::ResourceExhausted("too many open streams from " + client.substr(0, 200) + ": " +
                                     std::to_string(n) + " open, limit " +
                                     std::to_string(per_client_) + " (drumsimd " + setting_ + ")");
  }
  ++n;
  return Ticket(this, client);
}

int64_t StreamQuota::OpenStreams(const std::string& client) const {
  MutexLock lock(mu_);
  auto it = open_.find(client);
  return it == open_.end() ? 0 : it->second;
}

std::string StreamQuota::ClientOf(const grpc::CallbackServerContext& context,
                                  const std::string& user) {
  if (!user.empty()) return "user:" + user;
  std::string peer = context.peer();
  if (peer.rfind("unix:", 0) == 0) return "unix:";
  // "ipv4:127.0.0.1:5555" / "ipv6:[::1]:5555": drop the port.
  const size_t colon = peer.rfind(':');
  if (colon != std::string::npos && colon > peer.find(':')) peer.resize(colon);
  return peer;
}

}  // namespace drum::server
