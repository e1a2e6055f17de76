// One request must never take the daemon down: each poisonous scene
// is submitted over gRPC to the real drumsimd and refused (INVALID_ARGUMENT or
// RESOURCE_EXHAUSTED, the limit and its setting named) before anything is
// stored, while an innocent run beside them succeeds and the daemon stays up.
// Also the daemon's limit flags and the drumsim CLI's bounded inputs.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "server/daemon/daemon_config.h"
#include "server/sweep/sweep_spec.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;

std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

struct Poison {
  const char* name;
  std::string scene_json;
  StatusCode code;
  std::string message_part;
};

std::vector<Poison> PoisonousScenes() {
  std::vector<Poison> p;
  const std::string huge_drum =
      R"({"particles":{"explicit":[{"position":[0,0,0]}]},"drum":{"diameter":29.43,"length":0.005,)"
      R"("omega_rpm":0},"vibration":{"amplitude":0},"gravity":[0,0,0],)"
      R"("time":{"duration":0.01}})";
  p.push_back({"29.43 m drum, one grain (segfaulted the daemon)", huge_drum,
               StatusCode::kResourceExhausted, "(drumsimd --max-grid-bytes)"});
  nlohmann::json half = nlohmann::json::parse(huge_drum);
  half["drum"]["diameter"] = 0.5;
  half["drum"]["length"] = 0.5;
  p.push_back({"0.5 m drum, one grain (1.1 GB)", half.dump(), StatusCode::kResourceExhausted,
               "(drumsimd --max-grid-bytes)"});
  p.push_back({"100,000 nested arrays", R"({"drum":)" + Nested(100000) + "}",
               StatusCode::kInvalidArgument,
               "scene_json: JSON nesting depth exceeds the limit 64"});
  nlohmann::json tiny = TinyScene(0.01, 0.001);
  auto with = [&](const char* section, const char* key, double v) {
    nlohmann::json j = tiny;
    j[section][key] = v;
    return j.dump();
  };
  p.push_back({"time.dt = 5e-324", with("time", "dt", 5e-324), StatusCode::kInvalidArgument,
               "time.dt: value 4.94065645841e-324 is out of range"});
  p.push_back({"contact.collision_time = 5e-324", with("contact", "collision_time", 5e-324),
               StatusCode::kInvalidArgument,
               "contact.collision_time: value 4.94065645841e-324 is out of range"});
  p.push_back({"output.snapshot_interval = 5e-324", with("output", "snapshot_interval", 5e-324),
               StatusCode::kInvalidArgument,
               "output.snapshot_interval: value 4.94065645841e-324 is out of range"});
  {
    nlohmann::json j = tiny;
    j["time"]["duration"] = 0;
    j["drum"]["omega_rpm"] = 1e-7;
    p.push_back({"omega 1e-7 rpm (a 38-year run)", j.dump(), StatusCode::kInvalidArgument,
                 "drum.omega_rpm: value 1e-07 is out of range"});
  }
  p.push_back({"a sample every step for 100 s", TinyScene(100, 1e-5).dump(),
               StatusCode::kResourceExhausted, "(drumsimd --max-samples)"});
  {
    nlohmann::json j = TinyScene(0.5, 0.01);
    j["output"]["snapshot_interval"] = 1e-5;
    p.push_back({"a snapshot every step", j.dump(), StatusCode::kResourceExhausted,
                 "snapshots 50001 (the rotating phase of 0.5 s / output.snapshot_interval 1e-05 s) "
                 "exceed the "
                 "limit 10000 (drumsimd --max-snapshots)"});
  }
  p.push_back({"4500 grains for 1e6 s", R"({"time":{"duration":1e6}})",
               StatusCode::kResourceExhausted,
               "particle-steps 4.500014625e+14 (4500 particles x 100000325000 steps, settling and "
               "the vibration floor probe included) exceed "
               "the limit 1e+13 (drumsimd --max-particle-steps)"});
  {
    // 20,000 grains in one plane (O(N^2) validation before); above this daemon's
    // --max-explicit-particles 10000.
    nlohmann::json list = nlohmann::json::array();
    for (int i = 0; i < 20000; ++i) {
      list.push_back({{"position", {0.0, (i % 142 - 71) * 1.02e-3, (i / 142 - 71) * 1.02e-3}}});
    }
    nlohmann::json j = {{"particles", {{"explicit", list}}},
                        {"drum", {{"diameter", 0.35}, {"omega_rpm", 0}}},
                        {"time", {{"duration", 0.01}}}};
    p.push_back({"20,000 grains in one plane", j.dump(), StatusCode::kResourceExhausted,
                 "particles.explicit: explicit particles 20000 exceed the limit 10000 (drumsimd "
                 "--max-explicit-particles)"});
  }
  // 2 MB of padding: above this daemon's --max-request-bytes 1048576 (gRPC refuses it).
  p.push_back({"a 2 MB request", R"({"x":")" + std::string(2 << 20, ' ') + R"("})",
               StatusCode::kResourceExhausted, ""});
  return p;
}

class LimitsDaemonTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ = std::make_unique<DaemonProcess>(
        dir_.path(), std::vector<std::string>{"--workers", "2", "--max-explicit-particles", "10000",
                                              "--max-request-bytes", "1048576"});
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  void TearDown() override {
    if (HasFailure()) std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }
  DrumClient Client() {
    DrumClient::Options o;
    o.server = daemon_->address();
    o.timeout_seconds = 20;
    return DrumClient(o);
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(LimitsDaemonTest, PoisonousScenesAreRefusedAndAnInnocentRunBesideThemSucceeds) {
  drum::v1::CreateRunRequest innocent;
  innocent.set_scene_json(TinyScene(0.2, 0.001).dump());
  StatusOr<drum::v1::Run> good = Client().CreateRun(innocent);
  ASSERT_TRUE(good.ok()) << good.status().ToString();

  for (const Poison& p : PoisonousScenes()) {
    drum::v1::CreateRunRequest request;
    request.set_scene_json(p.scene_json);
    const auto start = std::chrono::steady_clock::now();
    StatusOr<drum::v1::Run> run = Client().CreateRun(request);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    ASSERT_FALSE(run.ok()) << p.name << " was accepted";
    EXPECT_EQ(run.status().code(), p.code)
        << p.name << ": " << run.status().ToString().substr(0, 500);
    EXPECT_NE(run.status().message().find(p.message_part), std::string::npos)
        << p.name << ": " << run.status().message().substr(0, 500);
    EXPECT_LT(run.status().message().size(), 1000u) << p.name;
    EXPECT_LT(seconds, 10.0) << p.name;  // generous: validation is O(size)
    ASSERT_TRUE(daemon_->running()) << "the daemon died on: " << p.name;
  }

  // The same poison as a sweep point: every point is cost-checked before storing.
  drum::v1::CreateSweepRequest sweep;
  sweep.set_scene_json(TinyScene(100, 1e-5).dump());
  auto* f = sweep.add_forcings();
  f->set_amplitude(0);
  f->set_frequency(120);
  sweep.add_omega_rpm(5);
  StatusOr<drum::v1::Sweep> s = Client().CreateSweep(sweep);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kResourceExhausted) << s.status().ToString();
  EXPECT_EQ(s.status().message().rfind("point 0 (forcings[0] x omega_rpm[0]): samples 10000000", 0),
            0u)
      << s.status().message();

  // Nothing refused was stored; the innocent run succeeded; the daemon serves on.
  drum::v1::ListRunsRequest list;
  StatusOr<drum::v1::ListRunsResponse> runs = Client().ListRuns(list);
  ASSERT_TRUE(runs.ok());
  EXPECT_EQ(runs->runs_size(), 1);
  drum::v1::Run done;
  for (int i = 0; i < 600; ++i) {
    StatusOr<drum::v1::Run> r = Client().GetRun(good->id());
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    done = *r;
    if (done.state() == drum::v1::RUN_STATE_SUCCEEDED || done.state() == drum::v1::RUN_STATE_FAILED)
      break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_EQ(done.state(), drum::v1::RUN_STATE_SUCCEEDED) << done.failure_reason();
  EXPECT_EQ(done.sample_count(), 200);
  EXPECT_TRUE(daemon_->running());
}

TEST(SweepLimitsTest, PointsTimesExplicitParticlesAreBounded) {
  // 3 explicit grains x 4 points = 12 > a limit of 10: refused before any point is
  // validated; 3 points (9) pass.
  drum::v1::CreateSweepRequest sweep;
  sweep.set_scene_json(TinyScene(0.01, 0.001).dump());
  auto* f = sweep.add_forcings();
  f->set_amplitude(0);
  f->set_frequency(120);
  for (double w : {1.0, 2.0, 3.0, 4.0}) sweep.add_omega_rpm(w);
  engine::CostLimits limits;
  limits.max_explicit_particles = 10;
  std::vector<std::string> points;
  StatusOr<server::SweepSpec> spec = server::ResolveSweepRequest(sweep, &points, limits);
  ASSERT_FALSE(spec.ok());
  EXPECT_EQ(spec.status().code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(spec.status().message(),
            "scene: explicit particles of the sweep 12 (4 points x 3 particles.explicit) exceed "
            "the limit 10 "
            "(drumsimd --max-explicit-particles)");
  sweep.mutable_omega_rpm()->RemoveLast();
  EXPECT_TRUE(server::ResolveSweepRequest(sweep, &points, limits).ok());
  EXPECT_EQ(points.size(), 3u);
}

// --- daemon flags (in-process parse) ---------------------------------------------

TEST(DaemonLimitsConfigTest, PortAboveSixtyFiveThousandAndTooManyWorkersAreRefused) {
  server::DaemonArgs port = server::ParseDaemonArgs({"drumsimd", "--listen", "127.0.0.1:70000"});
  EXPECT_TRUE(port.exit_now);
  EXPECT_EQ(port.exit_code, 2);
  EXPECT_NE(port.message.find(
                "listen (--listen): \"127.0.0.1:70000\": the port must be a number in [0, 65535]"),
            std::string::npos)
      << port.message;
  EXPECT_FALSE(server::ParseDaemonArgs({"drumsimd", "--listen", "127.0.0.1:65535"}).exit_now);
  EXPECT_FALSE(server::ParseDaemonArgs({"drumsimd", "--listen", "[::1]:0"}).exit_now);
  EXPECT_TRUE(server::ParseDaemonArgs({"drumsimd", "--listen", "localhost"}).exit_now);

  server::DaemonArgs workers = server::ParseDaemonArgs({"drumsimd", "--workers", "5000"});
  EXPECT_TRUE(workers.exit_now);
  EXPECT_EQ(workers.exit_code, 2);
  EXPECT_NE(workers.message.find("workers: value 5000 is out of range; allowed [0, 256]"),
            std::string::npos)
      << workers.message;
  EXPECT_FALSE(server::ParseDaemonArgs({"drumsimd", "--workers", "256"}).exit_now);
}

TEST(DaemonLimitsConfigTest, LimitFlagsAndConfigKeysWithDefaultsAndRanges) {
  server::DaemonArgs d = server::ParseDaemonArgs({"drumsimd"});
  ASSERT_FALSE(d.exit_now) << d.message;
  EXPECT_EQ(d.config.limits.cost.max_particle_steps, 10'000'000'000'000);
  EXPECT_EQ(d.config.limits.cost.max_samples, 1'000'000);
  EXPECT_EQ(d.config.limits.cost.max_snapshots, 10'000);
  EXPECT_EQ(d.config.limits.cost.max_grid_bytes, int64_t{256} << 20);
  EXPECT_EQ(d.config.limits.cost.max_explicit_particles, 1'000'000);
  EXPECT_EQ(d.config.limits.cost.max_json_depth, 64);
  EXPECT_EQ(d.config.limits.max_request_bytes, int64_t{16} << 20);

  TempDir dir;
  std::ofstream(dir.File("c.toml"))
      << "max-samples = 5\nmax-json-depth = 10\nmax-particle-steps = 1e15\n";
  server::DaemonArgs a =
      server::ParseDaemonArgs({"drumsimd", "--config", dir.File("c.toml"), "--max-samples", "7",
                               "--max-grid-bytes", "1e9", "--max-snapshots", "0"});
  ASSERT_FALSE(a.exit_now) << a.message;
  EXPECT_EQ(a.config.limits.cost.max_samples, 7);  // the flag wins over the file
  EXPECT_EQ(a.config.limits.cost.max_json_depth, 10);
  EXPECT_EQ(a.config.limits.cost.max_particle_steps, 1'000'000'000'000'000);
  EXPECT_EQ(a.config.limits.cost.max_grid_bytes, 1'000'000'000);
  EXPECT_EQ(a.config.limits.cost.max_snapshots, 0);
  const std::string printed = server::ConfigToToml(a.config);
  EXPECT_NE(printed.find("\nmax-samples = 7\n"), std::string::npos) << printed;
  EXPECT_NE(printed.find("\nmax-request-bytes = 16777216\n"), std::string::npos) << printed;

  server::DaemonArgs depth = server::ParseDaemonArgs({"drumsimd", "--max-json-depth", "100000"});
  EXPECT_TRUE(depth.exit_now);
  EXPECT_NE(depth.message.find("max-json-depth: value 100000 is out of range; allowed [4, 1000]"),
            std::string::npos)
      << depth.message;
  EXPECT_TRUE(server::ParseDaemonArgs({"drumsimd", "--max-samples", "0"}).exit_now);
  EXPECT_TRUE(server::ParseDaemonArgs({"drumsimd", "--max-request-bytes", "1e12"}).exit_now);
  EXPECT_TRUE(server::ParseDaemonArgs({"drumsimd", "--max-samples", "1.5"}).exit_now);
  std::ofstream(dir.File("bad.toml")) << "max-samples = \"many\"\n";
  EXPECT_TRUE(server::ParseDaemonArgs({"drumsimd", "--config", dir.File("bad.toml")}).exit_now);
}

// --- the drumsim CLI's inputs ---------------------------------------------------------

int Drumsim(const TempDir& dir, const std::string& args, std::string* err) {
  const std::string cmd =
      std::string("timeout 60 ") + DRUMSIM_PATH + " " + args + " >/dev/null 2>" + dir.File("err");
  const int status = std::system(cmd.c_str());
  std::ifstream in(dir.File("err"));
  err->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST(CliLimitsTest, DeepSceneFileAndDevZeroAreRefused) {
  TempDir dir;
  std::ofstream(dir.File("deep.json")) << R"({"drum":)" << Nested(100000) << "}";
  std::string err;
  EXPECT_EQ(Drumsim(dir, "scene check --scene " + dir.File("deep.json"), &err), 2) << err;
  EXPECT_NE(err.find("JSON nesting depth exceeds the limit 64"), std::string::npos) << err;
  EXPECT_EQ(Drumsim(dir, "run --scene " + dir.File("deep.json"), &err), 2) << err;
  EXPECT_EQ(Drumsim(dir, "scene check --scene /dev/zero", &err), 2) << err;
  EXPECT_NE(err.find("--scene /dev/zero: the file is larger than 64 MiB"), std::string::npos)
      << err;
  EXPECT_EQ(Drumsim(dir, "scene check --set 'drum.diameter=" + Nested(20000) + "'", &err), 2)
      << err;
  EXPECT_NE(err.find("nesting depth"), std::string::npos) << err;
}

TEST(CliLimitsTest, TimeoutMustBeFiniteAndInRange) {
  TempDir dir;
  std::string err;
  for (const char* bad : {"nan", "1e300", "inf", "0", "-1", "x"}) {
    EXPECT_EQ(
        Drumsim(dir, std::string("get run-000000000000 --server 127.0.0.1:1 --timeout ") + bad,
                &err),
        2)
        << bad << ": " << err;
    EXPECT_NE(err.find("--timeout"), std::string::npos) << err;
    EXPECT_NE(err.find("allowed (0, 1e6] s"), std::string::npos) << err;
  }
}

TEST(CliLimitsTest, LocalRunAppliesTheDaemonsCostLimits) {
  TempDir dir;
  std::ofstream(dir.File("huge.json"))
      << R"({"particles":{"explicit":[{"position":[0,0,0]}]},"drum":{"diameter":29.43,)"
         R"("length":0.005,"omega_rpm":0},"vibration":{"amplitude":0},"gravity":[0,0,0],)"
         R"("time":{"duration":0.01}})";
  std::string err;
  EXPECT_EQ(
      Drumsim(dir,
              "run --no-bed-cache --out " + dir.File("out") + " --scene " + dir.File("huge.json"),
              &err),
      6)
      << err;
  EXPECT_NE(err.find("(drumsim run --max-grid-bytes)"), std::string::npos) << err;
  // The flags set the limits (integers, 1e3 accepted; 1.5 is a usage error).
  std::ofstream(dir.File("tiny.json")) << TinyScene(0.01, 0.001).dump();
  EXPECT_EQ(Drumsim(dir,
                    "run --no-bed-cache --out " + dir.File("out") + " --scene " +
                        dir.File("tiny.json") + " --max-particle-steps 1e3",
                    &err),
            6)
      << err;
  EXPECT_NE(err.find("exceed the limit 1000 (drumsim run --max-particle-steps)"), std::string::npos)
      << err;
  EXPECT_EQ(Drumsim(dir, "run --max-grid-bytes 1.5", &err), 2) << err;
}

}  // namespace
}  // namespace drum::server_test
