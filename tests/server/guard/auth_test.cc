// Over 600 lines: the tokens parser, the listen rules and every role against
// every RPC share one daemon fixture; splitting would repeat it.
// Callers are known (docs/security.md): the tokens file parser and the listen
// rules in-process, then the real drumsimd (DRUMSIMD_PATH) with --tokens on a
// unix socket (every role against every RPC), TLS and mutual TLS with
// certificates made by the openssl command line at test time, the socket's
// mode, the store / WAL / checkpoint file modes, one daemon per store, and the
// refusal of a non-loopback listener without TLS and tokens.
#include "server/guard/auth.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "server/daemon/daemon_config.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using server::Role;
using server::TokenTable;

mode_t ModeOf(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return 0;
  return st.st_mode;
}

std::string Hex64(char c) { return std::string(64, c); }

// ---- The tokens file (server/guard/auth.h) ----

TEST(AuthTokenTableTest, ParsesLinesCommentsAndFindsByHash) {
  const std::string text = "# lab tokens\n\nalice user " + server::Sha256Hex("dst_a") +
                           "  # Alice\nrita\treader " + server::Sha256Hex("dst_r") + "\r\n" +
                           "ada admin " + server::Sha256Hex("dst_x") + "\n";
  StatusOr<TokenTable> t = TokenTable::Parse(text, "tokens");
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->entries().size(), 3u);
  const server::TokenEntry* alice = t->Find("dst_a");
  ASSERT_NE(alice, nullptr);
  EXPECT_EQ(alice->name, "alice");
  EXPECT_EQ(alice->role, Role::kUser);
  EXPECT_EQ(alice->line, 3);
  ASSERT_NE(t->Find("dst_r"), nullptr);
  EXPECT_EQ(t->Find("dst_r")->role, Role::kReader);
  EXPECT_EQ(t->Find("dst_x")->role, Role::kAdmin);
  EXPECT_EQ(t->Find("dst_b"), nullptr);
  EXPECT_EQ(t->Find(""), nullptr);
  EXPECT_EQ(t->Find(server::Sha256Hex("dst_a")), nullptr);  // the hash is not a token
}

TEST(AuthTokenTableTest, Sha256MatchesTheKnownVector) {
  EXPECT_EQ(server::Sha256Hex("abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(AuthTokenTableTest, BadLinesNameTheFileAndLine) {
  auto error = [](const std::string& text) {
    StatusOr<TokenTable> t = TokenTable::Parse(text, "/etc/drumsim/tokens");
    EXPECT_FALSE(t.ok());
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument);
    return t.status().message();
  };
  EXPECT_EQ(error("# x\nalice superuser " + Hex64('a') + "\n"),
            "/etc/drumsim/tokens:2: role \"superuser\" is not one of reader, user, admin");
  const std::string bad_hash = error("alice user 1234\n");
  EXPECT_EQ(bad_hash.rfind("/etc/drumsim/tokens:1: the third field must be the token's SHA-256 as "
                           "64 hex digits (got 4 characters)",
                           0),
            0u)
      << bad_hash;
  EXPECT_NE(error("alice user " + std::string(63, 'a') + "g\n").find(":1: the third field"),
            std::string::npos);
  const std::string pasted = error("alice user dst_secretsecretsecret\n");
  EXPECT_EQ(pasted.find("dst_secret"), std::string::npos)
      << "a pasted token must not be echoed: " << pasted;
  EXPECT_EQ(error("alice user " + Hex64('a') + "\n\nalice admin " + Hex64('b') + "\n"),
            "/etc/drumsim/tokens:3: user alice already has a token on line 1; one line per user");
  EXPECT_EQ(error("alice user " + Hex64('a') + "\nbob user " + Hex64('A') + "\n"),
            "/etc/drumsim/tokens:2: the same token hash as line 1 (user alice)");
  EXPECT_EQ(error("alice user\n"),
            "/etc/drumsim/tokens:1: expected 3 fields \"name role sha256hex\", got 2");
  EXPECT_NE(error("al/ice user " + Hex64('a') + "\n").find(":1: user name \"al/ice\""),
            std::string::npos);
  EXPECT_NE(error("# only comments\n\n").find("no tokens"), std::string::npos);
  StatusOr<TokenTable> missing = TokenTable::Load("/nonexistent/tokens");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().message(), "--tokens /nonexistent/tokens: cannot read the file");
}

