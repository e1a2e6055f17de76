#include "server/guard/auth.h"

#include <fcntl.h>
#include <grpcpp/server_posix.h>
#include <openssl/crypto.h>
#include <openssl/sha.h>
#include <pwd.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/un.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>

namespace drum::server {

namespace {

constexpr size_t kMaxNameLength = 64;

bool ValidName(std::string_view name) {
  if (name.empty() || name.size() > kMaxNameLength) return false;
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '@' ||
          c == '-')) {
      return false;
    }
  }
  return true;
}

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

std::array<unsigned char, 32> Sha256(std::string_view data) {
  std::array<unsigned char, 32> out{};
  SHA256(reinterpret_cast<const unsigned char*>(data.data()), data.size(), out.data());
  return out;
}

// Splits on blanks (spaces, tabs).
std::vector<std::string_view> Fields(std::string_view line) {
  std::vector<std::string_view> out;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
    if (j > i) out.push_back(line.substr(i, j - i));
    i = j;
  }
  return out;
}

bool RoleAllows(Role role, Permission needed) {
  switch (needed) {
    case Permission::kRead:
      return true;
    case Permission::kSubmit:
    case Permission::kCancel:
      return role == Role::kUser || role == Role::kAdmin;
  }
  return false;
}

const char* NeededRoles(Permission needed) {
  return needed == Permission::kRead ? "reader, user or admin" : "user or admin";
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kReader:
      return "reader";
    case Role::kUser:
      return "user";
    case Role::kAdmin:
      return "admin";
  }
  return "unknown";
}

StatusOr<Role> ParseRole(std::string_view name) {
  for (Role r : {Role::kReader, Role::kUser, Role::kAdmin}) {
    if (name == RoleName(r)) return r;
  }
  return Status::InvalidArgument("role \"" + std::string(name.substr(0, 64)) +
                                 "\" is not one of reader, user, admin");
}

std::string Sha256Hex(std::string_view data) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (unsigned char b : Sha256(data)) {
    out += kHex[b >> 4];
    out += kHex[b & 0xf];
  }
  return out;
}

StatusOr<TokenTable> TokenTable::Parse(std::string_view text, const std::string& source) {
  TokenTable table;
  std::map<std::string, int, std::less<>> name_line;
  int line_no = 0;
  size_t pos = 0;
  while (pos <= text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (const size_t hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const std::vector<std::string_view> f = Fields(line);
    if (f.empty()) continue;
    const std::string where = source + ":" + std::to_string(line_no) + ": ";
    if (f.size() != 3) {
      return Status::InvalidArgument(where + "expected 3 fields \"name role sha256hex\", got " +
                                     std::to_string(f.size()));
    }
    TokenEntry entry;
    entry.line = line_no;
    if (!ValidName(f[0])) {
      return Status::InvalidArgument(where + "user name \"" + std::string(f[0].substr(0, 80)) +
                                     "\" must be 1-64 characters of A-Z a-z 0-9 . _ @ -");
    }
    entry.name = std::string(f[0]);
    StatusOr<Role> role = ParseRole(f[1]);
    if (!role.ok()) return Status::InvalidArgument(where + role.status().message());
    entry.role = *role;
    const std::string_view hex = f[2];
    bool ok = hex.size() == 64;
    for (size_t i = 0; ok && i < 32; ++i) {
      const int hi = HexValue(hex[2 * i]), lo = HexValue(hex[2 * i + 1]);
      if (hi < 0 || lo < 0)
        ok = false;
      else
        entry.sha256[i] = static_cast<unsigned char>(hi << 4 | lo);
    }
    if (!ok) {
      // Never echo the field: it might be a token pasted by mistake.
      return Status::InvalidArgument(
          where + "the third field must be the token's SHA-256 as 64 hex digits (got " +
          std::to_string(hex.size()) +
          " characters); the file holds hashes, never tokens: `drumsim token create` prints the "
          "line");
    }
    if (auto it = name_line.find(entry.name); it != name_line.end()) {
      return Status::InvalidArgument(where + "user " + entry.name +
                                     " already has a token on line " + std::to_string(it->second) +
                                     "; one line per user");
    }
    for (const TokenEntry& other : table.entries_) {
      if (other.sha256 == entry.sha256) {
        return Status::InvalidArgument(where + "the same token hash as line " +
                                       std::to_string(other.line) + " (user " + other.name + ")");
      }
    }
    name_line.emplace(entry.name, line_no);
    table.entries_.push_back(std::move(entry));
  }
  if (table.entries_.empty()) {
    return Status::InvalidArgument(source +
                                   ": no tokens (every call would be refused); add lines "
                                   "from `drumsim token create`");
  }
  return table;
}

StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return Status::InvalidArgument("--tokens " + path + ": cannot read the file");
  struct stat st {};
  std::string text;
  Status read_status;
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    read_status = Status::InvalidArgument("--tokens " + path + ": not a regular file");
  } else if ((st.st_mode & 022) != 0) {
    // As ssh does for authorized_keys: whoever may write the file may make
    // themselves an admin.
    char mode[8];
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777));
    read_status = Status::InvalidArgument(
        "--tokens " + path + ": bad permissions: mode " + mode + " lets " +
        ((st.st_mode & 020) != 0 && (st.st_mode & 002) != 0 ? "group and others"
         : (st.st_mode & 020) != 0                          ? "its group"
                                                            : "others") +
        " write it, and whoever writes it can make themselves an admin; chmod go-w " + path +
        " (0640 root:drumsim, docs/security.md)");
  } else {
    char buf[4096];
    for (;;) {
      const ssize_t n = ::read(fd, buf, sizeof(buf));
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) {
        read_status = Status::InvalidArgument("--tokens " + path +
                                              ": cannot read the file: " + std::strerror(errno));
      }
      if (n <= 0) break;
      text.append(buf, static_cast<size_t>(n));
    }
  }
  ::close(fd);
  if (!read_status.ok()) return read_status;
  StatusOr<TokenTable> table = Parse(text, path);
  if (!table.ok()) return Status::InvalidArgument("--tokens " + table.status().message());
  return table;
}

