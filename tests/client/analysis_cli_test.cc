// The analysis commands of the `drumsim` binary, end to end (no daemon): the
// model's RK4 solution and Hopf curve, the hinge fit of a CSV (with the
// service's regime veto), the per-run K(t) plot with the run's own steady
// window, every plot's SVG/PNG/CSV/script outputs, and `analyze --stop decided`
// against a real decided run. Exit codes as
// documented (0 ok, 2 invalid input naming the field).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "tests/client/cli_runner.h"

namespace {

namespace fs = std::filesystem;

class AnalysisCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("drumsim-cli-" +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "-" +
            std::to_string(::getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // Runs `drumsim ARGS`; stdout into out_, stderr into err_; returns the exit code.
  int Drumsim(const std::string& args) {
    return drum::cli_test::RunCapturing(std::string(DRUMSIM_PATH) + " " + args,
                                        (dir_ / "stderr.txt").string(), &out_, &err_);
  }
  std::string File(const std::string& name) const { return (dir_ / name).string(); }
  void Write(const std::string& name, const std::string& text) const {
    std::ofstream(File(name)) << text;
  }
  // PREFIX.svg, PREFIX.png (PNG magic), PREFIX.gp and PREFIX.csv exist and are not empty.
  void ExpectPlotFiles(const std::string& prefix) const {
    for (const char* ext : {".svg", ".png", ".gp", ".csv"}) {
      const fs::path p = prefix + ext;
      ASSERT_TRUE(fs::exists(p)) << p;
      EXPECT_GT(fs::file_size(p), 100u) << p;
    }
    std::ifstream png(prefix + ".png", std::ios::binary);
    char magic[8] = {};
    png.read(magic, 8);
    EXPECT_EQ(std::string(magic + 1, 3), "PNG");
    std::ifstream svg(prefix + ".svg");
    std::stringstream ss;
    ss << svg.rdbuf();
    EXPECT_NE(ss.str().find("<svg"), std::string::npos);
  }

  fs::path dir_;
  std::string out_, err_;
};

TEST_F(AnalysisCliTest, ModelSimulatePrintsRk4CsvWithItsErrorEstimate) {
  ASSERT_EQ(Drumsim("model simulate --amplitude 0.8 --omega 2 --t-end 20 --dt 0.01 --every 100"), 0)
      << err_;
  EXPECT_EQ(out_.rfind("t,u,v\n", 0), 0u) << out_;
  int rows = 0;
  for (char c : out_) rows += c == '\n';
  EXPECT_EQ(rows, 1 + 21) << out_;  // header + t = 0, 1, ..., 20
  EXPECT_NE(err_.find("error_estimate="), std::string::npos) << err_;
  EXPECT_EQ(Drumsim("model simulate --amplitude -1 --omega 2"), 2);
  EXPECT_NE(err_.find("amplitude"), std::string::npos) << err_;
}

TEST_F(AnalysisCliTest, ModelCriticalGivesTheStudysCurveAndSaysWhenNoDiscreteRegimeExists) {
  ASSERT_EQ(Drumsim("model critical --amplitude 0.8"), 0) << err_;
  EXPECT_NE(out_.find("3.78315"), std::string::npos)
      << out_;  // docs/science.md section 6 parameters
  EXPECT_NE(out_.find("A_max = 1.10705 um"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("model critical --amplitude 1.2"), 0);
  EXPECT_NE(out_.find("no discrete regime for any Omega >= 0"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("model critical --amplitude-min 0 --amplitude-max 1.2 --points 4 --csv"), 0);
  EXPECT_EQ(out_.rfind("amplitude,omega_c_upper,omega_c_lower,discrete\n", 0), 0u) << out_;
  EXPECT_NE(out_.find("0,4.20234"), std::string::npos) << out_;
  EXPECT_NE(out_.find("1.2,nan,nan,0"), std::string::npos) << out_;
  EXPECT_EQ(Drumsim("model critical --amplitude 0.8 --r2 -1"), 2);
  EXPECT_NE(err_.find("r2 = -1"), std::string::npos) << err_;
}

TEST_F(AnalysisCliTest, FitCsvFindsTheBreakAndHonoursTheRunsRegimes) {
  // A hinge at 4.3 rpm: flat 1e-9 J below, slope 2e-8 J/rpm above.
  std::ostringstream hinge;
  hinge << "omega,delta_k_min\n";
  for (double w = 1; w <= 8; w += 1)
    hinge << w << "," << (w < 4.3 ? 1e-9 : 1e-9 + 2e-8 * (w - 4.3)) << "\n";
  Write("hinge.csv", hinge.str());
  ASSERT_EQ(Drumsim("fit --csv " + File("hinge.csv")), 0) << err_;
  EXPECT_NE(out_.find("outcome: transition"), std::string::npos) << out_;
  EXPECT_NE(out_.find("Omega_c = 4.3"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("fit --csv " + File("hinge.csv") + " -o json"), 0);
  EXPECT_NE(out_.find("\"omega_c\": 4.3"), std::string::npos) << out_;

  // Rising from the slowest speed on: "continuous everywhere", unless the
  // slowest run was itself discrete (its regime column), as in the service.
  std::ostringstream rising;
  rising << "omega,delta_k_min,regime\n";
  const double y[] = {0.2e-8, 1.1e-8, 1.9e-8, 3.2e-8, 4.0e-8, 5.1e-8};
  for (int i = 0; i < 6; ++i)
    rising << 1.5 + i << "," << y[i] << "," << (i == 0 ? "discrete" : "continuous") << "\n";
  Write("rising.csv", rising.str());
  std::string no_regime = rising.str();
  for (const char* r : {",discrete", ",continuous", ",regime"}) {
    for (size_t at; (at = no_regime.find(r)) != std::string::npos;)
      no_regime.erase(at, std::string(r).size());
  }
  Write("rising_plain.csv", no_regime);
  ASSERT_EQ(Drumsim("fit --csv " + File("rising_plain.csv")), 0) << err_;
  EXPECT_NE(out_.find("outcome: continuous_everywhere"), std::string::npos) << out_;
  ASSERT_EQ(Drumsim("fit --csv " + File("rising.csv")), 0) << err_;
  EXPECT_NE(out_.find("outcome: transition"), std::string::npos) << out_;

  Write("bad.csv", "omega,dk\n1,2\n");
  EXPECT_EQ(Drumsim("fit --csv " + File("bad.csv")), 2);
  EXPECT_NE(err_.find("delta_k_min"), std::string::npos) << err_;
  Write("bad_regime.csv", "omega,delta_k_min,regime\n1,0,stuck\n2,0,\n3,1,\n");
  EXPECT_EQ(Drumsim("fit --csv " + File("bad_regime.csv")), 2);
  EXPECT_NE(err_.find("regime = 'stuck'"), std::string::npos) << err_;
}

TEST_F(AnalysisCliTest, PlotsWriteSvgPngScriptAndCsv) {
  // K(t) of a local run: the plot takes the run's own steady window from summary.json.
  Write("pair.json",
        R"({"particles": {"explicit": [{"position": [0, 0.001, -0.02]}, {"position": [0, -0.001, )"
        R"(-0.02]}]},
                         "time": {"duration": 0.05, "sample_interval": 0.001},
                         "analysis": {"steady_window_start": 0.2, "steady_window_end": 0.6}})");
  ASSERT_EQ(Drumsim("run --scene " + File("pair.json") + " --no-bed-cache --out " + File("run")), 0)
      << err_;
  ASSERT_EQ(Drumsim("plot kt --samples " + File("run/samples.csv") + " --out " + File("kt")), 0)
      << err_;
  EXPECT_NE(err_.find("steady window 0.2-0.6 of the run"), std::string::npos) << err_;
  ExpectPlotFiles(File("kt"));
  std::ifstream kt_csv(File("kt.csv"));
  std::string header;
  std::getline(kt_csv, header);
  EXPECT_EQ(header, "time,kinetic_translational,kinetic_rigid,excess,in_window");

  Write("sweep.csv",
        "forcing,omega,delta_k_min\na,1,1e-9\na,3,1e-9\na,5,4e-8\na,7,8e-8\nb,1,2e-9\nb,3,3e-8\nb,"
        "5,7e-8\nb,7,1.1e-7\n");
  ASSERT_EQ(Drumsim("plot hinge --csv " + File("sweep.csv") + " --out " + File("hinge")), 0)
      << err_;
  ExpectPlotFiles(File("hinge"));
  Write("crit.csv",
        "amplitude,omega_c,omega_c_low,omega_c_high\n0,4.2,3.9,4.5\n0.6,4.1,3.8,4.4\n0.8,3.8,3.4,4."
        "1\n1.0,2.6,2.0,3.1\n");
  ASSERT_EQ(Drumsim("plot critical --csv " + File("crit.csv") + " --out " + File("critical")), 0)
      << err_;
  ExpectPlotFiles(File("critical"));
  ASSERT_EQ(
      Drumsim("plot model --amplitude 0.8 --omega 2 --omega 10 --t-end 60 --out " + File("model")),
      0)
      << err_;
  ExpectPlotFiles(File("model"));
  // A prefix that would overwrite the input is refused.
  EXPECT_EQ(Drumsim("plot hinge --csv " + File("sweep.csv") + " --out " + File("sweep")), 2);
}

// `analyze DIR --stop decided` over a full-length local run says where the same
// run under time.stop = decided stops, and with what answer: a real decided run
// of the same scene stops there, with that verdict, regime and Delta K_min.
TEST_F(AnalysisCliTest, AnalyzeStopDecidedOverAFullRunEqualsARealDecidedRun) {
  Write("bed.json", R"({"particles": {"count": 150},
                        "drum": {"diameter": 0.02, "length": 0.005, "omega_rpm": 30},
                        "vibration": {"amplitude": 0},
                        "filling": {"settle_kinetic_per_particle": 1e-5},
                        "time": {"duration": 1.0, "sample_interval": 0.01,
                                 "decided_flow_turns": 0.05, "decided_gaps": 2}})");
  const std::string beds = " --bed-cache " + File("beds");
  ASSERT_EQ(Drumsim("run --scene " + File("bed.json") + beds + " --out " + File("full")), 0)
      << err_;
  ASSERT_EQ(Drumsim("run --scene " + File("bed.json") + beds + " --set time.stop=decided --out " +
                    File("decided")),
            0)
      << err_;
  std::ifstream summary_file(File("decided/summary.json"));
  const nlohmann::json real = nlohmann::json::parse(summary_file, nullptr, false);
  ASSERT_TRUE(real.is_object());
  ASSERT_EQ(real["stop_reason"], "decided") << real.dump();
  std::ifstream samples_file(File("decided/samples.csv"));
  std::string line;
  size_t rows = 0;
  while (std::getline(samples_file, line)) rows += line.empty() ? 0 : 1;
  --rows;  // the header

  ASSERT_EQ(Drumsim("analyze " + File("full") + " --stop decided -o json"), 0) << err_;
  const nlohmann::json a = nlohmann::json::parse(out_, nullptr, false);
  ASSERT_TRUE(a.is_object()) << out_;
  const nlohmann::json& d = a["decided"];
  EXPECT_EQ(d["stop"], "decided");
  EXPECT_EQ(d["verdict"], real["stop_verdict"]);
  EXPECT_EQ(d["samples"].get<size_t>(), rows);
  EXPECT_DOUBLE_EQ(d["time_s"].get<double>(), real["stop_time"].get<double>());
  EXPECT_EQ(d["steps"].get<int64_t>(), real["steps"].get<int64_t>());
  EXPECT_EQ(d["regime"], real["regime"]);
  EXPECT_EQ(d["regime_strict"], real["regime_strict"]);
  EXPECT_EQ(d["gaps"].get<int64_t>(), real["gaps"].get<int64_t>());
  if (real["delta_k_min"].is_number()) {
    EXPECT_DOUBLE_EQ(d["delta_k_min_j"].get<double>(), real["delta_k_min"].get<double>());
  } else {
    EXPECT_TRUE(d["delta_k_min_j"].is_null());
  }
  EXPECT_EQ(a["full"]["stop"], "length");
  EXPECT_EQ(a["full"]["samples"].get<size_t>(), 100u);
  EXPECT_GT(a["particle_steps_saved_fraction"].get<double>(), 0.0);

  // The same replay over the decided run's own samples stops at its last sample.
  ASSERT_EQ(Drumsim("analyze " + File("decided/samples.csv") + " --stop decided -o json"), 0)
      << err_;
  const nlohmann::json again = nlohmann::json::parse(out_, nullptr, false);
  EXPECT_EQ(again["decided"]["samples"].get<size_t>(), rows);
  EXPECT_EQ(again["full"]["stop"], "decided");

  // Text output: both rows; a folder without summary.json is refused.
  ASSERT_EQ(Drumsim("analyze " + File("full") + " --stop decided"), 0) << err_;
  EXPECT_NE(out_.find("\nfull "), std::string::npos) << out_;
  EXPECT_NE(out_.find("\ndecided "), std::string::npos) << out_;
  EXPECT_NE(out_.find("particle-steps saved"), std::string::npos) << out_;
  fs::create_directories(File("bare"));
  fs::copy_file(File("full/samples.csv"), File("bare/samples.csv"));
  EXPECT_EQ(Drumsim("analyze " + File("bare") + " --stop decided"), 2) << err_;
  EXPECT_NE(err_.find("summary.json"), std::string::npos) << err_;
}

}  // namespace
