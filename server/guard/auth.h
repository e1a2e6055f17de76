// Authentication and authorization of drumsimd's callers (docs/security.md).
//
// With `drumsimd --tokens FILE` every call must carry the metadata
// `authorization: Bearer <token>`; the token's SHA-256 is looked up in the
// TokenTable (the file holds `name role sha256hex` lines, never a token), which
// gives the caller's name and role. Without --tokens on a unix socket the
// caller is the peer's uid (SO_PEERCRED, UnixPeers): its login name, an admin
// if it is root or the daemon's user, else a user, so owners apply. Without
// --tokens on TCP every caller is an admin with the empty name.
//
// Roles, each including the one before:
//   reader  GetRun, ListRuns, WatchRun (and so export), GetSweep, ListSweeps,
//           WatchSweep, grpc.health.v1.Health
//   user    CreateRun, CreateSweep, CancelRun / CancelSweep of its own runs and
//           sweeps (the owner recorded at creation)
//   admin   CancelRun / CancelSweep of anyone's
//
// Failures are drum::Status: UNAUTHENTICATED (no, malformed or unknown token)
// and PERMISSION_DENIED (role too low, someone else's run); messages name the
// caller, its role, what was needed, and never echo the token.
//
// Ownership and thread-safety: a TokenTable is immutable after Parse/Load; an
// Authorizer holds the current one behind a mutex (Reload swaps it, on
// SIGHUP), so both are safe from any number of gRPC threads at once. The daemon owns the Authorizer
// and keeps it alive until the gRPC server has shut down; services hold a const pointer (null = no
// tokens).
#ifndef DRUM_SERVER_GUARD_AUTH_H_
#define DRUM_SERVER_GUARD_AUTH_H_

#include <grpcpp/grpcpp.h>
#include <sys/types.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"

namespace drum::server {

enum class Role { kReader = 0, kUser = 1, kAdmin = 2 };

// "reader", "user", "admin".
const char* RoleName(Role role);
// Inverse of RoleName (exact); INVALID_ARGUMENT naming the allowed roles.
StatusOr<Role> ParseRole(std::string_view name);

// What a call needs. kCancel needs role user; whether the caller may cancel a
// particular run or sweep is CheckOwner's decision once its owner is known.
enum class Permission { kRead, kSubmit, kCancel };

// Who is calling. Without --tokens: name "" and role admin.
struct Caller {
  std::string name;
  Role role = Role::kAdmin;
  std::string request_id =
      "";  // the call's x-request-id (server/guard/request_log_interceptor.h), for logs
};

// The SHA-256 of `data` as 64 lower-case hex digits (OpenSSL).
std::string Sha256Hex(std::string_view data);

// One line of the tokens file.
struct TokenEntry {
  std::string name;
  Role role = Role::kReader;
  std::array<unsigned char, 32> sha256{};
  int line = 0;  // in the file, for messages
};

// The parsed tokens file: at most one line per user and per hash.
class TokenTable {
 public:
  // Parses the file's text: per line `name role sha256hex` separated by blanks;
  // `#` starts a comment; blank lines are ignored. Names are 1-64 characters of
  // [A-Za-z0-9._@-]. INVALID_ARGUMENT "<source>:<line>: ..." for a bad line (field
  // count, name, role, hash), a user or hash given twice (naming both lines), or
  // a file without any token.
  static StatusOr<TokenTable> Parse(std::string_view text, const std::string& source);
  // Reads and parses `path`; INVALID_ARGUMENT naming --tokens and the file if it
  // cannot be read, is not a regular file, or is writable by its group or by
  // others (naming the mode, as ssh does: whoever can write it can make
  // themselves an admin).
  static StatusOr<TokenTable> Load(const std::string& path);

  // The entry whose hash is SHA-256(token), or null. Compares against every
  // entry in constant time (CRYPTO_memcmp), whether or not one matches.
  const TokenEntry* Find(std::string_view token) const;

  const std::vector<TokenEntry>& entries() const { return entries_; }