const TokenEntry* TokenTable::Find(std::string_view token) const {
  const std::array<unsigned char, 32> h = Sha256(token);
  const TokenEntry* found = nullptr;
  for (const TokenEntry& e : entries_) {
    // Every entry is compared, in constant time per entry.
    const bool equal = CRYPTO_memcmp(e.sha256.data(), h.data(), h.size()) == 0;
    if (equal) found = &e;
  }
  return found;
}

void UnixPeers::Set(int fd, uid_t uid) {
  MutexLock lock(mu_);
  uids_[fd] = uid;
}

int64_t UnixPeers::UidOf(const std::string& peer) const {
  if (peer.rfind("fd:", 0) != 0) return -1;
  char* end = nullptr;
  const long fd = std::strtol(peer.c_str() + 3, &end, 10);
  if (end == peer.c_str() + 3 || *end != '\0') return -1;
  MutexLock lock(mu_);
  auto it = uids_.find(static_cast<int>(fd));
  return it == uids_.end() ? -1 : static_cast<int64_t>(it->second);
}

Caller CallerForUid(uid_t uid, uid_t daemon_uid) {
  Caller caller;
  std::vector<char> buf(16384);
  struct passwd pw {};
  struct passwd* found = nullptr;
  if (::getpwuid_r(uid, &pw, buf.data(), buf.size(), &found) == 0 && found != nullptr &&
      ValidName(found->pw_name)) {
    caller.name = found->pw_name;
  } else {
    caller.name = "uid-" + std::to_string(uid);
  }
  caller.role = uid == 0 || uid == daemon_uid ? Role::kAdmin : Role::kUser;
  return caller;
}

Status UnixPeerListener::Bind(const std::string& path) {
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (path.size() >= sizeof(addr.sun_path)) {
    return Status::Unavailable("unix socket path " + path + " is too long");
  }
  std::memcpy(addr.sun_path, path.c_str(), path.size() + 1);
  struct stat st {};
  if (::lstat(path.c_str(), &st) == 0 && S_ISSOCK(st.st_mode)) ::unlink(path.c_str());  // stale
  fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0 || ::bind(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::listen(fd_, 128) != 0) {
    const int err = errno;
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
    return Status::Unavailable("cannot listen on unix:" + path + ": " + std::strerror(err));
  }
  return Status::Ok();
}

void UnixPeerListener::Start(grpc::Server* server, UnixPeers* peers) {
  thread_ = std::thread([this, server, peers] {
    while (!stopping_.load()) {
      const int fd = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
      if (fd < 0) {
        if (stopping_.load()) break;
        if (errno != EINTR && errno != ECONNABORTED) {
          std::this_thread::sleep_for(std::chrono::milliseconds(10));  // EMFILE and the like
        }
        continue;
      }
      struct ucred cred {};
      socklen_t len = sizeof(cred);
      if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &len) != 0) {
        ::close(fd);
        continue;
      }
      // Recorded before gRPC sees the descriptor, so every call on it finds its uid.
      peers->Set(fd, cred.uid);
      grpc::AddInsecureChannelFromFd(server, fd);
    }
  });
}

