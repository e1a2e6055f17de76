#include "tests/server/test_util.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "client/drum_client.h"

namespace drum::server_test {

TempDir::TempDir() {
  const char* base = std::getenv("TMPDIR");
  std::string templ =
      std::string(base != nullptr && *base ? base : "/tmp") + "/drum_server_test.XXXXXX";
  std::vector<char> buf(templ.begin(), templ.end());
  buf.push_back('\0');
  if (mkdtemp(buf.data()) == nullptr) throw std::runtime_error("mkdtemp failed");
  path_ = buf.data();
}

TempDir::~TempDir() {
  std::error_code ec;
  std::filesystem::remove_all(path_, ec);
}

nlohmann::json TinyScene(double duration, double sample_interval) {
  nlohmann::json particles = nlohmann::json::array();
  for (double y : {-0.003, 0.0, 0.003}) {
    particles.push_back({{"position", {0.0, y, -0.02}}});
  }
  // Three grains are no bed: they slide on the wall, and would be "slipping"
  // (no Delta K_min); the service tests need a Delta K_min per run.
  return {{"particles", {{"explicit", particles}}},
          {"time", {{"duration", duration}, {"sample_interval", sample_interval}}},
          {"filling", {{"settle_max_time", 0.05}}},
          {"analysis", {{"slipping_ratio", 0.0}}}};
}

double Patience(double seconds) {
  const char* env = std::getenv("DRUM_TEST_PATIENCE");
  const double factor = env != nullptr && *env ? std::atof(env) : 4.0;
  return seconds * (factor > 0 ? factor : 4.0);
}

int FreePort() {
  int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  addr.sin_port = 0;
  if (fd < 0 || bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    throw std::runtime_error("cannot bind a loopback socket");
  }
  socklen_t len = sizeof(addr);
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  const int port = ntohs(addr.sin_port);
  close(fd);
  return port;
}

DaemonProcess::DaemonProcess(std::string dir, std::vector<std::string> extra_args)
    : dir_(std::move(dir)), extra_args_(std::move(extra_args)) {
  store_ = dir_ + "/drumsim.db";
}

DaemonProcess::~DaemonProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
}

void DaemonProcess::Start() {
  // The first start lets the kernel pick the port (no races between parallel
  // tests); restarts reuse it.
  const std::string port_file = dir_ + "/drumsimd.port";
  std::filesystem::remove(port_file);
  const bool unix_socket = listen_.rfind("unix:", 0) == 0;
  std::string listen = address_.empty() ? "127.0.0.1:0" : address_;
  if (!listen_.empty() && (address_.empty() || unix_socket)) listen = listen_;
  std::vector<std::string> args = {DRUMSIMD_PATH, "--listen",    listen,
                                   "--port-file", port_file,     "--store",
                                   store_,        "--bed-cache", dir_ + "/beds"};
  args.insert(args.end(), extra_args_.begin(), extra_args_.end());
  const std::string log = dir_ + "/drumsimd.log";
  pid_ = fork();
  if (pid_ == 0) {
    int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      dup2(fd, STDERR_FILENO);
      dup2(fd, STDOUT_FILENO);
    }
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < end) {
    std::ifstream in(port_file);
    int port = 0;
    if (in >> port && (port > 0 || unix_socket)) {
      address_ = unix_socket ? listen_ : "127.0.0.1:" + std::to_string(port);
      return;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

bool DaemonProcess::WaitServing(double seconds) {
  client::DrumClient::Options options = client_options_;
  options.server = address_;
  options.timeout_seconds = 1;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < end) {
    // A fresh channel per probe: a channel that was refused backs off (1 s, 1.6 s, ...).
    client::DrumClient client(options);
    auto status = client.CheckHealth();
    if (status.ok() && *status == grpc::health::v1::HealthCheckResponse::SERVING) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

void DaemonProcess::Signal(int sig) {
  if (pid_ > 0) kill(pid_, sig);
}

int DaemonProcess::Wait(double seconds) {
  if (pid_ <= 0) return -1;
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (true) {
    int status = 0;
    pid_t r = waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      pid_ = -1;
      if (WIFEXITED(status)) return WEXITSTATUS(status);
      if (WIFSIGNALED(status)) return 128 + WTERMSIG(status);
      return -1;
    }
    if (std::chrono::steady_clock::now() >= end) return -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

std::string DaemonProcess::Log() const {
  std::ifstream in(dir_ + "/drumsimd.log");
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

CommandResult RunCommand(const std::string& cmd) {
  CommandResult r;
  FILE* p = popen((cmd + " 2>&1").c_str(), "r");
  if (p == nullptr) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof(buf), p)) > 0) r.output.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

TestPki MakeTestPki(const TempDir& dir) {
  const std::string d = dir.File("pki");
  std::filesystem::create_directories(d);
  const std::string ec = "-newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
  std::ofstream(d + "/server.ext") << "subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                                   << "extendedKeyUsage=serverAuth\n";
  std::ofstream(d + "/client.ext") << "extendedKeyUsage=clientAuth\n";
  const std::vector<std::string> cmds = {
      "openssl req -x509 " + ec + " -keyout " + d + "/ca.key -out " + d +
          "/ca.crt -days 2 -subj /CN=test-ca",
      "openssl req -x509 " + ec + " -keyout " + d + "/other.key -out " + d +
          "/other.crt -days 2 -subj /CN=other-ca",
      "openssl req " + ec + " -keyout " + d + "/server.key -out " + d +
          "/server.csr -subj /CN=localhost",
      "openssl x509 -req -in " + d + "/server.csr -CA " + d + "/ca.crt -CAkey " + d +
          "/ca.key -CAcreateserial -out " + d + "/server.crt -days 2 -extfile " + d + "/server.ext",
      "cat " + d + "/server.crt " + d + "/ca.crt > " + d + "/chain.crt",
      "openssl req " + ec + " -keyout " + d + "/client.key -out " + d +
          "/client.csr -subj /CN=alice",
      "openssl x509 -req -in " + d + "/client.csr -CA " + d + "/ca.crt -CAkey " + d +
          "/ca.key -CAcreateserial -out " + d + "/client.crt -days 2 -extfile " + d + "/client.ext",
  };
  for (const std::string& c : cmds) {
    CommandResult r = RunCommand(c);
    EXPECT_EQ(r.code, 0) << c << "\n" << r.output;
  }
  TestPki pki;
  pki.ca = d + "/ca.crt";
  pki.server_cert = d + "/server.crt";
  pki.server_key = d + "/server.key";
  pki.server_chain = d + "/chain.crt";
  pki.client_cert = d + "/client.crt";
  pki.client_key = d + "/client.key";
  pki.other_ca = d + "/other.crt";
  return pki;
}

}  // namespace drum::server_test
