#include "server/daemon/daemon_setup.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <system_error>

namespace drum::server {

namespace {

// The whole of a PEM file; false if it cannot be read or is empty.
bool ReadPem(const std::string& path, std::string* out) {
  std::ifstream in(path);
  if (!in) return false;
  std::stringstream text;
  text << in.rdbuf();
  *out = text.str();
  return !out->empty();
}

}  // namespace

sigset_t DrainSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGHUP);
  return set;
}

void ReloadTokens(const DaemonConfig& config, Authorizer* auth) {
  if (auth == nullptr || config.tokens.empty()) {
    spdlog::info("SIGHUP received: no --tokens, nothing to reload");
    return;
  }
  const Status s = auth->Reload(config.tokens);
  if (s.ok()) {
    spdlog::info("SIGHUP received: reloaded {}: {} users", config.tokens, auth->users());
  } else {
    spdlog::error("SIGHUP received: kept the previous tokens: {}", s.message());
  }
}

void RemoveStaleCheckpoints(storage::RunStore* store, const std::string& dir) {
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::filesystem::path& p = entry.path();
    if (p.extension() != ".ckpt" && p.extension() != ".tmp") continue;
    const std::string id =
        p.stem().extension() == ".ckpt" ? p.stem().stem().string() : p.stem().string();
    StatusOr<storage::RunRecord> run = store->GetRun(id);
    if (p.extension() == ".ckpt" && run.ok() && run->state == storage::RunState::kQueued) continue;
    std::error_code rm;
    std::filesystem::remove(p, rm);
    spdlog::info("removed stale checkpoint {}", p.string());
  }
}

std::string SelfExecutable() {
  std::error_code ec;
  std::filesystem::path p = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.string();
}

Status CheckStoreWritable(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) {
    char mode[8];
    std::snprintf(mode, sizeof(mode), "%04o", static_cast<unsigned>(st.st_mode & 07777));
    if ((st.st_mode & S_IWUSR) == 0) {
      return Status::FailedPrecondition("store is read-only: " + path + " has mode " + mode +
                                        "; drumsimd writes its store (chmod u+w to serve it)");
    }
    if (::access(path.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
      return Status::FailedPrecondition("store is read-only: " + path + ": " +
                                        std::strerror(errno));
    }
  }
  const std::filesystem::path dir = std::filesystem::path(path).parent_path();
  const std::string dir_name = dir.empty() ? "." : dir.string();
  if (::access(dir_name.c_str(), W_OK) != 0 && (errno == EROFS || errno == EACCES)) {
    return Status::FailedPrecondition("store is read-only: its directory " + dir_name +
                                      " is not writable (" + std::strerror(errno) +
                                      "); drumsimd needs it for the -wal, -shm and lock files");
  }
  return Status::Ok();
}

int SetUpCallers(const DaemonConfig& config, std::shared_ptr<grpc::ServerCredentials>* credentials,
                 std::unique_ptr<Authorizer>* auth) {
  if (!config.tokens.empty()) {
    StatusOr<TokenTable> tokens = TokenTable::Load(config.tokens);
    if (!tokens.ok()) {
      spdlog::critical("{}", tokens.status().message());
      return 2;
    }
    spdlog::info("bearer tokens required: {} users from {}", tokens->entries().size(),
                 config.tokens);
    *auth = std::make_unique<Authorizer>(std::move(*tokens));
  }
  if (IsUnixAddress(config.listen)) {
    *credentials = grpc::experimental::LocalServerCredentials(UDS);
  } else if (!config.tls_cert.empty()) {
    grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
    if (!ReadPem(config.tls_key, &pair.private_key)) {
      spdlog::critical("--tls-key {}: cannot read the file", config.tls_key);
      return 2;
    }
    if (!ReadPem(config.tls_cert, &pair.cert_chain)) {
      spdlog::critical("--tls-cert {}: cannot read the file", config.tls_cert);
      return 2;
    }
    grpc::SslServerCredentialsOptions options(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
    if (!config.tls_client_ca.empty()) {
      if (!ReadPem(config.tls_client_ca, &options.pem_root_certs)) {
        spdlog::critical("--tls-client-ca {}: cannot read the file", config.tls_client_ca);
        return 2;
      }
      options.client_certificate_request =
          GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    options.pem_key_cert_pairs.push_back(std::move(pair));
    *credentials = grpc::SslServerCredentials(options);
    spdlog::info("TLS with {}{}", config.tls_cert,
                 config.tls_client_ca.empty()
                     ? ""
                     : ", client certificates required (" + config.tls_client_ca + ")");
  } else {
    *credentials = grpc::InsecureServerCredentials();
  }
  if (config.insecure && !IsLoopbackAddress(config.listen) &&
      (config.tls_cert.empty() || config.tokens.empty())) {
    spdlog::warn(
        "--insecure: listening on {} without {}: anyone who can reach this address can "
        "submit, read and cancel runs (docs/security.md)",
        config.listen,
        config.tls_cert.empty() && config.tokens.empty() ? "TLS or tokens"
        : config.tls_cert.empty() ? "TLS (tokens cross the network in the clear)"
                                  : "tokens");
  }
  return 0;
}

Status CopyPrivateFile(const std::string& from, const std::string& to) {
  std::ifstream in(from, std::ios::binary);
  if (!in) return Status::NotFound("cannot read " + from);
  std::stringstream text;
  text << in.rdbuf();
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(to).parent_path(), ec);
  const std::string tmp = to + ".tmp";
  std::filesystem::remove(tmp, ec);
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL, 0600);
  if (fd < 0) return Status::Internal("cannot create " + tmp);
  const std::string bytes = text.str();
  const bool written =
      ::write(fd, bytes.data(), bytes.size()) == static_cast<ssize_t>(bytes.size());
  ::close(fd);
  if (!written || std::rename(tmp.c_str(), to.c_str()) != 0) {
    return Status::Internal("cannot write " + to);
  }
  return Status::Ok();
}

void LogRequeueReport(const storage::RequeueReport& report, int max_interruptions) {
  for (const std::string& id : report.requeued) {
    spdlog::info(
        "run {} QUEUED (requeued: the daemon stopped while it ran; it continues from its last "
        "checkpoint, if any, else from the beginning)",
        id);
  }
  for (const std::string& id : report.cancelled) {
    spdlog::info("run {} CANCELLED (its cancel was requested before the daemon stopped)", id);
  }
  for (const std::string& id : report.failed) {
    spdlog::warn("run {} FAILED: the daemon stopped {} times while it ran (--max-interruptions)",
                 id, max_interruptions);
  }
}

}  // namespace drum::server
