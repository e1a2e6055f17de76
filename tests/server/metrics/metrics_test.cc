// drumsimd --metrics-listen against the real binary (tests/server/test_util.h):
// the /metrics page agrees with ListRuns, Debian's `promtool check metrics`
// accepts it, and a real Prometheus (Debian's prometheus) scrapes it once and
// answers a query on drumsim_runs. Label: metrics.
#include <gtest/gtest.h>
#include <httplib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "server/daemon/daemon_config.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using server::DaemonArgs;
using server::ParseDaemonArgs;

std::string Scrape(int port, int* status) {
  httplib::Client c("127.0.0.1", port);
  c.set_read_timeout(30, 0);
  auto res = c.Get("/metrics");
  *status = res ? res->status : -1;
  return res ? res->body : "";
}

// The value of the series `name{labels}` (labels as written, "" for none); -1 if absent.
double Value(const std::string& text, const std::string& series) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(series + " ", 0) == 0) return std::stod(line.substr(series.size() + 1));
  }
  return -1;
}

int64_t CountByListRuns(DrumClient& client, drum::v1::RunState state) {
  drum::v1::ListRunsRequest r;
  r.set_state(state);
  r.set_page_size(1000);
  int64_t n = 0;
  for (;;) {
    auto list = client.ListRuns(r);
    EXPECT_TRUE(list.ok()) << list.status().ToString();
    if (!list.ok()) return -1;
    n += list->runs_size();
    if (list->next_page_token().empty()) return n;
    r.set_page_token(list->next_page_token());
  }
}