 private:
  std::vector<TokenEntry> entries_;
};

// The peers of a unix socket served without tokens: drumsimd accepts each
// connection itself, reads the peer's uid (SO_PEERCRED) and hands the
// connection to gRPC, whose calls then name it "fd:<descriptor>"
// (UnixPeerListener). Thread-safe.
class UnixPeers {
 public:
  void Set(int fd, uid_t uid);
  // The uid behind a call whose peer is `peer` ("fd:N"), or -1 if unknown.
  int64_t UidOf(const std::string& peer) const;

 private:
  mutable Mutex mu_;
  std::map<int, uid_t> uids_ ABSL_GUARDED_BY(mu_);
};

// The caller a unix peer's uid names: the login name of `uid` (else "uid-N"),
// role admin for root and for `daemon_uid`, else user (owners apply).
Caller CallerForUid(uid_t uid, uid_t daemon_uid);

// Accepts the connections of the unix socket `path` (created 0600 under the
// daemon's umask; the daemon then sets its mode) on a thread of its own and adds
// each to `server` as an insecure channel, recording the peer's uid in `peers`.
// Stop() (also the destructor) closes the socket and joins the thread; call it
// before the server is destroyed.
class UnixPeerListener {
 public:
  UnixPeerListener() = default;
  ~UnixPeerListener() { Stop(); }
  UnixPeerListener(const UnixPeerListener&) = delete;
  UnixPeerListener& operator=(const UnixPeerListener&) = delete;

  // Binds and listens (UNAVAILABLE naming the path and the error if it cannot).
  Status Bind(const std::string& path);
  // Starts accepting into `server`.
  void Start(grpc::Server* server, UnixPeers* peers);
  void Stop();

 private:
  int fd_ = -1;
  std::atomic<bool> stopping_{false};
  std::thread thread_;
};

class Authorizer {
 public:
  explicit Authorizer(TokenTable tokens)
      : tokens_(std::make_shared<const TokenTable>(std::move(tokens))) {}
  // No tokens: each caller is the uid of its unix peer (CallerForUid); a call
  // from an unknown peer is UNAUTHENTICATED. `peers` must outlive the Authorizer.
  Authorizer(const UnixPeers* peers, uid_t daemon_uid) : peers_(peers), daemon_uid_(daemon_uid) {}

  // Replaces the table with the one in `path` (drumsimd on SIGHUP). On any
  // error (TokenTable::Load's) the old table stays and the error is returned.
  // Calls in flight finish with the table they started with.
  Status Reload(const std::string& path);
  // The number of users in the current table.
  size_t users() const;

  // The caller of the call behind `context`, from its bearer token.
  // UNAUTHENTICATED if the metadata is missing, malformed or unknown.
  StatusOr<Caller> Authenticate(const grpc::ServerContextBase& context) const;

  // Authenticate, then PERMISSION_DENIED unless the caller's role allows
  // `needed`; `rpc` (e.g. "CreateRun") names the call in the message.
  StatusOr<Caller> Authorize(const grpc::ServerContextBase& context, Permission needed,
                             const char* rpc) const;

 private:
  std::shared_ptr<const TokenTable> tokens_snapshot() const;

  const UnixPeers* const peers_ = nullptr;  // set: callers by uid, no tokens
  const uid_t daemon_uid_ = 0;

  mutable Mutex mu_;
  std::shared_ptr<const TokenTable> tokens_ ABSL_GUARDED_BY(mu_);
};

// The caller of a call to a service holding `auth` (null: no --tokens, every
// caller is an admin named ""). The one entry point the services use.
StatusOr<Caller> AuthorizeCall(const Authorizer* auth, const grpc::ServerContextBase& context,
                               Permission needed, const char* rpc);

// OK if `caller` may cancel `what` (e.g. "run run-0123456789ab") owned by
// `owner`: admins always, users their own (same non-empty name). Else
// PERMISSION_DENIED naming the owner and the caller.
Status CheckOwner(const Caller& caller, const std::string& owner, const std::string& what);

}  // namespace drum::server

#endif  // DRUM_SERVER_GUARD_AUTH_H_
