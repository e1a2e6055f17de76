#include "server/daemon/daemon_config.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/server/test_util.h"

namespace drum::server {
namespace {

TEST(DaemonConfigTest, DefaultsFollowXdgDataHome) {
  const char* old = std::getenv("XDG_DATA_HOME");
  std::string saved = old != nullptr ? old : "";
  setenv("XDG_DATA_HOME", "/srv/data", 1);
  EXPECT_EQ(DefaultStorePath(), "/srv/data/drumsim/drumsim.db");
  unsetenv("XDG_DATA_HOME");
  setenv("HOME", std::getenv("HOME") != nullptr ? std::getenv("HOME") : "/root", 1);
  EXPECT_EQ(DefaultStorePath(),
            std::string(std::getenv("HOME")) + "/.local/share/drumsim/drumsim.db");
  if (old != nullptr) setenv("XDG_DATA_HOME", saved.c_str(), 1);

  DaemonArgs args = ParseDaemonArgs({"drumsimd", "--store", "/var/lib/drumsim/x.db"});
  ASSERT_FALSE(args.exit_now) << args.message;
  EXPECT_EQ(args.config.listen, "127.0.0.1:50051");
  EXPECT_GE(args.config.workers, 1);
  EXPECT_EQ(args.config.bed_cache, "/var/lib/drumsim/beds");
  EXPECT_EQ(args.config.queue_limit, 1000);
  EXPECT_FALSE(args.config.reflection);
}

TEST(DaemonConfigTest, FlagsWinOverTheConfigFile) {
  server_test::TempDir dir;
  std::ofstream(dir.File("c.toml")) << "listen = \"0.0.0.0:6000\"\nworkers = 3\nqueue-limit = 5\n"
                                       "reflection = true\nstore = \"/data/a.db\"\n"
                                       "log-level = \"debug\"\ninsecure = true\n";
  DaemonArgs args = ParseDaemonArgs(
      {"drumsimd", "--config", dir.File("c.toml"), "--workers", "7", "--bed-cache", "/tmp/beds"});
  ASSERT_FALSE(args.exit_now) << args.message;
  EXPECT_EQ(args.config.listen, "0.0.0.0:6000");
  EXPECT_EQ(args.config.workers, 7);
  EXPECT_EQ(args.config.queue_limit, 5);
  EXPECT_TRUE(args.config.reflection);
  EXPECT_EQ(args.config.store, "/data/a.db");
  EXPECT_EQ(args.config.bed_cache, "/tmp/beds");
  EXPECT_EQ(args.config.log_level, "debug");

  // The printed config reads back as the same config.
  std::ofstream(dir.File("p.toml")) << ConfigToToml(args.config);
  DaemonArgs round = ParseDaemonArgs({"drumsimd", "--config", dir.File("p.toml")});
  ASSERT_FALSE(round.exit_now) << round.message;
  EXPECT_EQ(ConfigToToml(round.config), ConfigToToml(args.config));
}

TEST(DaemonConfigTest, TomlConfigIsReadAndFlagsWin) {
  server_test::TempDir dir;
  std::ofstream(dir.File("c.toml")) << "# a comment\n"
                                       "listen = \"0.0.0.0:6000\"\n"
                                       "workers = 3\n"
                                       "queue-limit = 5 # trailing comment\n"
                                       "reflection = true\n"
                                       "no-reuse-results = true\n"
                                       "max-samples = 77\n"
                                       "insecure = true\n";
  DaemonArgs args = ParseDaemonArgs({"drumsimd", "--config", dir.File("c.toml"), "--workers", "7"});
  ASSERT_FALSE(args.exit_now) << args.message;
  EXPECT_TRUE(args.warning.empty()) << args.warning;
  EXPECT_EQ(args.config.listen, "0.0.0.0:6000");
  EXPECT_EQ(args.config.workers, 7);
  EXPECT_EQ(args.config.queue_limit, 5);
  EXPECT_TRUE(args.config.reflection);
  EXPECT_FALSE(args.config.reuse_results);
  EXPECT_EQ(args.config.limits.cost.max_samples, 77);
}

// --print-config writes every setting as TOML that reads back as the same config.
TEST(DaemonConfigTest, PrintedTomlReadsBackAsTheSameConfig) {
  server_test::TempDir dir;
  DaemonArgs args = ParseDaemonArgs({"drumsimd", "--store", "/data/a.db", "--queue-limit", "12",
                                     "--no-reuse-results", "--slurm-extra-args",
                                     "--qos=high --nice=5", "--print-config"});
  ASSERT_FALSE(args.exit_now) << args.message;
  ASSERT_TRUE(args.print_config);
  EXPECT_NE(args.config_toml.find("\nqueue-limit = 12\n"), std::string::npos) << args.config_toml;
  EXPECT_NE(args.config_toml.find("\nno-reuse-results = true\n"), std::string::npos);
  EXPECT_NE(args.config_toml.find("\n# queued runs at most"), std::string::npos)
      << "each key carries its description";
  std::ofstream(dir.File("p.toml")) << args.config_toml;
  DaemonArgs round = ParseDaemonArgs({"drumsimd", "--config", dir.File("p.toml")});
  ASSERT_FALSE(round.exit_now) << round.message;
  EXPECT_EQ(ConfigToToml(round.config), ConfigToToml(args.config));
  EXPECT_EQ(round.config.slurm_extra_args, "--qos=high --nice=5");
  EXPECT_FALSE(round.config.reuse_results);
}

TEST(DaemonConfigTest, TomlErrorsNameTheKey) {
  server_test::TempDir dir;
  std::ofstream(dir.File("typo.toml")) << "wrokers = 2\n";
  DaemonArgs typo = ParseDaemonArgs({"drumsimd", "--config", dir.File("typo.toml")});
  EXPECT_TRUE(typo.exit_now);
  EXPECT_EQ(typo.exit_code, 2);
  EXPECT_NE(typo.message.find("unknown key \"wrokers\" (did you mean \"workers\"?)"),
            std::string::npos)
      << typo.message;
  std::ofstream(dir.File("range.toml")) << "workers = -4\n";
  DaemonArgs range = ParseDaemonArgs({"drumsimd", "--config", dir.File("range.toml")});
  EXPECT_TRUE(range.exit_now);
  EXPECT_EQ(range.exit_code, 2);
  EXPECT_NE(range.message.find("workers"), std::string::npos) << range.message;
  DaemonArgs flag = ParseDaemonArgs({"drumsimd", "--queue-limt", "3"});
  EXPECT_TRUE(flag.exit_now);
  EXPECT_EQ(flag.exit_code, 2);
  EXPECT_NE(flag.message.find("unknown flag --queue-limt (did you mean \"--queue-limit\"?)"),
            std::string::npos)
      << flag.message;
  DaemonArgs missing = ParseDaemonArgs({"drumsimd", "--config", dir.File("none.toml")});
  EXPECT_TRUE(missing.exit_now);
  EXPECT_EQ(missing.exit_code, 2);
}

// A JSON config file is refused (exit 2) with a message that names the TOML form.
TEST(DaemonConfigTest, JsonConfigIsRefusedNamingTheTomlForm) {
  server_test::TempDir dir;
  std::ofstream(dir.File("c.json")) << R"(  {"workers": 3, "queue_limit": 9})";
  DaemonArgs args = ParseDaemonArgs({"drumsimd", "--config", dir.File("c.json")});
  EXPECT_TRUE(args.exit_now);
  EXPECT_EQ(args.exit_code, 2);
  EXPECT_NE(args.message.find("a JSON config file is not read; write it as TOML"),
            std::string::npos)
      << args.message;
  EXPECT_NE(args.message.find("`queue-limit = 1000`"), std::string::npos) << args.message;
}

// Every number is checked against its row's range, with one message form.
TEST(DaemonConfigTest, RangesComeFromTheOptionTable) {
  DaemonArgs interval = ParseDaemonArgs({"drumsimd", "--checkpoint-interval", "-1"});
  EXPECT_EQ(interval.exit_code, 2);
  EXPECT_NE(interval.message.find("checkpoint-interval: value -1 is out of range; allowed >= 0"),
            std::string::npos)
      << interval.message;
  DaemonArgs poll = ParseDaemonArgs({"drumsimd", "--slurm-poll-interval", "0.01"});
  EXPECT_NE(poll.message.find("slurm-poll-interval: value 0.01 is out of range; allowed [0.1, "
                              "3600]"),
            std::string::npos)
      << poll.message;
  DaemonArgs fraction = ParseDaemonArgs({"drumsimd", "--queue-limit", "2.5"});
  EXPECT_EQ(fraction.exit_code, 2);
  EXPECT_NE(fraction.message.find("expected an integer, got 2.5"), std::string::npos)
      << fraction.message;
  DaemonArgs big = ParseDaemonArgs({"drumsimd", "--queue-limit", "1e6"});
  ASSERT_FALSE(big.exit_now) << big.message;
  EXPECT_EQ(big.config.queue_limit, 1'000'000);
  DaemonArgs help = ParseDaemonArgs({"drumsimd", "--help"});
  EXPECT_NE(help.message.find("only at a drain (default 60.0)"), std::string::npos) << help.message;
}

// deploy/drumsimd.example.toml lists every key --print-config writes, and reads.
TEST(DaemonConfigTest, ExampleConfigListsEveryKey) {
  const std::string example = std::string(DRUM_SOURCE_DIR) + "/deploy/drumsimd.example.toml";
  std::ifstream in(example);
  ASSERT_TRUE(in) << example;
  std::stringstream text;
  text << in.rdbuf();
  DaemonArgs printed = ParseDaemonArgs({"drumsimd", "--print-config"});
  ASSERT_FALSE(printed.exit_now) << printed.message;
  std::istringstream lines(printed.config_toml);
  int keys = 0;
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '#') continue;
    const std::string key = line.substr(0, line.find(" = "));
    ++keys;
    EXPECT_NE(text.str().find("\n" + key + " = "), std::string::npos) << key << " missing";
  }
  EXPECT_GT(keys, 30);
  // It reads, and validates once its TLS and token files are taken away (they
  // need not exist here; flags win over the file).
  DaemonArgs parsed = ParseDaemonArgs({"drumsimd", "--config", example, "--listen", "127.0.0.1:0",
                                       "--tls-cert", "", "--tls-key", "", "--tokens", ""});
  EXPECT_FALSE(parsed.exit_now) << parsed.message;
  EXPECT_EQ(parsed.config.store, "/var/lib/drumsim/drumsim.db");
}

