// Over 600 lines would be a reason to split; one fixture (a drumsimd child
// process on a temp store, and the drumsim binary run as a user would) serves
// every case of docs/cli.md checked here, one case per promise of issue 13.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/client/cli_runner.h"
#include "tests/server/test_util.h"

namespace drum::cli_test {
namespace {

using server_test::DaemonProcess;
using server_test::FreePort;
using server_test::TempDir;
using server_test::TinyScene;

class CliDaemonTest : public ::testing::Test {
 protected:
  void StartDaemon() {
    daemon_ =
        std::make_unique<DaemonProcess>(dir_.path(), std::vector<std::string>{"--workers", "2"});
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }

  // Runs `drumsim ARGS` with DRUMSIM_SERVER at the daemon (or `server`): stdout
  // into out_, stderr into err_; returns the exit code.
  int Drumsim(const std::string& args, const std::string& server = "") {
    const std::string address = !server.empty() ? server : daemon_ ? daemon_->address() : "";
    return RunCapturing("DRUMSIM_SERVER=" + address + " " + DRUMSIM_PATH + " " + args,
                        dir_.File("cli.err"), &out_, &err_);
  }

  // The first line of out_ (a submitted run's id).
  std::string FirstLine() const { return out_.substr(0, out_.find('\n')); }

  // Every stderr line is in the one format: "drumsim: error: ..." first, then
  // "drumsim: hint: ..." lines.
  void ExpectOneErrorFormat(const std::string& what) const {
    std::istringstream lines(err_);
    std::string line;
    ASSERT_TRUE(std::getline(lines, line)) << what << ": no error printed";
    EXPECT_EQ(line.rfind("drumsim: error: ", 0), 0u) << what << ": " << err_;
    while (std::getline(lines, line)) {
      EXPECT_EQ(line.rfind("drumsim: hint: ", 0), 0u) << what << ": " << err_;
    }
  }

  std::string Write(const std::string& name, const std::string& text) const {
    std::ofstream(dir_.File(name)) << text;
    return dir_.File(name);
  }

  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
  std::string out_, err_;
};

// Item 1: one error format and one exit-code map (docs/cli.md, "Errors and exit
// codes"): 1 I/O or connection, 2 invalid input, 3 failed, 4 cancelled, 5 not
// found, 6 refused, for local, analysis and service commands alike.
TEST_F(CliDaemonTest, EveryCommandHasOneErrorFormatAndOneExitCodeMap) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  const std::string missing = dir_.File("missing.json");
  struct Case {
    std::string args;
    int code;
    std::string names;  // in the message
  };
  const std::vector<Case> cases = {
      // 1: a file that cannot be opened, local or service command alike
      {"run --scene " + missing + " --out " + dir_.File("o"), 1, "--scene"},
      {"scene check --scene " + missing, 1, "--scene"},
      {"submit --scene " + missing, 1, "--scene"},
      {"fit --csv " + dir_.File("missing.csv"), 1, "--csv"},
      {"plot kt --samples " + dir_.File("missing.csv") + " --out " + dir_.File("p"), 1,
       "--samples"},
      // 2: invalid input, named
      {"run --set drum.omega_rpm=500 --out " + dir_.File("o"), 2, "drum.omega_rpm"},
      {"submit --scene " + tiny + " --set drum.omega_rpm=500", 2, "drum.omega_rpm"},
      {"model simulate --amplitude -1 --omega 2", 2, "--amplitude"},
      {"fit --csv " + Write("bad.csv", "omega,delta_k_min\n1,x\n"), 2, "delta_k_min"},
      {"list --no-such-flag", 2, "--no-such-flag"},
      {"wait run-000000000000 --timeout nan", 2, "--timeout"},
      // 5: not found
      {"get run-000000000000", 5, "run-000000000000"},
      {"sweep get sweep-000000000000", 5, "sweep-000000000000"},
      {"plot run run-000000000000 --out " + dir_.File("p"), 5, "run-000000000000"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Drumsim(c.args), c.code) << c.args << "\n" << err_;
    ExpectOneErrorFormat(c.args);
    EXPECT_NE(err_.find(c.names), std::string::npos) << c.args << ": " << err_;
  }
  // 6: refused (cancelling a finished run); 3 and 4: the run's outcome.
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny), 0) << err_;
  const std::string id = FirstLine();
  EXPECT_EQ(Drumsim("cancel " + id), 6);
  ExpectOneErrorFormat("cancel " + id);
  nlohmann::json bad = TinyScene(0.1, 0.001);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  EXPECT_EQ(Drumsim("submit --watch --scene " + Write("blowup.json", bad.dump())), 3);
  // 1: no daemon there, with what to do.
  EXPECT_EQ(Drumsim("list --timeout 2", "127.0.0.1:" + std::to_string(FreePort())), 1);
  ExpectOneErrorFormat("list without a daemon");
}

}  // namespace
}  // namespace drum::cli_test