int Shell(const std::string& command) {
  const int status = std::system(command.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

class MetricsTest : public ::testing::Test {
 protected:
  void TearDown() override {
    if (HasFailure() && daemon_)
      std::fprintf(stderr, "--- drumsimd log ---\n%s\n", daemon_->Log().c_str());
  }
  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(MetricsTest, PageAgreesWithListRunsPassesPromtoolAndPrometheusScrapesIt) {
  const int port = FreePort();
  daemon_ = std::make_unique<DaemonProcess>(
      dir_.path(), std::vector<std::string>{"--workers", "1", "--metrics-listen",
                                            "127.0.0.1:" + std::to_string(port)});
  daemon_->Start();
  ASSERT_TRUE(daemon_->WaitServing(30)) << daemon_->Log();
  DrumClient::Options o;
  o.server = daemon_->address();
  o.timeout_seconds = 30;
  DrumClient client(o);

  // One run that succeeds, one cancelled while queued behind a long one.
  drum::v1::CreateRunRequest shortRun, longRun;
  shortRun.set_scene_json(TinyScene(0.1, 0.005).dump());
  longRun.set_scene_json(TinyScene(600, 0.01).dump());
  auto a = client.CreateRun(shortRun);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  auto watched = client.WatchRun(
      [&] {
        drum::v1::WatchRunRequest w;
        w.set_run_id(a->id());
        return w;
      }(),
      [](const drum::v1::WatchRunResponse&) { return true; });
  ASSERT_TRUE(watched.ok()) << watched.status().ToString();
  ASSERT_EQ(watched->state(), drum::v1::RUN_STATE_SUCCEEDED);
  auto b = client.CreateRun(longRun);
  auto c = client.CreateRun(longRun);
  ASSERT_TRUE(b.ok() && c.ok());
  ASSERT_TRUE(client.CancelRun(c->id()).ok());

  int status = 0;
  const std::string text = Scrape(port, &status);
  ASSERT_EQ(status, 200) << text;
  for (const auto& [state, name] : std::vector<std::pair<drum::v1::RunState, std::string>>{
           {drum::v1::RUN_STATE_QUEUED, "queued"},
           {drum::v1::RUN_STATE_RUNNING, "running"},
           {drum::v1::RUN_STATE_SUCCEEDED, "succeeded"},
           {drum::v1::RUN_STATE_FAILED, "failed"},
           {drum::v1::RUN_STATE_CANCELLED, "cancelled"}}) {
    // The long run may move from QUEUED to RUNNING between the scrape and the
    // list: compare the two of them summed, the others exactly.
    if (state == drum::v1::RUN_STATE_QUEUED || state == drum::v1::RUN_STATE_RUNNING) continue;
    EXPECT_EQ(Value(text, "drumsim_runs{state=\"" + name + "\"}"), CountByListRuns(client, state))
        << name << "\n"
        << text;
  }
  EXPECT_EQ(Value(text, "drumsim_runs{state=\"queued\"}") +
                Value(text, "drumsim_runs{state=\"running\"}"),
            CountByListRuns(client, drum::v1::RUN_STATE_QUEUED) +
                CountByListRuns(client, drum::v1::RUN_STATE_RUNNING));
  EXPECT_EQ(Value(text, "drumsim_runs{state=\"succeeded\"}"), 1);
  EXPECT_EQ(Value(text, "drumsim_runs{state=\"cancelled\"}"), 1);
  EXPECT_EQ(Value(text, "drumsim_rpcs_total{method=\"CreateRun\",code=\"OK\"}"), 3) << text;
  EXPECT_EQ(Value(text, "drumsim_rpcs_total{method=\"WatchRun\",code=\"OK\"}"), 1) << text;
  EXPECT_EQ(Value(text, "drumsim_rpc_duration_seconds_count{method=\"CreateRun\"}"), 3) << text;
  EXPECT_GE(Value(text, "drumsim_samples_stored_total"), watched->sample_count()) << text;
  EXPECT_GT(Value(text, "drumsim_particle_steps_total"), 0) << text;
  EXPECT_GE(Value(text, "drumsim_worker_processes_started_total"), 1) << text;
  EXPECT_EQ(Value(text, "drumsim_worker_processes_failed_total"), 0) << text;
  EXPECT_GT(Value(text, "drumsim_store_size_bytes"), 0) << text;
  EXPECT_GE(Value(text, "drumsim_running_attempts{executor=\"local\"}"), 0) << text;
  EXPECT_GE(Value(text, "drumsim_queue_length"), 0) << text;

  // promtool (Debian's prometheus package) validates the exposition.
  const std::string file = dir_.File("metrics.txt");
  std::ofstream(file) << text;
  ASSERT_EQ(Shell("command -v promtool >/dev/null"), 0)
      << "promtool is not installed (apt-get install prometheus; deploy/install-deps.sh)";
  EXPECT_EQ(Shell("promtool check metrics < " + file + " > " + dir_.File("promtool.out") + " 2>&1"),
            0)
      << std::ifstream(dir_.File("promtool.out")).rdbuf();

  // A real Prometheus scrapes the page and answers a query on drumsim_runs.
  ASSERT_EQ(Shell("command -v prometheus >/dev/null"), 0) << "prometheus is not installed";
  const int prom_port = FreePort();
  std::ofstream(dir_.File("prometheus.yml"))
      << "global:\n  scrape_interval: 1s\nscrape_configs:\n  - job_name: drumsimd\n"
         "    static_configs:\n      - targets: ['127.0.0.1:"
      << port << "']\n";
  const pid_t prom = fork();
  if (prom == 0) {
    const std::string config = "--config.file=" + dir_.File("prometheus.yml");
    const std::string tsdb = "--storage.tsdb.path=" + dir_.File("tsdb");
    const std::string web = "--web.listen-address=127.0.0.1:" + std::to_string(prom_port);
    std::freopen(dir_.File("prometheus.log").c_str(), "w", stderr);
    execlp("prometheus", "prometheus", config.c_str(), tsdb.c_str(), web.c_str(),
           static_cast<char*>(nullptr));
    _exit(127);
  }
  ASSERT_GT(prom, 0);
  nlohmann::json answer;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < deadline) {
    httplib::Client pc("127.0.0.1", prom_port);
    auto res = pc.Get("/api/v1/query?query=drumsim_runs");
    if (res && res->status == 200) {
      answer = nlohmann::json::parse(res->body, nullptr, false);
      if (answer.is_object() && answer.value("status", "") == "success" &&
          answer["data"]["result"].size() == 5) {
        break;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  kill(prom, SIGTERM);
  waitpid(prom, nullptr, 0);
  ASSERT_EQ(answer["data"]["result"].size(), 5u)
      << answer.dump() << "\n"
      << std::ifstream(dir_.File("prometheus.log")).rdbuf();
  std::map<std::string, double> by_state;
  for (const auto& r : answer["data"]["result"]) {
    EXPECT_EQ(r["metric"]["job"], "drumsimd");
    by_state[r["metric"]["state"].get<std::string>()] = std::stod(r["value"][1].get<std::string>());
  }
  EXPECT_EQ(by_state["succeeded"], 1);
  EXPECT_EQ(by_state["cancelled"], 1);
  EXPECT_EQ(by_state["failed"], 0);
  EXPECT_EQ(by_state["queued"] + by_state["running"], 1);
  ASSERT_TRUE(client.CancelRun(b->id()).ok());
}

TEST(MetricsConfigTest, OffByDefaultAndNoPlainNonLoopbackAddress) {
  DaemonArgs plain = ParseDaemonArgs({"drumsimd"});
  ASSERT_FALSE(plain.exit_now) << plain.message;
  EXPECT_EQ(plain.config.metrics_listen, "");
  DaemonArgs refused = ParseDaemonArgs({"drumsimd", "--metrics-listen", "0.0.0.0:9464"});
  EXPECT_TRUE(refused.exit_now);
  EXPECT_EQ(refused.exit_code, 2);
  EXPECT_NE(refused.message.find("metrics_listen 0.0.0.0:9464: not a loopback address"),
            std::string::npos)
      << refused.message;
  DaemonArgs insecure =
      ParseDaemonArgs({"drumsimd", "--metrics-listen", "0.0.0.0:9464", "--insecure"});
  EXPECT_EQ(insecure.config.metrics_listen, "0.0.0.0:9464") << insecure.message;
  DaemonArgs loopback = ParseDaemonArgs({"drumsimd", "--metrics-listen", "127.0.0.1:9464"});
  ASSERT_FALSE(loopback.exit_now) << loopback.message;
  EXPECT_EQ(loopback.config.metrics_listen, "127.0.0.1:9464");
}

}  // namespace
}  // namespace drum::server_test