// --threads-per-run: workers x threads may not exceed the cores (local
// executor); --workers 0 then picks cores / threads.
TEST(DaemonConfigTest, ThreadsPerRunKeepWorkersTimesThreadsWithinTheCores) {
  const int cores = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  DaemonArgs over =
      ParseDaemonArgs({"drumsimd", "--workers", std::to_string(cores), "--threads-per-run", "2"});
  EXPECT_TRUE(over.exit_now);
  EXPECT_EQ(over.exit_code, 2);
  EXPECT_NE(over.message.find("workers x threads-per-run = " + std::to_string(cores) + " x 2"),
            std::string::npos)
      << over.message;
  DaemonArgs fit = ParseDaemonArgs({"drumsimd", "--threads-per-run", "2"});
  ASSERT_FALSE(fit.exit_now) << fit.message;
  EXPECT_EQ(fit.config.threads_per_run, 2);
  EXPECT_EQ(fit.config.workers, std::max(1, cores / 2));
  DaemonArgs zero = ParseDaemonArgs({"drumsimd", "--threads-per-run", "0"});
  EXPECT_TRUE(zero.exit_now);
  EXPECT_NE(zero.message.find("threads-per-run: value 0 is out of range; allowed [1, 256]"),
            std::string::npos)
      << zero.message;
}

