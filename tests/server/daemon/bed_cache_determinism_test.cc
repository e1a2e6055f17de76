// The determinism of a filled run through the daemon with the bed cache on: the
// first run settles its bed and stores it in the daemon's cache, the second one
// takes it from there, and both runs' samples (drumsim export, 17 significant
// digits: every double back bit for bit) equal those of a local `drumsim run
// --no-bed-cache` of the same scene, which fills and settles the bed itself.
// The engine's hashes (tests/engine/determinism_test.cc) pin the bits of the
// settled bed and of a run; this test pins that the service's path (the
// worker process, the scene's round trip through drum.v1, the cache file)
// changes none of them.
#include <gtest/gtest.h>

#include <algorithm>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

// A short paper-like run: 300 grains filled at random and settled, then 0.05 s
// at the default Omega and vibration, a sample every 5 ms.
constexpr const char* kFilledScene =
    R"({"particles": {"count": 300}, "time": {"duration": 0.05, "sample_interval": 0.005}})";

class BedCacheDeterminismTest : public ::testing::Test {
 protected:
  // drumsim with DRUMSIM_SERVER at the daemon; stdout only (stderr to a file).
  CommandResult Drumsim(const std::string& args) {
    return RunCommand("DRUMSIM_SERVER=" + daemon_->address() + " " + DRUMSIM_PATH + " " + args +
                      " 2>>" + dir_.File("cli.err"));
  }

  // Submits the scene, waits for it, and returns its id ("" on failure).
  std::string SubmitAndWait() {
    CommandResult r = Drumsim("submit --scene " + dir_.File("scene.json") + " --wait");
    EXPECT_EQ(r.code, 0) << r.output << daemon_->Log();
    return r.code == 0 ? r.output.substr(0, r.output.find('\n')) : "";
  }

  // The run's samples as `drumsim export` prints them, without the run id and
  // build columns each row ends with: samples.csv's format.
  std::string ExportedSamples(const std::string& id, const std::string& build) {
    CommandResult r = Drumsim("export " + id);
    EXPECT_EQ(r.code, 0) << r.output;
    std::string samples;
    for (size_t at = 0; at < r.output.size();) {
      const size_t nl = r.output.find('\n', at);
      const std::string line = r.output.substr(at, nl - at);
      const std::string tail = at == 0 ? ",run_id,build_version" : "," + id + "," + build;
      EXPECT_GE(line.size(), tail.size()) << line;
      if (line.size() < tail.size()) return "";
      EXPECT_EQ(line.substr(line.size() - tail.size()), tail) << line;
      samples += line.substr(0, line.size() - tail.size()) + "\n";
      if (nl == std::string::npos) break;
      at = nl + 1;
    }
    return samples;
  }

  // The stored summary of a run (`drumsim get -o json`).
  nlohmann::json Summary(const std::string& id) {
    CommandResult r = Drumsim("get " + id + " -o json");
    EXPECT_EQ(r.code, 0) << r.output;
    const nlohmann::json got = nlohmann::json::parse(r.output, nullptr, false);
    EXPECT_TRUE(got.is_object()) << r.output;
    return got.is_object() ? got.value("summary", nlohmann::json::object())
                           : nlohmann::json::object();
  }

  int CachedBeds() const {
    int beds = 0;
    std::error_code ec;
    for (const auto& e : std::filesystem::directory_iterator(dir_.File("beds"), ec)) {
      const std::string name = e.path().filename().string();
      beds += name.rfind("bed-", 0) == 0 && e.path().extension() == ".bin";
    }
    return beds;
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(BedCacheDeterminismTest, DaemonRunsWithTheCacheEqualALocalRunWithout) {
  std::ofstream(dir_.File("scene.json")) << kFilledScene;
  // One worker, and no result reuse: the second submission runs the engine again.
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--no-reuse-results"});
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(30)) << daemon_->Log();
  ASSERT_EQ(CachedBeds(), 0);

  const std::string first = SubmitAndWait();
  ASSERT_FALSE(first.empty());
  const nlohmann::json first_summary = Summary(first);
  // A field at its proto3 default may be left out of the JSON: false, 0.
  EXPECT_FALSE(first_summary.value("bed_from_cache", false)) << first_summary.dump();
  EXPECT_GT(first_summary.value("settle_steps", int64_t{0}), 0) << first_summary.dump();
  EXPECT_EQ(CachedBeds(), 1) << "the first run stores its settled bed";

  const std::string second = SubmitAndWait();
  ASSERT_FALSE(second.empty());
  ASSERT_NE(second, first);
  const nlohmann::json second_summary = Summary(second);
  EXPECT_TRUE(second_summary.value("bed_from_cache", false)) << second_summary.dump();
  EXPECT_EQ(second_summary.value("settle_steps", int64_t{0}), 0) << second_summary.dump();
  EXPECT_EQ(CachedBeds(), 1);

  const std::string build = first_summary.value("build_version", "");
  ASSERT_FALSE(build.empty());
  const std::string settled = ExportedSamples(first, build);
  const std::string cached = ExportedSamples(second, build);

  CommandResult local =
      RunCommand(std::string(DRUMSIM_PATH) + " run --scene " + dir_.File("scene.json") +
                 " --no-bed-cache --out " + dir_.File("local"));
  ASSERT_EQ(local.code, 0) << local.output;
  std::ifstream local_file(dir_.File("local/samples.csv"));
  const std::string local_samples((std::istreambuf_iterator<char>(local_file)),
                                  std::istreambuf_iterator<char>());
  // 0.05 s at one sample per 5 ms: a header and 10 rows.
  EXPECT_EQ(std::count(local_samples.begin(), local_samples.end(), '\n'), 11) << local_samples;
  EXPECT_EQ(settled, local_samples) << "the daemon's fresh settle differs from a local one";
  EXPECT_EQ(cached, local_samples) << "the daemon's cache hit differs from a local fresh settle";
  daemon_->Signal(SIGTERM);
  EXPECT_EQ(daemon_->Wait(60), 0) << daemon_->Log();
}

}  // namespace
}  // namespace drum::server_test