void UnixPeerListener::Stop() {
  if (stopping_.exchange(true)) return;
  if (fd_ >= 0) ::shutdown(fd_, SHUT_RDWR);  // wakes accept4
  if (thread_.joinable()) thread_.join();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

StatusOr<Caller> Authorizer::Authenticate(const grpc::ServerContextBase& context) const {
  if (peers_ != nullptr) {
    const int64_t uid = peers_->UidOf(context.peer());
    if (uid < 0) {
      return Status::Unauthenticated("cannot tell who is calling (peer " + context.peer() +
                                     "): this drumsimd names its callers by their unix uid");
    }
    return CallerForUid(static_cast<uid_t>(uid), daemon_uid_);
  }
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return Status::Unauthenticated(
        "this drumsimd requires a bearer token and the call carried none: pass drumsim --token "
        "or set DRUMSIM_TOKEN (or the token file ~/.config/drumsim/token); tokens need TLS "
        "(--ca) or a unix: socket");
  }
  const std::string_view value(it->second.data(), it->second.size());
  constexpr std::string_view kBearer = "Bearer ";
  if (value.size() <= kBearer.size() ||
      !std::equal(kBearer.begin(), kBearer.end(), value.begin(), [](char a, char b) {
        return std::tolower(static_cast<unsigned char>(a)) ==
               std::tolower(static_cast<unsigned char>(b));
      })) {
    return Status::Unauthenticated("the authorization metadata must be \"Bearer <token>\"");
  }
  const std::shared_ptr<const TokenTable> tokens = tokens_snapshot();
  const TokenEntry* entry = tokens->Find(value.substr(kBearer.size()));
  if (entry == nullptr) {
    return Status::Unauthenticated(
        "the bearer token is not valid (unknown to this drumsimd's --tokens file)");
  }
  return Caller{entry->name, entry->role};
}

std::shared_ptr<const TokenTable> Authorizer::tokens_snapshot() const {
  MutexLock lock(mu_);
  return tokens_;
}

Status Authorizer::Reload(const std::string& path) {
  StatusOr<TokenTable> table = TokenTable::Load(path);
  if (!table.ok()) return table.status();
  auto fresh = std::make_shared<const TokenTable>(std::move(*table));
  MutexLock lock(mu_);
  tokens_ = std::move(fresh);
  return Status::Ok();
}

size_t Authorizer::users() const {
  return peers_ != nullptr ? 0 : tokens_snapshot()->entries().size();
}

StatusOr<Caller> Authorizer::Authorize(const grpc::ServerContextBase& context, Permission needed,
                                       const char* rpc) const {
  StatusOr<Caller> caller = Authenticate(context);
  if (!caller.ok()) return caller;
  if (!RoleAllows(caller->role, needed)) {
    return Status::PermissionDenied(std::string(rpc) + " needs role " + NeededRoles(needed) + "; " +
                                    caller->name + " has role " + RoleName(caller->role));
  }
  return caller;
}

StatusOr<Caller> AuthorizeCall(const Authorizer* auth, const grpc::ServerContextBase& context,
                               Permission needed, const char* rpc) {
  if (auth == nullptr) return Caller{};
  StatusOr<Caller> caller = auth->Authorize(context, needed, rpc);
  // The log names the peer, never the token.
  if (!caller.ok())
    spdlog::warn("{} refused for {}: {}", rpc, context.peer(), caller.status().ToString());
  return caller;
}

Status CheckOwner(const Caller& caller, const std::string& owner, const std::string& what) {
  if (caller.role == Role::kAdmin) return Status::Ok();
  if (caller.role == Role::kUser && !caller.name.empty() && caller.name == owner) {
    return Status::Ok();
  }
  Status denied = Status::PermissionDenied(
      what + " is owned by " +
      (owner.empty() ? std::string("nobody (created without tokens)") : owner) + "; " +
      caller.name + " (role " + RoleName(caller.role) +
      ") may cancel only its own runs and sweeps (an admin may cancel any)");
  spdlog::warn("cancel refused: {}", denied.message());
  return denied;
}

}  // namespace drum::server