TEST(DaemonConfigTest, BadInputExitsWithUsageCode) {
  server_test::TempDir dir;
  std::ofstream(dir.File("bad.toml")) << "wrokers = 2\n";
  DaemonArgs unknown = ParseDaemonArgs({"drumsimd", "--config", dir.File("bad.toml")});
  EXPECT_TRUE(unknown.exit_now);
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_NE(unknown.message.find("wrokers"), std::string::npos);

  DaemonArgs negative = ParseDaemonArgs({"drumsimd", "--workers", "-1"});
  EXPECT_TRUE(negative.exit_now);
  EXPECT_EQ(negative.exit_code, 2);

  DaemonArgs flag = ParseDaemonArgs({"drumsimd", "--no-such-flag"});
  EXPECT_TRUE(flag.exit_now);
  EXPECT_EQ(flag.exit_code, 2);

  DaemonArgs help = ParseDaemonArgs({"drumsimd", "--help"});
  EXPECT_TRUE(help.exit_now);
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_NE(help.message.find("--queue-limit"), std::string::npos);
}

TEST(DaemonConfigTest, SlurmExecutorNeedsASharedDirAndAnAdvertisedAddress) {
  DaemonArgs local = ParseDaemonArgs({"drumsimd", "--store", "/data/x.db"});
  ASSERT_FALSE(local.exit_now) << local.message;
  EXPECT_EQ(local.config.executor, "local");
  EXPECT_EQ(local.config.checkpoints, "/data/checkpoints");

  DaemonArgs bad = ParseDaemonArgs({"drumsimd", "--executor", "pbs"});
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.message.find("executor: \"pbs\" is not one of local, slurm"), std::string::npos)
      << bad.message;

  DaemonArgs no_dir = ParseDaemonArgs({"drumsimd", "--executor", "slurm"});
  EXPECT_EQ(no_dir.exit_code, 2);
  EXPECT_NE(no_dir.message.find("--shared-dir"), std::string::npos) << no_dir.message;

  DaemonArgs no_addr = ParseDaemonArgs({"drumsimd", "--executor", "slurm", "--shared-dir",
                                        "/shared", "--listen", "0.0.0.0:50051", "--insecure"});
  EXPECT_EQ(no_addr.exit_code, 2);
  EXPECT_NE(no_addr.message.find("--advertise"), std::string::npos) << no_addr.message;

  // Jobs calling back in the clear over the network: only with --insecure.
  DaemonArgs clear = ParseDaemonArgs({"drumsimd", "--executor", "slurm", "--shared-dir", "/shared",
                                      "--advertise", "head.lab:50052"});
  EXPECT_EQ(clear.exit_code, 2);
  EXPECT_NE(clear.message.find("no TLS"), std::string::npos) << clear.message;
  DaemonArgs clear_ok =
      ParseDaemonArgs({"drumsimd", "--executor", "slurm", "--shared-dir", "/shared", "--advertise",
                       "head.lab:50052", "--insecure", "--print-config"});
  EXPECT_FALSE(clear_ok.exit_now) << clear_ok.message;
  DaemonArgs bad_worker = ParseDaemonArgs({"drumsimd", "--worker-listen", "unix:/tmp/w.sock"});
  EXPECT_EQ(bad_worker.exit_code, 2);
  EXPECT_NE(bad_worker.message.find("worker_listen"), std::string::npos) << bad_worker.message;

  DaemonArgs time = ParseDaemonArgs(
      {"drumsimd", "--executor", "slurm", "--shared-dir", "/shared", "--slurm-time", "-1"});
  EXPECT_EQ(time.exit_code, 2);
  EXPECT_NE(time.message.find("slurm-time: value -1 is out of range; allowed [0, 525600]"),
            std::string::npos)
      << time.message;

  DaemonArgs ok =
      ParseDaemonArgs({"drumsimd", "--executor", "slurm", "--shared-dir", "/shared", "--store",
                       "/data/x.db", "--slurm-partition", "ci", "--slurm-max-concurrent", "4"});
  ASSERT_FALSE(ok.exit_now) << ok.message;
  EXPECT_EQ(ok.config.executor, "slurm");
  EXPECT_EQ(ok.config.slurm_partition, "ci");
  EXPECT_EQ(ok.config.slurm_max_concurrent, 4);
  // The jobs need the beds and checkpoints: by default in the shared directory.
  EXPECT_EQ(ok.config.bed_cache, "/shared/beds");
  EXPECT_EQ(ok.config.checkpoints, "/shared/checkpoints");
  EXPECT_EQ(ok.config.snapshots, "/shared/snapshots");
}

}  // namespace
}  // namespace drum::server
