// The drumsim binary against a real drumsimd, as a user would run it: one
// fixture (a drumsimd child process on a temp store, tests/server/test_util.h)
// and one case per promise that docs/cli.md documents.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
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
  void StartDaemon(std::vector<std::string> args = {"--workers", "2"}) {
    daemon_ = std::make_unique<DaemonProcess>(dir_.path(), std::move(args));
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
  // The line names the class: "drumsim: error: CODE: message".
  EXPECT_EQ(Drumsim("get run-000000000000"), 5);
  EXPECT_EQ(err_.rfind("drumsim: error: NOT_FOUND: ", 0), 0u) << err_;
  EXPECT_EQ(Drumsim("fit --csv " + dir_.File("missing.csv")), 1);
  EXPECT_EQ(err_.rfind("drumsim: error: IO_ERROR: --csv: cannot open", 0), 0u) << err_;
  EXPECT_EQ(Drumsim("list --no-such-flag"), 2);
  EXPECT_EQ(err_.rfind("drumsim: error: INVALID_ARGUMENT: ", 0), 0u) << err_;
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

// The lines of `text`.
std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// Item 2: -o text|json|csv|wide and --no-headers on get, list, sweep get and
// sweep list; wide adds the forcing, Omega, particle count, worker, elapsed
// time and sweep id.
TEST_F(CliDaemonTest, ListingCommandsPrintTextWideCsvAndJson) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny + " --set drum.omega_rpm=20"), 0) << err_;
  const std::string id = FirstLine();
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny), 0) << err_;

  ASSERT_EQ(Drumsim("list"), 0) << err_;
  std::vector<std::string> lines = Lines(out_);
  ASSERT_EQ(lines.size(), 3u) << out_;
  EXPECT_EQ(lines[0].rfind("ID ", 0), 0u) << out_;
  EXPECT_EQ(lines[0].find("OMEGA_RPM"), std::string::npos) << "text has no wide columns";
  ASSERT_EQ(Drumsim("list --no-headers"), 0);
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 2u) << out_;
  EXPECT_EQ(lines[0].rfind("run-", 0), 0u) << out_;

  ASSERT_EQ(Drumsim("list -o wide"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 3u) << out_;
  for (const char* column :
       {"A_UM", "F_HZ", "OMEGA_RPM", "PARTICLES", "WORKER", "ELAPSED", "SWEEP"})
    EXPECT_NE(lines[0].find(column), std::string::npos) << column << " in " << lines[0];
  EXPECT_NE(lines[2].find("  20  "), std::string::npos) << "Omega in rpm: " << lines[2];
  EXPECT_NE(lines[2].find("  0.8  "), std::string::npos) << "A in um: " << lines[2];

  ASSERT_EQ(Drumsim("list -o csv"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 3u) << out_;
  EXPECT_EQ(lines[0],
            "id,name,state,owner,samples,created,detail,amplitude_um,frequency_hz,omega_rpm,"
            "particles,worker,elapsed_s,sweep_id,build_version");
  EXPECT_EQ(lines[2].rfind(id + ",,SUCCEEDED,,5,", 0), 0u) << "oldest last: " << lines[2];
  EXPECT_NE(lines[2].find(",0.8,120,20,3,"), std::string::npos) << lines[2];
  ASSERT_EQ(Drumsim("list -o csv --no-headers"), 0);
  EXPECT_EQ(Lines(out_).size(), 2u) << out_;
  ASSERT_EQ(Drumsim("list -o json"), 0);
  const nlohmann::json list = nlohmann::json::parse(out_, nullptr, false);
  ASSERT_TRUE(list.is_array()) << out_;
  EXPECT_EQ(list.size(), 2u);
  EXPECT_EQ(Drumsim("list -o json --no-headers"), 2) << "json has no header row";
  ExpectOneErrorFormat("list -o json --no-headers");
  EXPECT_EQ(Drumsim("list -o yaml"), 2);

  ASSERT_EQ(Drumsim("get " + id + " -o wide"), 0) << err_;
  EXPECT_NE(out_.find("state:     SUCCEEDED"), std::string::npos) << out_;
  EXPECT_NE(out_.find("forcing:   A = 0.8 um, f = 120 Hz"), std::string::npos) << out_;
  EXPECT_NE(out_.find("omega:     20 rpm"), std::string::npos) << out_;
  EXPECT_NE(out_.find("particles: 3"), std::string::npos) << out_;
  EXPECT_NE(out_.find("elapsed:   "), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("get " + id + " -o csv"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 2u) << out_;
  EXPECT_EQ(lines[1].rfind(id + ",,SUCCEEDED,", 0), 0u) << out_;
  ASSERT_EQ(Drumsim("get " + id + " -o csv --no-headers"), 0) << err_;
  EXPECT_EQ(Lines(out_).size(), 1u) << out_;
  EXPECT_EQ(Drumsim("get " + id + " --no-headers"), 2) << "the key-value view has no header";
  ASSERT_EQ(Drumsim("get " + id + " -o json"), 0);
  const nlohmann::json run = nlohmann::json::parse(out_, nullptr, false);
  ASSERT_TRUE(run.is_object()) << out_;
  EXPECT_EQ(run["id"], id);
  EXPECT_EQ(run["sample_count"], "5") << "int64 as a string: the proto's JSON mapping";

  // Sweeps: two speeds of one forcing.
  ASSERT_EQ(
      Drumsim("sweep submit --scene " + tiny + " --forcing 0.8:120:a --omega 2 --omega 4 --watch"),
      0)
      << err_;
  const std::string sweep = FirstLine();
  // Item 9: sweep watch counts the points done (and estimates the rest).
  EXPECT_NE(out_.find("[1/2 done"), std::string::npos) << out_;
  EXPECT_NE(out_.find("[2/2 done]"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("sweep get " + sweep + " -o csv"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 3u) << out_;
  EXPECT_EQ(lines[0].rfind("point,forcing,amplitude_um,frequency_hz,omega_rpm,seed,state,", 0), 0u)
      << lines[0];
  EXPECT_NE(lines[0].find(",delta_k_min_gap_mean_j,"), std::string::npos) << lines[0];
  EXPECT_EQ(lines[1].rfind("0,a,0.8,120,2,", 0), 0u) << lines[1];
  // Each point names the build that ran it (the last column).
  EXPECT_EQ(lines[0].substr(lines[0].rfind(',') + 1), "build_version") << lines[0];
  EXPECT_NE(lines[1].substr(lines[1].rfind(',') + 1).find('+'), std::string::npos) << lines[1];
  ASSERT_EQ(Drumsim("sweep get " + sweep + " -o wide"), 0) << err_;
  EXPECT_NE(out_.find("GAP_MEAN_J"), std::string::npos) << out_;
  EXPECT_NE(out_.find("Omega_c per forcing"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("sweep get " + sweep), 0) << err_;
  EXPECT_EQ(out_.find("GAP_MEAN_J"), std::string::npos) << out_;
  EXPECT_NE(out_.find("Onset of continuous flow per forcing"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("sweep list -o csv"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 2u) << out_;
  EXPECT_EQ(lines[0], "id,name,state,forcings,speeds,done,fits,owner,preset,seeds,points");
  EXPECT_EQ(lines[1].rfind(sweep + ",,SUCCEEDED,1,2,2,", 0), 0u) << lines[1];
  ASSERT_EQ(Drumsim("sweep list --no-headers"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 1u) << out_;
  EXPECT_EQ(lines[0].rfind(sweep, 0), 0u) << out_;
  ASSERT_EQ(Drumsim("sweep list -o wide"), 0) << err_;
  EXPECT_NE(out_.find("PRESET"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("sweep list -o json"), 0) << err_;
  EXPECT_TRUE(nlohmann::json::parse(out_, nullptr, false).is_array()) << out_;
  // The sweep's points are runs: list -o wide names their sweep.
  ASSERT_EQ(Drumsim("list -o wide"), 0) << err_;
  EXPECT_NE(out_.find(sweep), std::string::npos) << out_;
}

// Item 3: `submit --name` is stored and shown by get and list, `list --name`
// filters (exactly, or by a prefix with a trailing '*'), a sweep's points are
// named <sweep name>/<forcing>/<omega>, and a run without a name shows none.
TEST_F(CliDaemonTest, RunsAndSweepsCarryANameThatListFilters) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  ASSERT_EQ(Drumsim("submit --wait --name calib-1 --scene " + tiny), 0) << err_;
  const std::string named = FirstLine();
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny), 0) << err_;
  const std::string unnamed = FirstLine();

  ASSERT_EQ(Drumsim("get " + named), 0) << err_;
  EXPECT_NE(out_.find("name:      calib-1\n"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("get " + unnamed), 0) << err_;
  EXPECT_NE(out_.find("name:      -\n"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("get " + named + " -o json"), 0) << err_;
  EXPECT_EQ(nlohmann::json::parse(out_, nullptr, false)["name"], "calib-1") << out_;

  ASSERT_EQ(Drumsim("list"), 0) << err_;
  std::vector<std::string> lines = Lines(out_);
  ASSERT_EQ(lines.size(), 3u) << out_;
  EXPECT_EQ(lines[0].rfind("ID ", 0), 0u);
  EXPECT_NE(lines[0].find("  NAME "), std::string::npos) << lines[0];
  EXPECT_NE(lines[2].find(" calib-1 "), std::string::npos) << "oldest last: " << out_;
  EXPECT_NE(lines[1].find(unnamed + "  -  "), std::string::npos) << "no name: -: " << out_;
  ASSERT_EQ(Drumsim("list --name calib-1 -o csv --no-headers"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 1u) << out_;
  EXPECT_EQ(lines[0].rfind(named + ",calib-1,SUCCEEDED,", 0), 0u) << out_;
  ASSERT_EQ(Drumsim("list --name calib --no-headers"), 0) << err_;
  EXPECT_EQ(out_, "") << "exact unless it ends in *";
  ASSERT_EQ(Drumsim("list --name 'cal*' --no-headers"), 0) << err_;
  EXPECT_EQ(Lines(out_).size(), 1u) << out_;

  ASSERT_EQ(Drumsim("sweep submit --name scan --scene " + tiny +
                    " --forcing 0.8:120:a --omega 2 --omega 4.5 --watch"),
            0)
      << err_;
  const std::string sweep = FirstLine();
  ASSERT_EQ(Drumsim("sweep get " + sweep), 0) << err_;
  EXPECT_NE(out_.find("name:      scan\n"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("sweep list -o csv --no-headers"), 0) << err_;
  EXPECT_EQ(out_.rfind(sweep + ",scan,", 0), 0u) << out_;
  ASSERT_EQ(Drumsim("list --name 'scan/*' -o csv --no-headers"), 0) << err_;
  lines = Lines(out_);
  ASSERT_EQ(lines.size(), 2u) << out_;
  EXPECT_NE(lines[0].find(",scan/a/4.5,"), std::string::npos) << "newest first: " << out_;
  EXPECT_NE(lines[1].find(",scan/a/2,"), std::string::npos) << out_;
  EXPECT_NE(lines[1].find("," + sweep), std::string::npos) << out_;

  // A name over 128 bytes is refused, naming the field.
  EXPECT_EQ(Drumsim("submit --scene " + tiny + " --name " + std::string(200, 'x')), 2);
  ExpectOneErrorFormat("a long name");
  EXPECT_NE(err_.find("name: 200 bytes is too long"), std::string::npos) << err_;
}

// Items 4, 5 and 8: `wait ID...` exits with the worst run's code, `cancel
// ID...` takes several ids, both binaries say their build version, and a
// refused connection names the address tried, where it came from and what to do.
TEST_F(CliDaemonTest, WaitCancelVersionAndARefusedConnectionSayWhatHappened) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  nlohmann::json bad = TinyScene(0.1, 0.001);
  bad["particles"]["explicit"][0]["velocity"] = {0.0, 0.0, -2000.0};
  const std::string blowup = Write("blowup.json", bad.dump());
  const std::string slow = Write("slow.json", TinyScene(600.0, 0.1).dump());
  ASSERT_EQ(Drumsim("submit --scene " + tiny), 0) << err_;
  const std::string good = FirstLine();
  ASSERT_EQ(Drumsim("submit --scene " + blowup), 0) << err_;
  const std::string failing = FirstLine();
  EXPECT_EQ(Drumsim("wait " + good + " " + failing), 3) << "the worst: FAILED\n" << err_;
  EXPECT_NE(out_.find(good + " SUCCEEDED\n"), std::string::npos) << out_;
  EXPECT_NE(out_.find(failing + " FAILED\n"), std::string::npos) << out_;

  ASSERT_EQ(Drumsim("submit --scene " + slow), 0) << err_;
  const std::string slow1 = FirstLine();
  ASSERT_EQ(Drumsim("submit --scene " + slow), 0) << err_;
  const std::string slow2 = FirstLine();
  EXPECT_EQ(Drumsim("wait " + slow1 + " --timeout 0.3"), 1) << "still running";
  ExpectOneErrorFormat("wait --timeout");
  EXPECT_NE(err_.find("--timeout 0.3"), std::string::npos) << err_;
  ASSERT_EQ(Drumsim("cancel " + slow1 + " " + slow2), 0) << err_;
  EXPECT_NE(out_.find(slow1 + " CANCEL"), std::string::npos) << out_;
  EXPECT_NE(out_.find(slow2 + " CANCEL"), std::string::npos) << out_;
  EXPECT_EQ(Drumsim("wait " + slow1 + " " + slow2 + " " + good), 4) << err_;
  EXPECT_EQ(Drumsim("wait " + good + " run-000000000000"), 5) << "an unknown id is the worst";

  ASSERT_EQ(Drumsim("--version"), 0);
  EXPECT_EQ(out_.rfind("drumsim 0.1.0+", 0), 0u) << out_;
  std::string daemon_out, daemon_err;
  ASSERT_EQ(RunCapturing(std::string(DRUMSIMD_PATH) + " --version", dir_.File("d.err"), &daemon_out,
                         &daemon_err),
            0);
  EXPECT_EQ(daemon_out.rfind("drumsimd 0.1.0+", 0), 0u) << daemon_out;
  // The same build version the summaries record.
  ASSERT_EQ(Drumsim("get " + good + " -o json"), 0);
  const std::string recorded =
      nlohmann::json::parse(out_, nullptr, false)["summary"].value("build_version", "");
  EXPECT_FALSE(recorded.empty()) << out_;
  EXPECT_NE(daemon_out.find(recorded), std::string::npos) << daemon_out << " vs " << recorded;

  const std::string nobody = "127.0.0.1:" + std::to_string(FreePort());
  EXPECT_EQ(Drumsim("list --timeout 2 --server " + nobody), 1);
  ExpectOneErrorFormat("no daemon");
  EXPECT_NE(err_.find("no drumsimd answered at " + nobody + " (--server)"), std::string::npos)
      << err_;
  EXPECT_NE(err_.find("DRUMSIM_SERVER"), std::string::npos) << err_;
  EXPECT_NE(err_.find("drumsimd --listen " + nobody), std::string::npos) << err_;
  EXPECT_EQ(Drumsim("get " + good + " --timeout 2", nobody), 1);
  EXPECT_NE(err_.find("at " + nobody + " ($DRUMSIM_SERVER)"), std::string::npos) << err_;
}

// Item 6: amplitudes take a unit (0.8um, 800nm, 8e-7m; bare = um), a bare
// number below 1e-3 is refused naming both readings, and plots spell the micro
// sign one way (U+00B5), never gnuplot's Symbol-font m.
TEST_F(CliDaemonTest, AmplitudesTakeUnitsAndATinyBareNumberIsRefused) {
  StartDaemon();
  ASSERT_EQ(Drumsim("model critical --amplitude 0.8"), 0) << err_;
  const std::string bare = out_;
  for (const char* a : {"0.8um", "800nm", "8e-7m", "0.0008mm", "0.8\u00b5m", "0.8\u03bcm"}) {
    ASSERT_EQ(Drumsim(std::string("model critical --amplitude ") + a), 0) << a << ": " << err_;
    EXPECT_EQ(out_, bare) << a;
  }
  EXPECT_EQ(Drumsim("model simulate --omega 2 --amplitude 800e-9"), 2);
  ExpectOneErrorFormat("a tiny bare amplitude");
  EXPECT_NE(err_.find("8e-13 m"), std::string::npos) << "read as um: " << err_;
  EXPECT_NE(err_.find("0.8 um"), std::string::npos) << "read as m: " << err_;
  EXPECT_NE(err_.find("800e-9m"), std::string::npos) << "what to write: " << err_;
  EXPECT_EQ(Drumsim("model critical --amplitude 2furlongs"), 2);
  EXPECT_NE(err_.find("--amplitude"), std::string::npos) << err_;

  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  EXPECT_EQ(Drumsim("sweep submit --scene " + tiny + " --forcing 800e-9:120 --omega 2"), 2);
  ExpectOneErrorFormat("--forcing 800e-9:120");
  EXPECT_NE(err_.find("--forcing 800e-9:120"), std::string::npos) << err_;
  EXPECT_NE(err_.find("8e-13 m"), std::string::npos) << err_;
  ASSERT_EQ(Drumsim("sweep submit --scene " + tiny + " --forcing 800nm:120:a --forcing 1.2:120:b " +
                    "--omega 2"),
            0)
      << err_;
  ASSERT_EQ(Drumsim("sweep get " + FirstLine() + " -o json"), 0) << err_;
  const nlohmann::json sweep = nlohmann::json::parse(out_, nullptr, false);
  ASSERT_TRUE(sweep.is_object()) << out_;
  EXPECT_DOUBLE_EQ(sweep["forcings"][0]["amplitude"].get<double>(), 8e-7) << "800nm in m";
  EXPECT_DOUBLE_EQ(sweep["forcings"][1]["amplitude"].get<double>(), 1.2e-6) << "bare: um";

  ASSERT_EQ(
      Drumsim("plot model --amplitude 800nm --omega 2 --t-end 20 --out " + dir_.File("model")), 0)
      << err_;
  std::ifstream gp(dir_.File("model.gp"));
  std::stringstream script;
  script << gp.rdbuf();
  EXPECT_NE(script.str().find("A = 0.8 um"), std::string::npos) << script.str();
  EXPECT_EQ(script.str().find("\u00b5"), std::string::npos) << "one spelling: um";
  EXPECT_EQ(script.str().find("{/Symbol m}"), std::string::npos);
}

// Item 7: an unknown scene key, flag or subcommand is named with the nearest
// known name ("did you mean"), for a local command and through the daemon alike.
TEST_F(CliDaemonTest, TyposGetTheNearestKnownName) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  struct Case {
    std::string args, says;
  };
  const std::vector<Case> cases = {
      {"submit --scene " + tiny + " --set drum.omega=3",
       "drum.omega: unknown scene key; did you mean drum.omega_rpm?"},
      {"scene check --set vibraton.amplitude=1e-6", "did you mean vibration?"},
      {"sumbit --scene " + tiny,
       "unknown subcommand 'sumbit' of `drumsim`; did you mean 'submit'?"},
      {"sweep lst", "unknown subcommand 'lst' of `drumsim sweep`; did you mean 'list'?"},
      {"bogus", "unknown subcommand 'bogus' of `drumsim`"},
      {"list --limt 3", "--limt: did you mean --limit?"},
      {"list --stat=QUEUED", "--stat: did you mean --state?"},
      {"plot kt --sample x.csv --out p", "--sample: did you mean --samples?"},
  };
  for (const Case& c : cases) {
    EXPECT_EQ(Drumsim(c.args), 2) << c.args << ": " << err_;
    ExpectOneErrorFormat(c.args);
    EXPECT_NE(err_.find(c.says), std::string::npos) << c.args << ": " << err_;
  }
  EXPECT_EQ(Drumsim("scene check --set drum.colour=3"), 2);
  EXPECT_EQ(err_.find("did you mean"), std::string::npos) << "nothing near: no guess: " << err_;
}

// Item 9, live output: `drumsim run` (on stderr) and `drumsim watch` (on
// stdout) share one renderer; piped, both start with the header naming each
// column and its unit, then the same rows in the same order (explicit
// particles: the local and the daemon's run are identical).
TEST_F(CliDaemonTest, RunAndWatchPrintOneHeaderAndOneColumnOrderWhenPiped) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny), 0) << err_;
  const std::string id = FirstLine();
  ASSERT_EQ(Drumsim("watch " + id), 0) << err_;
  const std::string watched = out_;
  const std::vector<std::string> lines = Lines(watched);
  ASSERT_EQ(lines.size(), 6u) << "a header and 5 samples: " << watched;
  EXPECT_EQ(lines[0],
            "# index time[s] step kinetic_translational[J] kinetic_rotational[J] "
            "kinetic_rigid[J] potential[J] com_x[m] com_y[m] com_z[m] surface_angle[deg] "
            "elastic_energy[J] contacts_per_particle wall_contacts_per_particle");
  EXPECT_EQ(lines[1].rfind("0 ", 0), 0u) << lines[1];
  ASSERT_EQ(Drumsim("watch " + id + " --no-headers"), 0) << err_;
  EXPECT_EQ(out_, watched.substr(lines[0].size() + 1));

  ASSERT_EQ(Drumsim("run --no-bed-cache --scene " + tiny + " --out " + dir_.File("local")), 0)
      << err_;
  std::string rendered;  // the live lines of the local run's stderr
  for (const std::string& line : Lines(err_)) {
    if (line.rfind("drumsim run:", 0) != 0 && line.rfind("warning:", 0) != 0) {
      rendered += line + "\n";
    }
  }
  EXPECT_EQ(rendered, watched);
}

// Item 9, logs: drumsimd logs in UTC with the zone, and one line per request
// with its request id, method and peer (server/guard/request_log_interceptor.h: debug
// for a read that succeeded, info for a refusal and for Create*/Cancel*).
TEST_F(CliDaemonTest, DaemonLogsAreUtcWithARequestIdAndPeerPerRequest) {
  StartDaemon({"--workers", "1", "--log-level", "debug"});
  ASSERT_EQ(Drumsim("list"), 0) << err_;
  EXPECT_EQ(Drumsim("get run-000000000000"), 5);
  const std::string log = daemon_->Log();
  std::istringstream lines(log);
  std::string first;
  ASSERT_TRUE(std::getline(lines, first)) << log;
  ASSERT_GT(first.size(), 24u) << first;
  EXPECT_EQ(first[23], 'Z') << "2026-12-18T13:59:33.776Z: " << first;
  EXPECT_NE(log.find(" debug rpc ListRuns req=d-"), std::string::npos) << log;
  EXPECT_NE(log.find(" peer=ipv4:127.0.0.1:"), std::string::npos) << log;
  EXPECT_NE(log.find(" info rpc GetRun req=d-"), std::string::npos) << log;
  EXPECT_NE(log.find("-> NOT_FOUND: "), std::string::npos) << log;
}

// Item 9, ParaView: snapshots carry particle ids, and each has the drum at that
// instant (cylinder and caps turned by Omega t, drum_NNNNNN.vtp) as part 1 of the .pvd.
TEST_F(CliDaemonTest, SnapshotsCarryIdsAndTheDrumAtEachInstant) {
  StartDaemon();
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  ASSERT_EQ(Drumsim("submit --wait --scene " + tiny +
                    " --set output.snapshot_interval=0.05 --set drum.omega_rpm=20"),
            0)
      << err_;
  const std::string dir = dir_.path() + "/snapshots/" + FirstLine();
  auto read = [](const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  const std::string grains = read(dir + "/snapshot_000000.vtp");
  EXPECT_NE(grains.find("Name=\"id\""), std::string::npos) << grains.substr(0, 600);
  const std::string pvd = read(dir + "/snapshots.pvd");
  EXPECT_NE(pvd.find("part=\"1\" file=\"drum_000000.vtp\""), std::string::npos) << pvd;
  EXPECT_NE(pvd.find("part=\"1\" file=\"drum_000001.vtp\""), std::string::npos) << pvd;
  const std::string drum0 = read(dir + "/drum_000000.vtp");
  const std::string drum1 = read(dir + "/drum_000001.vtp");
  EXPECT_NE(drum0.find("Name=\"segment\""), std::string::npos) << drum0.substr(0, 600);
  EXPECT_NE(drum0.find("NumberOfPolys=\"50\""), std::string::npos) << "48 quads and 2 caps";
  // The first cylinder point: (x, R cos(Omega t), R sin(Omega t)) with R = 25 mm.
  auto first_point = [](const std::string& vtp) {
    const size_t at = vtp.find("format=\"ascii\">\n") + 16;
    std::istringstream in(vtp.substr(at));
    double x = 0, y = 0, z = 0;
    in >> x >> y >> z;
    return std::vector<double>{x, y, z};
  };
  const std::vector<double> p0 = first_point(drum0), p1 = first_point(drum1);
  EXPECT_NEAR(p0[1], 0.025, 1e-9);
  EXPECT_NEAR(p0[2], 0.0, 1e-9);
  const double turned = 20 * 2 * 3.14159265358979 / 60 * 0.05;  // rad at t = 0.05 s
  EXPECT_NEAR(p1[1], 0.025 * std::cos(turned), 1e-6);
  EXPECT_NEAR(p1[2], 0.025 * std::sin(turned), 1e-6);
}

// Item 9, plots to publish: Delta K_min in units of m g d, a colour-blind-safe
// colour and a distinct marker per forcing, Omega_c lines labelled with their
// value, no "nan" in any caption, the CSV beside every plot.
TEST_F(CliDaemonTest, HingePlotsAreInUnitsOfMgdWithDistinctSeriesAndNoNan) {
  StartDaemon();
  auto read = [](const std::string& path) {
    std::ifstream in(path);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  auto captions = [](const std::string& gp) {  // the lines with text a reader sees
    std::string out;
    for (const std::string& line : Lines(gp)) {
      if (line.find("title") != std::string::npos || line.rfind("set label", 0) == 0 ||
          line.rfind("set ylabel", 0) == 0 || line.rfind("set xlabel", 0) == 0) {
        out += line + "\n";
      }
    }
    return out;
  };
  const std::string csv =
      Write("sweep.csv",
            "forcing,omega,delta_k_min\na,1,1e-9\na,3,1e-9\na,5,4e-8\na,7,8e-8\n"
            "b,1,2e-9\nb,3,3e-8\nb,5,7e-8\nb,7,1.1e-7\n");
  ASSERT_EQ(Drumsim("plot hinge --csv " + csv + " --out " + dir_.File("hinge")), 0) << err_;
  const std::string gp = read(dir_.File("hinge.gp"));
  const std::string text = captions(gp);
  EXPECT_NE(text.find("/ (m g d),  m g d = 1.284e-08 J"), std::string::npos) << text;
  EXPECT_NE(text.find("set label 1 '{/Symbol W}_c = "), std::string::npos) << text;
  EXPECT_EQ(text.find("nan"), std::string::npos) << text;
  EXPECT_NE(gp.find("pt 7 ps 1.3 lc rgb '#0072B2'"), std::string::npos) << gp;
  EXPECT_NE(gp.find("pt 5 ps 1.3 lc rgb '#D55E00'"), std::string::npos) << gp;
  std::istringstream rows(read(dir_.File("hinge_mgd.csv")));  // what is drawn
  std::string header, first;
  std::getline(rows, header);
  std::getline(rows, first);
  EXPECT_EQ(header, "forcing,omega,delta_k_min_mgd,fitted_mgd,mgd_j");
  EXPECT_EQ(first.rfind("a,1,0.0778", 0), 0u) << "1e-9 J / 1.284e-8 J: " << first;
  EXPECT_EQ(Drumsim("plot hinge --csv " + csv + " --out " + dir_.File("h2") + " --energy-scale 0"),
            2);

  // Open interval ends (low_open/high_open, as plot sweep's _points.csv has them)
  // are arrows past Omega_c, not bar ends.
  const std::string crit = Write("crit.csv",
                                 "amplitude,omega_c,omega_c_low,omega_c_high,low_open,high_open\n"
                                 "0,4.2,3.9,4.5,0,0\n0.6,4.1,3.0,4.4,1,0\n0.8,3.8,3.4,5,0,1\n");
  ASSERT_EQ(Drumsim("plot critical --csv " + crit + " --out " + dir_.File("critplot")), 0) << err_;
  const std::string crit_gp = read(dir_.File("critplot.gp"));
  EXPECT_NE(crit_gp.find("set arrow 100 from 0.6, 4.1 to 0.6, 3 head"), std::string::npos)
      << crit_gp;
  EXPECT_NE(crit_gp.find("set arrow 101 from 0.8, 3.8 to 0.8, 5 head"), std::string::npos)
      << crit_gp;
  EXPECT_NE(crit_gp.find("\n0.6 4.1 4.1 4.4\n"), std::string::npos) << "the bar stops at Omega_c";
  EXPECT_EQ(captions(crit_gp).find("nan"), std::string::npos);

  // From the daemon: a sweep whose fits have no transition still has no "nan".
  const std::string tiny = Write("tiny.json", TinyScene(0.05, 0.01).dump());
  ASSERT_EQ(Drumsim("sweep submit --scene " + tiny +
                    " --forcing 0.8:120:a --forcing 0.4:120:b --omega 2 --omega 4 --watch"),
            0)
      << err_;
  ASSERT_EQ(Drumsim("plot sweep " + FirstLine() + " --out " + dir_.File("sw")), 0) << err_;
  for (const char* plot : {"sw_hinge.gp", "sw_critical.gp"}) {
    const std::string c = captions(read(dir_.File(plot)));
    EXPECT_EQ(c.find("nan"), std::string::npos) << plot << ":\n" << c;
    EXPECT_EQ(c.find("{/Symbol m}"), std::string::npos) << plot;
  }
  EXPECT_NE(read(dir_.File("sw_hinge.gp")).find("m g d = "), std::string::npos);
  for (const char* file :
       {"sw_hinge.csv", "sw_hinge_mgd.csv", "sw_hinge_fits.csv", "sw_critical.csv"}) {
    EXPECT_FALSE(read(dir_.File(file)).empty()) << file;
  }
}

}  // namespace
}  // namespace drum::cli_test

namespace drum::cli_test {
namespace {

// The exit map for an unknown run and an unreadable file (docs/cli.md): an
// unknown run prints nothing on stdout and exits 5; a file that cannot be read
// (a directory, a missing --ca) exits 1 with IO_ERROR.
TEST_F(CliDaemonTest, UnknownRunsAndUnreadableFilesExitAsTheMapSays) {
  StartDaemon();
  for (const std::string args :
       {"export run-000000000000", "get run-000000000000", "get run-000000000000 -o json",
        "wait run-000000000000", "watch run-000000000000", "cancel run-000000000000"}) {
    EXPECT_EQ(Drumsim(args), 5) << args << "\n" << err_;
    EXPECT_EQ(out_, "") << args;
    ExpectOneErrorFormat(args);
  }
  for (const std::string args :
       {std::string("scene check --scene /"), "submit --scene " + dir_.path(),
        "list --ca " + dir_.File("missing-ca.pem"), "list --ca " + dir_.path()}) {
    EXPECT_EQ(Drumsim(args), 1) << args << "\n" << err_;
    ExpectOneErrorFormat(args);
    EXPECT_EQ(err_.rfind("drumsim: error: IO_ERROR: ", 0), 0u) << args << ": " << err_;
  }
}

}  // namespace
}  // namespace drum::cli_test
