// StreamQuota: how many server-streaming calls (WatchRun, WatchSweep, health
// Watch) one client may hold open at once. A stream takes a Ticket when it
// starts and gives it back when it ends (the Ticket's destructor); beyond the
// cap the call is RESOURCE_EXHAUSTED with a message naming the client, the
// limit and the daemon setting. A client is its authenticated user when the
// call carries one, else its peer address without the port (every connection
// from one host, or from the unix socket, counts together).
//
// Thread-safety: all methods are safe from any thread; a Ticket may be
// released on any thread.
#ifndef DRUM_SERVER_GUARD_STREAM_QUOTA_H_
#define DRUM_SERVER_GUARD_STREAM_QUOTA_H_

#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include "base/mutex.h"
#include "base/status.h"

namespace drum::server {

class StreamQuota {
 public:
  class Ticket {
   public:
    Ticket() = default;
    ~Ticket() { Release(); }
    Ticket(Ticket&& other) noexcept : quota_(other.quota_), client_(std::move(other.client_)) {
      other.quota_ = nullptr;
    }
    Ticket& operator=(Ticket&& other) noexcept {
      if (this != &other) {
        Release();
        quota_ = other.quota_;
        client_ = std::move(other.client_);
        other.quota_ = nullptr;
      }
      return *this;
    }
    Ticket(const Ticket&) = delete;
    Ticket& operator=(const Ticket&) = delete;

   private:
    friend class StreamQuota;
    Ticket(StreamQuota* quota, std::string client) : quota_(quota), client_(std::move(client)) {}
    void Release();
    StreamQuota* quota_ = nullptr;
    std::string client_;
  };

  // `per_client` <= 0: no cap. `setting` names the flag in messages.
  StreamQuota(int64_t per_client, std::string setting)
      : per_client_(per_client), setting_(std::move(setting)) {}

  StatusOr<Ticket> Acquire(const std::string& client);
  int64_t OpenStreams(const std::string& client) const;

  // The client key of a call: "user:<user>" for an authenticated caller
  // (`user` non-empty), else the peer without its port ("ipv4:127.0.0.1",
  // "ipv6:[::1]", "unix:").
  static std::string ClientOf(const grpc::CallbackServerContext& context,
                              const std::string& user = "");

 private:
  const int64_t per_client_;
  const std::string setting_;
  mutable Mutex mu_;
  std::map<std::string, int64_t> open_ ABSL_GUARDED_BY(mu_);
};

}  // namespace drum::server

#endif  // DRUM_SERVER_GUARD_STREAM_QUOTA_H_