TEST(AuthTokenTableTest, OwnershipRules) {
  const server::Caller alice{"alice", Role::kUser}, ada{"ada", Role::kAdmin},
      rita{"rita", Role::kReader};
  EXPECT_TRUE(server::CheckOwner(alice, "alice", "run r").ok());
  EXPECT_TRUE(server::CheckOwner(ada, "bob", "run r").ok());
  const Status other = server::CheckOwner(alice, "bob", "run run-1");
  EXPECT_EQ(other.code(), StatusCode::kPermissionDenied);
  EXPECT_NE(other.message().find("run run-1 is owned by bob; alice (role user)"), std::string::npos)
      << other.message();
  EXPECT_EQ(server::CheckOwner(alice, "", "run r").code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(server::CheckOwner(rita, "rita", "run r").code(), StatusCode::kPermissionDenied);
}

// ---- Listen rules and config keys (server/daemon/daemon_config.h) ----

TEST(AuthConfigTest, LoopbackAddresses) {
  for (const char* a :
       {"127.0.0.1:50051", "127.1.2.3:0", "localhost:1", "[::1]:50051", "unix:/tmp/x.sock"}) {
    EXPECT_TRUE(server::IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", ":50051", "10.0.0.1:50051", "drum.lab:50051",
                        "128.0.0.1:1"}) {
    EXPECT_FALSE(server::IsLoopbackAddress(a)) << a;
  }
}

TEST(AuthConfigTest, FlagsAndKeysAndTheirRules) {
  auto parse = [](std::vector<std::string> args) {
    args.insert(args.begin(), "drumsimd");
    return server::ParseDaemonArgs(args);
  };
  server::DaemonArgs ok = parse({"--listen", "0.0.0.0:50051", "--tls-cert", "c.pem", "--tls-key",
                                 "k.pem", "--tls-client-ca", "ca.pem", "--tokens", "t"});
  ASSERT_FALSE(ok.exit_now) << ok.message;
  EXPECT_EQ(ok.config.tls_cert, "c.pem");
  EXPECT_EQ(ok.config.tls_key, "k.pem");
  EXPECT_EQ(ok.config.tls_client_ca, "ca.pem");
  EXPECT_EQ(ok.config.tokens, "t");
  EXPECT_FALSE(ok.config.insecure);
  const std::string toml = server::ConfigToToml(ok.config);
  EXPECT_NE(toml.find("\ntls-client-ca = \"ca.pem\"\n"), std::string::npos) << toml;
  EXPECT_NE(toml.find("\ntokens = \"t\"\n"), std::string::npos) << toml;

  auto refused = [&](std::vector<std::string> args) {
    server::DaemonArgs a = parse(std::move(args));
    EXPECT_TRUE(a.exit_now);
    EXPECT_EQ(a.exit_code, 2);
    return a.message;
  };
  EXPECT_NE(
      refused({"--listen", "0.0.0.0:50051"}).find("listen 0.0.0.0:50051: not a loopback address"),
      std::string::npos);
  EXPECT_NE(refused({"--listen", "0.0.0.0:50051", "--tls-cert", "c", "--tls-key", "k"})
                .find("not a loopback"),
            std::string::npos);
  EXPECT_FALSE(parse({"--listen", "0.0.0.0:50051", "--insecure"}).exit_now);
  EXPECT_NE(refused({"--tokens", "t"})
                .find("tokens: gRPC sends bearer tokens only over TLS or a unix socket"),
            std::string::npos);
  EXPECT_FALSE(parse({"--listen", "unix:/tmp/d.sock", "--tokens", "t"}).exit_now);
  EXPECT_NE(refused({"--tls-cert", "c"}).find("give both"), std::string::npos);
  EXPECT_NE(refused({"--tls-client-ca", "ca"}).find("tls_client_ca: needs --tls-cert"),
            std::string::npos);
  EXPECT_NE(refused({"--listen", "unix:/tmp/d.sock", "--tls-cert", "c", "--tls-key", "k"})
                .find("unix socket"),
            std::string::npos);
  EXPECT_NE(refused({"--listen", "unix:"}).find("needs a socket path"), std::string::npos);
  EXPECT_EQ(parse({"--insecure=maybe"}).exit_code, 2);
}

// ---- The real daemon ----

class AuthTest : public ::testing::Test {
 protected:
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }

  // `drumsim token create` for each user (the CLI makes the tokens and lines);
  // writes the tokens file and keeps the tokens by user name.
  std::string MakeTokens(const std::map<std::string, std::string>& roles) {
    std::string file;
    for (const auto& [user, role] : roles) {
      CommandResult r = RunCommand(std::string(DRUMSIM_PATH) + " token create --user " + user +
                                   " --role " + role);
      EXPECT_EQ(r.code, 0) << r.output;
      std::istringstream lines(r.output);
      std::string token, line;
      std::getline(lines, token);
      std::getline(lines, line);
      EXPECT_EQ(token.rfind("dst_", 0), 0u) << r.output;
      EXPECT_EQ(token.size(), 4u + 43u) << token;
      EXPECT_EQ(line, user + " " + role + " " + server::Sha256Hex(token));
      tokens_[user] = token;
      file += line + "\n";
    }
    const std::string path = dir_.File("tokens");
    std::ofstream(path) << "# made by drumsim token create\n" << file;
    return path;
  }

  void StartDaemon(std::vector<std::string> args, const std::string& listen,
                   DrumClient::Options probe) {
    daemon_ = std::make_unique<DaemonProcess>(dir_.path(), std::move(args));
    if (!listen.empty()) daemon_->set_listen(listen);
    daemon_->set_client_options(probe);
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }

  DrumClient::Options As(const std::string& user) const {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = 10;
    if (!user.empty()) o.token = tokens_.at(user);
    return o;
  }

  static drum::v1::CreateRunRequest RunRequest(double duration = 60) {
    drum::v1::CreateRunRequest r;
    r.set_scene_json(TinyScene(duration, 0.01).dump());
    return r;
  }
  static drum::v1::CreateSweepRequest SweepRequest() {
    drum::v1::CreateSweepRequest r;
    r.set_scene_json(TinyScene(60, 0.01).dump());
    drum::v1::Forcing* f = r.add_forcings();
    f->set_amplitude(0);
    f->set_frequency(120);
    r.add_omega_rpm(2);
    r.add_omega_rpm(4);
    return r;
  }

  // The status of a stored_only WatchRun (what `drumsim export` does).
  static Status Export(DrumClient& c, const std::string& id) {
    drum::v1::WatchRunRequest w;
    w.set_run_id(id);
    w.set_stored_only(true);
    return c
        .WatchRun(
            w, [](const drum::v1::WatchRunResponse&) { return true; }, 10)
        .status();
  }
  static Status WatchSweepBriefly(DrumClient& c, const std::string& id) {
    StatusOr<drum::v1::Sweep> s = c.WatchSweep(
        id, [](const drum::v1::WatchSweepResponse&) { return false; }, 10);
    // Stopped by the handler after the first message: kCancelled means it was served.
    return s.ok() || s.status().code() == StatusCode::kCancelled ? Status::Ok() : s.status();
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
  std::map<std::string, std::string> tokens_;
};

// Every role against every RPC, over the unix socket with --tokens.
TEST_F(AuthTest, EveryRoleAgainstEveryRpc) {
  const std::string tokens =
      MakeTokens({{"alice", "user"}, {"bob", "user"}, {"rita", "reader"}, {"ada", "admin"}});
  tokens_["nobody"] = "";
  const std::string sock = dir_.File("d.sock");
  DrumClient::Options probe;
  probe.token = tokens_.at("rita");  // health needs at least reader
  StartDaemon({"--workers", "1", "--tokens", tokens, "--no-reuse-results"}, "unix:" + sock, probe);

  DrumClient alice(As("alice")), bob(As("bob")), rita(As("rita")), ada(As("ada"));

  // user: submits runs and sweeps it owns.
  StatusOr<drum::v1::Run> a1 = alice.CreateRun(RunRequest());
  ASSERT_TRUE(a1.ok()) << a1.status().ToString();
  EXPECT_EQ(a1->owner(), "alice");
  StatusOr<drum::v1::Run> a2 = alice.CreateRun(RunRequest());
  StatusOr<drum::v1::Run> b1 = bob.CreateRun(RunRequest());
  StatusOr<drum::v1::Run> b2 = bob.CreateRun(RunRequest());
  ASSERT_TRUE(a2.ok() && b1.ok() && b2.ok());
  EXPECT_EQ(b1->owner(), "bob");
  StatusOr<drum::v1::Sweep> as = alice.CreateSweep(SweepRequest());
  ASSERT_TRUE(as.ok()) << as.status().ToString();
  EXPECT_EQ(as->owner(), "alice");
  StatusOr<drum::v1::Sweep> bs = bob.CreateSweep(SweepRequest());
  ASSERT_TRUE(bs.ok()) << bs.status().ToString();
  ASSERT_EQ(as->points_size(), 2);
  StatusOr<drum::v1::Run> point = rita.GetRun(as->points(0).run_id());
  ASSERT_TRUE(point.ok());
  EXPECT_EQ(point->owner(), "alice");  // a point has its sweep's owner

  // reader: every read, nothing else.
  StatusOr<drum::v1::Run> got = rita.GetRun(a1->id());
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  EXPECT_EQ(got->owner(), "alice");
  StatusOr<drum::v1::ListRunsResponse> listed = rita.ListRuns({});
  ASSERT_TRUE(listed.ok());
  EXPECT_EQ(listed->runs_size(), 8);  // 4 runs + 2 x 2 sweep points
  EXPECT_TRUE(Export(rita, a1->id()).ok());
  EXPECT_TRUE(rita.GetSweep(as->id()).ok());
  EXPECT_TRUE(rita.ListSweeps({}).ok());
  EXPECT_TRUE(WatchSweepBriefly(rita, as->id()).ok());
  StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> health = rita.CheckHealth();
  ASSERT_TRUE(health.ok()) << health.status().ToString();
  EXPECT_EQ(*health, grpc::health::v1::HealthCheckResponse::SERVING);
  StatusOr<drum::v1::Run> denied = rita.CreateRun(RunRequest());
  ASSERT_EQ(denied.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(denied.status().message(), "CreateRun needs role user or admin; rita has role reader");
  EXPECT_EQ(rita.CreateSweep(SweepRequest()).status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(rita.CancelRun(a1->id()).status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(rita.CancelSweep(as->id()).status().code(), StatusCode::kPermissionDenied);

  // user: cancels its own, not another's.
  StatusOr<drum::v1::Run> not_hers = alice.CancelRun(b1->id());
  ASSERT_EQ(not_hers.status().code(), StatusCode::kPermissionDenied);
  EXPECT_NE(
      not_hers.status().message().find("run " + b1->id() + " is owned by bob; alice (role user)"),
      std::string::npos)
      << not_hers.status().message();
  EXPECT_EQ(alice.CancelSweep(bs->id()).status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(alice.CancelRun(bs->points(0).run_id()).status().code(), StatusCode::kPermissionDenied);
  EXPECT_TRUE(alice.CancelRun(a2->id()).ok());
  EXPECT_TRUE(alice.CancelSweep(as->id()).ok());
  StatusOr<drum::v1::Run> b1_now = rita.GetRun(b1->id());
  ASSERT_TRUE(b1_now.ok());
  EXPECT_FALSE(b1_now->cancel_requested());
  EXPECT_NE(b1_now->state(), drum::v1::RUN_STATE_CANCELLED);

  // admin: cancels anyone's.
  StatusOr<drum::v1::Run> by_admin = ada.CancelRun(b2->id());
  ASSERT_TRUE(by_admin.ok()) << by_admin.status().ToString();
  EXPECT_EQ(by_admin->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_TRUE(ada.CancelSweep(bs->id()).ok());
  EXPECT_TRUE(ada.CancelRun(b1->id()).ok());
  EXPECT_TRUE(ada.CancelRun(a1->id()).ok());

  // The CLI shows owners: `get` and the OWNER column of `list`.
  const std::string cli = std::string(DRUMSIM_PATH);
  CommandResult get = RunCommand(cli + " get " + a1->id() + " --server unix:" + sock + " --token " +
                                 tokens_["rita"]);
  EXPECT_EQ(get.code, 0) << get.output;
  EXPECT_NE(get.output.find("owner:     alice"), std::string::npos) << get.output;
  CommandResult list =
      RunCommand("DRUMSIM_TOKEN=" + tokens_["rita"] + " " + cli + " list --server unix:" + sock);
  EXPECT_EQ(list.code, 0) << list.output;
  EXPECT_NE(list.output.find("OWNER"), std::string::npos) << list.output;
  const size_t row = list.output.find(b1->id());
  ASSERT_NE(row, std::string::npos) << list.output;
  const std::string line = list.output.substr(row, list.output.find('\n', row) - row);
  EXPECT_NE(line.find(" bob "), std::string::npos) << line;
  CommandResult submit = RunCommand(cli + " submit --set time.duration=0.01 --server unix:" + sock +
                                    " --token " + tokens_["rita"]);
  EXPECT_EQ(submit.code, 7) << submit.output;
  EXPECT_NE(submit.output.find("PERMISSION_DENIED"), std::string::npos) << submit.output;
}

TEST_F(AuthTest, NoTokenOrAWrongTokenIsUnauthenticated) {
  const std::string tokens = MakeTokens({{"alice", "user"}});
  DrumClient::Options probe;
  probe.token = tokens_.at("alice");
  StartDaemon({"--workers", "1", "--tokens", tokens}, "unix:" + dir_.File("d.sock"), probe);

  DrumClient none(As(""));
  StatusOr<drum::v1::Run> r = none.CreateRun(RunRequest(0.01));
  ASSERT_EQ(r.status().code(), StatusCode::kUnauthenticated);
  EXPECT_NE(r.status().message().find("requires a bearer token and the call carried none"),
            std::string::npos)
      << r.status().message();
  // Every RPC, even for ids that do not exist (authentication comes first).
  EXPECT_EQ(none.GetRun("run-000000000000").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.ListRuns({}).status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.CancelRun("run-000000000000").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(Export(none, "run-000000000000").code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.CreateSweep(SweepRequest()).status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.GetSweep("sweep-000000000000").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.ListSweeps({}).status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.CancelSweep("sweep-000000000000").status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(WatchSweepBriefly(none, "sweep-000000000000").code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.CheckHealth().status().code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(none.WatchHealth([](auto) { return false; }, 5).code(), StatusCode::kUnauthenticated);

  DrumClient::Options wrong = As("");
  wrong.token = "dst_" + std::string(43, 'x');
  DrumClient bad(wrong);
  StatusOr<drum::v1::ListRunsResponse> l = bad.ListRuns({});
  ASSERT_EQ(l.status().code(), StatusCode::kUnauthenticated);
  EXPECT_NE(l.status().message().find("not valid"), std::string::npos);
  EXPECT_EQ(l.status().message().find(wrong.token), std::string::npos)
      << "the token must not be echoed";
  EXPECT_EQ(bad.CreateSweep(SweepRequest()).status().code(), StatusCode::kUnauthenticated);
  EXPECT_TRUE(DrumClient(As("alice")).ListRuns({}).ok());

  // The CLI: exit 7 with the message; then the token file of the user's config directory.
  const std::string config = dir_.path() + "/config";
  const std::string env = "XDG_CONFIG_HOME=" + config + " DRUMSIM_TOKEN= ";
  CommandResult cli = RunCommand(env + DRUMSIM_PATH + " list --server " + daemon_->address());
  EXPECT_EQ(cli.code, 7) << cli.output;
  EXPECT_NE(cli.output.find("UNAUTHENTICATED"), std::string::npos) << cli.output;
  std::filesystem::create_directories(config + "/drumsim");
  std::ofstream(config + "/drumsim/token") << tokens_.at("alice") << "\n";
  ::chmod((config + "/drumsim/token").c_str(), 0600);
  CommandResult with_file = RunCommand(env + DRUMSIM_PATH + " list --server " + daemon_->address());
  EXPECT_EQ(with_file.code, 0) << with_file.output;
  EXPECT_EQ(with_file.output.find("warning"), std::string::npos) << with_file.output;
}

TEST_F(AuthTest, ABadTokensFileStopsTheDaemonWithTheLine) {
  std::ofstream(dir_.File("tokens"))
      << "alice user " << Hex64('a') << "\nalice admin " << Hex64('b') << "\n";
  CommandResult r =
      RunCommand(std::string(DRUMSIMD_PATH) + " --listen unix:" + dir_.File("d.sock") +
                 " --store " + dir_.File("x.db") + " --tokens " + dir_.File("tokens"));
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("--tokens " + dir_.File("tokens") +
                          ":2: user alice already has a token on line 1"),
            std::string::npos)
      << r.output;
  CommandResult tcp = RunCommand(std::string(DRUMSIMD_PATH) + " --listen 127.0.0.1:0 --store " +
                                 dir_.File("x.db") + " --tokens " + dir_.File("tokens"));
  EXPECT_EQ(tcp.code, 2) << tcp.output;
  EXPECT_NE(tcp.output.find("gRPC sends bearer tokens only over TLS or a unix socket"),
            std::string::npos)
      << tcp.output;
}

TEST_F(AuthTest, TheClientRefusesATokenOverPlainTcp) {
  DrumClient::Options o;
  o.server = "127.0.0.1:" + std::to_string(FreePort());
  o.token = "dst_abc";
  DrumClient c(o);
  ASSERT_EQ(c.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(
      c.status().message().find("tokens need TLS (--ca FILE or DRUMSIM_CA) or a unix: socket"),
      std::string::npos)
      << c.status().message();
  EXPECT_EQ(c.ListRuns({}).status().message(), c.status().message());
  EXPECT_FALSE(c.WaitForConnected(0.1));
  CommandResult cli =
      RunCommand(std::string(DRUMSIM_PATH) + " list --server " + o.server + " --token dst_abc");
  EXPECT_EQ(cli.code, 2) << cli.output;
  EXPECT_NE(cli.output.find("tokens need TLS"), std::string::npos) << cli.output;
}

TEST_F(AuthTest, TlsWithTokensAndAWrongCa) {
  const TestPki pki = MakeTestPki(dir_);
  const std::string tokens = MakeTokens({{"alice", "user"}});
  DrumClient::Options probe;
  probe.ca_file = pki.ca;
  probe.token = tokens_.at("alice");
  StartDaemon({"--workers", "1", "--tokens", tokens, "--tls-cert", pki.server_cert, "--tls-key",
               pki.server_key},
              "", probe);
  DrumClient::Options o = As("alice");
  o.ca_file = pki.ca;
  StatusOr<drum::v1::Run> run = DrumClient(o).CreateRun(RunRequest(0.01));
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  EXPECT_EQ(run->owner(), "alice");

  o.ca_file = pki.other_ca;  // the server's certificate is not signed by it
  o.timeout_seconds = 2;
  StatusOr<drum::v1::ListRunsResponse> wrong_ca = DrumClient(o).ListRuns({});
  EXPECT_EQ(wrong_ca.status().code(), StatusCode::kUnavailable) << wrong_ca.status().ToString();

  DrumClient::Options plain;  // a plain-TCP client cannot talk to the TLS listener
  plain.server = daemon_->address();
  plain.timeout_seconds = 2;
  EXPECT_FALSE(DrumClient(plain).ListRuns({}).ok());

  // The CLI over TLS: --ca and DRUMSIM_TOKEN.
  CommandResult cli =
      RunCommand("DRUMSIM_TOKEN=" + tokens_["alice"] + " " + DRUMSIM_PATH + " get " + run->id() +
                 " --server " + daemon_->address() + " --ca " + pki.ca);
  EXPECT_EQ(cli.code, 0) << cli.output;
  EXPECT_NE(cli.output.find("owner:     alice"), std::string::npos) << cli.output;
}

TEST_F(AuthTest, MutualTlsNeedsAClientCertificate) {
  const TestPki pki = MakeTestPki(dir_);
  DrumClient::Options probe;
  probe.ca_file = pki.ca;
  probe.cert_file = pki.client_cert;
  probe.key_file = pki.client_key;
  StartDaemon({"--workers", "1", "--tls-cert", pki.server_cert, "--tls-key", pki.server_key,
               "--tls-client-ca", pki.ca},
              "", probe);
  DrumClient::Options o = probe;
  o.server = daemon_->address();
  o.timeout_seconds = 2;
  EXPECT_TRUE(DrumClient(o).ListRuns({}).ok());
  o.cert_file.clear();
  o.key_file.clear();
  StatusOr<drum::v1::ListRunsResponse> no_cert = DrumClient(o).ListRuns({});
  EXPECT_EQ(no_cert.status().code(), StatusCode::kUnavailable) << no_cert.status().ToString();
}

TEST_F(AuthTest, UnixSocketWorksWithMode0660) {
  const std::string sock = dir_.File("drumsimd.sock");
  StartDaemon({"--workers", "1"}, "unix:" + sock, {});
  const mode_t mode = ModeOf(sock);
  EXPECT_TRUE(S_ISSOCK(mode));
  EXPECT_EQ(mode & 0777, 0660u) << std::oct << (mode & 0777);
  StatusOr<drum::v1::Run> run = DrumClient(As("")).CreateRun(RunRequest(0.01));
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  // No tokens: the caller is the peer's uid (SO_PEERCRED), here the daemon's own: an admin.
  EXPECT_EQ(run->owner(), server::CallerForUid(::geteuid(), ::geteuid()).name);
  EXPECT_TRUE(DrumClient(As("")).CancelRun(run->id()).ok() ||
              DrumClient(As("")).GetRun(run->id())->state() == drum::v1::RUN_STATE_SUCCEEDED);
}

TEST_F(AuthTest, StoreWalAndCheckpointFilesAreTheDaemonUsersOnly) {
  StartDaemon({"--workers", "1", "--checkpoint-interval", "0.05", "--no-reuse-results"}, "", {});
  StatusOr<drum::v1::Run> run = DrumClient(As("")).CreateRun(RunRequest(30));
  ASSERT_TRUE(run.ok());
  const std::string checkpoint = dir_.path() + "/checkpoints/" + run->id() + ".ckpt";
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!std::filesystem::exists(checkpoint) && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(std::filesystem::exists(checkpoint));
  const std::string store = daemon_->store();
  for (const std::string& f :
       {store, store + "-wal", store + "-shm", store + ".lock", checkpoint}) {
    EXPECT_EQ(ModeOf(f) & 0777, 0600u) << f << " has mode " << std::oct << (ModeOf(f) & 0777);
  }
  for (const std::string& d : {dir_.path() + "/checkpoints", dir_.path() + "/beds"}) {
    EXPECT_EQ(ModeOf(d) & 0777, 0700u) << d << " has mode " << std::oct << (ModeOf(d) & 0777);
  }
  EXPECT_TRUE(DrumClient(As("")).CancelRun(run->id()).ok());
}

TEST_F(AuthTest, ASecondDaemonOnTheSameStoreExits1NamingThePid) {
  StartDaemon({"--workers", "1", "--no-reuse-results"}, "", {});
  StatusOr<drum::v1::Run> run = DrumClient(As("")).CreateRun(RunRequest(60));
  ASSERT_TRUE(run.ok());
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (DrumClient(As("")).GetRun(run->id())->state() != drum::v1::RUN_STATE_RUNNING &&
         std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  CommandResult second = RunCommand(std::string(DRUMSIMD_PATH) + " --listen 127.0.0.1:0 --store " +
                                    daemon_->store() + " --workers 1");
  EXPECT_EQ(second.code, 1) << second.output;
  EXPECT_NE(
      second.output.find("in use by another drumsimd (pid " + std::to_string(daemon_->pid()) + ","),
      std::string::npos)
      << second.output;
  // The first daemon's run was not requeued: still RUNNING on its first attempt.
  StatusOr<drum::v1::Run> still = DrumClient(As("")).GetRun(run->id());
  ASSERT_TRUE(still.ok());
  EXPECT_EQ(still->state(), drum::v1::RUN_STATE_RUNNING);
  EXPECT_EQ(still->attempts(), 1);
  EXPECT_EQ(still->interruptions(), 0);
  // After the first one exits, the store is free again.
  daemon_->Signal(SIGTERM);
  EXPECT_EQ(daemon_->Wait(20), 0);
  daemon_->Start();
  EXPECT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
}

TEST_F(AuthTest, NonLoopbackListenNeedsTlsAndTokensOrInsecure) {
  CommandResult refused =
      RunCommand(std::string(DRUMSIMD_PATH) + " --listen 0.0.0.0:0 --store " + dir_.File("x.db"));
  EXPECT_EQ(refused.code, 2) << refused.output;
  EXPECT_NE(refused.output.find("listen 0.0.0.0:0: not a loopback address"), std::string::npos)
      << refused.output;
  EXPECT_FALSE(std::filesystem::exists(dir_.File("x.db")));

  StartDaemon({"--workers", "1", "--insecure"}, "0.0.0.0:0", {});
  EXPECT_TRUE(DrumClient(As("")).ListRuns({}).ok());
  EXPECT_NE(daemon_->Log().find("--insecure: listening on 0.0.0.0:0 without TLS or tokens"),
            std::string::npos)
      << daemon_->Log();
}

}  // namespace
}  // namespace drum::server_test
