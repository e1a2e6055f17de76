// The daemon's hardening against its own disk and its callers (docs/security.md,
// "Threat model"): the run-file RPCs open only regular files of a real run
// folder and answer off the gRPC threads by a deadline; a tokens file others may
// write is refused and SIGHUP reloads it; request ids are scoped per owner; a
// read-only store is refused, never chmodded; a stored field that is not UTF-8
// does not break ListRuns. In-process for the pieces, the real drumsimd
// (DRUMSIMD_PATH) for the rest.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "server/guard/auth.h"
#include "server/records/run_files.h"
#include "storage/run_store.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using client::DrumClient;
using server::RunFileReader;
namespace fs = std::filesystem;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Waits up to `seconds` for `done()`.
template <typename F>
bool Eventually(F done, double seconds = 20) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (std::chrono::steady_clock::now() > end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

// A unix socket bound at `path` (a file type the run-file RPCs must not serve).
void BindSocket(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  ASSERT_LT(path.size(), sizeof(addr.sun_path));
  std::snprintf(addr.sun_path, sizeof(addr.sun_path), "%s", path.c_str());
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)), 0) << path;
  ::close(fd);
}

// ---- Run files (server/records/run_files.h) ----

class RunFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = dir_.File("snapshots");
    fs::create_directories(root_ + "/run-a");
    std::ofstream(root_ + "/run-a/particles.csv") << "id,x\n1,2\n";
    fs::create_directories(dir_.File("secret"));
    std::ofstream(dir_.File("secret/particles.csv")) << "root only\n";
  }

  // ReadRunFile on its own thread: a FIFO's open() would block it, so the test
  // waits a bounded time and then unblocks it by opening the FIFO's other end.
  StatusOr<server::RunFileChunk> ReadBounded(const std::string& run, const std::string& name) {
    auto f =
        std::async(std::launch::async, [&] { return server::ReadRunFile(root_, run, name, 0, 0); });
    const bool returned = f.wait_for(std::chrono::seconds(20)) == std::future_status::ready;
    EXPECT_TRUE(returned) << name << ": ReadRunFile blocked";
    if (!returned) {  // unblock it, so that f.get() returns
      const int fd = ::open((root_ + "/" + run + "/" + name).c_str(), O_RDWR | O_NONBLOCK);
      if (fd >= 0) ::close(fd);
    }
    return f.get();
  }

  TempDir dir_;
  std::string root_;
};

TEST_F(RunFilesTest, ServesTheRunsRegularFiles) {
  StatusOr<std::vector<server::RunFileInfo>> files = server::ListRunFiles(root_, "run-a");
  ASSERT_TRUE(files.ok()) << files.status().ToString();
  ASSERT_EQ(files->size(), 1u);
  EXPECT_EQ((*files)[0].name, "particles.csv");
  StatusOr<server::RunFileChunk> chunk = server::ReadRunFile(root_, "run-a", "particles.csv", 0, 0);
  ASSERT_TRUE(chunk.ok()) << chunk.status().ToString();
  EXPECT_EQ(chunk->data, "id,x\n1,2\n");
  EXPECT_TRUE(chunk->eof);
  // A run without a folder yet has no files.
  EXPECT_TRUE(server::ListRunFiles(root_, "run-b").ok());
  EXPECT_TRUE(server::ListRunFiles(root_, "run-b")->empty());
}

// A run folder planted as a symlink in a writable --snapshots root is not followed.
TEST_F(RunFilesTest, APlantedRunFolderSymlinkIsNotFollowed) {
  fs::create_directory_symlink(dir_.File("secret"), root_ + "/run-p");
  StatusOr<server::RunFileChunk> chunk = server::ReadRunFile(root_, "run-p", "particles.csv", 0, 0);
  EXPECT_EQ(chunk.status().code(), StatusCode::kNotFound) << chunk.status().ToString();
  StatusOr<std::vector<server::RunFileInfo>> files = server::ListRunFiles(root_, "run-p");
  EXPECT_EQ(files.status().code(), StatusCode::kNotFound) << files.status().ToString();
  // A run "folder" that is a FIFO is not a folder either (and does not block).
  ASSERT_EQ(::mkfifo((root_ + "/run-f").c_str(), 0600), 0);
  EXPECT_EQ(server::ListRunFiles(root_, "run-f").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(server::ReadRunFile(root_, "run-f", "x", 0, 0).status().code(), StatusCode::kNotFound);
}

// A FIFO, a socket and a symlink in the run's folder: NOT_FOUND at once, never listed.
TEST_F(RunFilesTest, FifoSocketAndSymlinkInTheFolderAreNotFoundAtOnce) {
  ASSERT_EQ(::mkfifo((root_ + "/run-a/fifo.csv").c_str(), 0600), 0);
  BindSocket(root_ + "/run-a/sock");
  fs::create_symlink(dir_.File("secret/particles.csv"), root_ + "/run-a/link.csv");
  for (const std::string name : {"fifo.csv", "sock", "link.csv"}) {
    StatusOr<server::RunFileChunk> chunk = ReadBounded("run-a", name);
    EXPECT_EQ(chunk.status().code(), StatusCode::kNotFound)
        << name << ": " << chunk.status().ToString();
  }
  StatusOr<std::vector<server::RunFileInfo>> files = server::ListRunFiles(root_, "run-a");
  ASSERT_TRUE(files.ok());
  ASSERT_EQ(files->size(), 1u);
  EXPECT_EQ((*files)[0].name, "particles.csv");
}

// A device node (needs CAP_MKNOD: root outside a restricted container).
TEST_F(RunFilesTest, ADeviceInTheFolderIsNotFound) {
  if (::mknod((root_ + "/run-a/null").c_str(), S_IFCHR | 0600, makedev(1, 3)) != 0) {
    GTEST_SKIP() << "cannot make a device node here (mknod: " << std::strerror(errno) << ")";
  }
  StatusOr<server::RunFileChunk> chunk = ReadBounded("run-a", "null");
  EXPECT_EQ(chunk.status().code(), StatusCode::kNotFound) << chunk.status().ToString();
}

// A job stuck in the kernel does not keep its caller waiting past the deadline;
// a full queue is refused at once.
TEST(RunFileReaderTest, AnswersByTheDeadlineAndRefusesAFullQueue) {
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  {
    RunFileReader::Options o;
    o.threads = 1;
    o.max_queued = 1;
    o.deadline = std::chrono::milliseconds(200);
    RunFileReader reader(o);
    std::promise<Status> answer;
    std::atomic<bool> started{false};
    reader.Submit(
        [&] {
          started = true;
          released.wait();  // a read that hangs
          return Status::Ok();
        },
        [&](const Status& s) { answer.set_value(s); });
    std::future<Status> got = answer.get_future();
    ASSERT_EQ(got.wait_for(std::chrono::seconds(30)), std::future_status::ready);
    const Status s = got.get();
    EXPECT_EQ(s.code(), StatusCode::kUnavailable) << s.ToString();
    EXPECT_NE(s.message().find("did not finish within 200 ms"), std::string::npos) << s.message();
    ASSERT_TRUE(Eventually([&] { return started.load(); }));

    // The one thread is still stuck: one job waits, the next is refused at once.
    std::atomic<int> refused{0};
    std::promise<Status> queued;
    reader.Submit([] { return Status::NotFound("ran"); },
                  [&](const Status& st) { queued.set_value(st); });
    reader.Submit([] { return Status::Ok(); },
                  [&](const Status& st) {
                    if (st.code() == StatusCode::kResourceExhausted) ++refused;
                  });
    EXPECT_EQ(refused.load(), 1);
    release.set_value();
    std::future<Status> q = queued.get_future();
    ASSERT_EQ(q.wait_for(std::chrono::seconds(30)), std::future_status::ready);
    const StatusCode code = q.get().code();
    // It ran after the release, or its deadline passed while it waited.
    EXPECT_TRUE(code == StatusCode::kNotFound || code == StatusCode::kUnavailable);
  }
}

// The daemon: a planted folder and 40 reads of a FIFO leave every other RPC answering.
TEST(RunFilesDaemonTest, APlantedFolderAndFifoReadsDoNotStallTheDaemon) {
  TempDir dir;
  DaemonProcess daemon(dir.path(), {"--workers", "1"});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  DrumClient::Options o;
  o.server = daemon.address();
  o.timeout_seconds = 10;
  DrumClient client(o);
  drum::v1::CreateRunRequest create;
  create.set_scene_json(TinyScene(0.02, 0.01).dump());
  StatusOr<drum::v1::Run> run = client.CreateRun(create);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  ASSERT_TRUE(Eventually([&] {
    StatusOr<drum::v1::Run> r = client.GetRun(run->id());
    return r.ok() && r->state() == drum::v1::RUN_STATE_SUCCEEDED;
  })) << daemon.Log();
  const fs::path folder = fs::path(dir.path()) / "snapshots" / run->id();
  ASSERT_TRUE(fs::exists(folder / "particles.csv")) << folder;

  // The run's folder replaced by a symlink to a directory it must not reach.
  fs::create_directories(dir.File("secret"));
  std::ofstream(dir.File("secret/particles.csv")) << "root only\n";
  fs::remove_all(folder);
  fs::create_directory_symlink(dir.File("secret"), folder);
  std::ostringstream data;
  StatusOr<int64_t> planted = client.DownloadRunFile(run->id(), "particles.csv", data);
  EXPECT_EQ(planted.status().code(), StatusCode::kNotFound) << planted.status().ToString();
  EXPECT_EQ(data.str(), "");
  EXPECT_EQ(client.ListRunFiles(run->id()).status().code(), StatusCode::kNotFound);

  // A real folder whose particles.csv is a FIFO: 40 reads at once.
  fs::remove(folder);
  fs::create_directories(folder);
  ASSERT_EQ(::mkfifo((folder / "particles.csv").c_str(), 0600), 0);
  std::vector<std::future<StatusCode>> reads;
  for (int i = 0; i < 40; ++i) {
    reads.push_back(std::async(std::launch::async, [&] {
      DrumClient c(o);
      std::ostringstream sink;
      return c.DownloadRunFile(run->id(), "particles.csv", sink).status().code();
    }));
  }
  StatusOr<drum::v1::Run> got = client.GetRun(run->id());
  EXPECT_TRUE(got.ok()) << got.status().ToString();
  StatusOr<drum::v1::Run> more = client.CreateRun(create);
  EXPECT_TRUE(more.ok()) << more.status().ToString();
  for (auto& r : reads) EXPECT_EQ(r.get(), StatusCode::kNotFound);
  // Unblock any open() a regression left stuck, so the daemon can exit.
  const int fd = ::open((folder / "particles.csv").c_str(), O_RDWR | O_NONBLOCK);
  if (fd >= 0) ::close(fd);
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(30), 0) << daemon.Log();
}

// ---- Tokens (server/guard/auth.h) ----

std::string TokenLine(const std::string& user, const std::string& role, std::string* token) {
  CommandResult r =
      RunCommand(std::string(DRUMSIM_PATH) + " token create --user " + user + " --role " + role);
  std::istringstream lines(r.output);
  std::string line;
  std::getline(lines, *token);
  std::getline(lines, line);
  return line + "\n";
}

TEST(TokensFileTest, AFileOthersOrTheGroupMayWriteIsRefusedNamingTheMode) {
  TempDir dir;
  const std::string path = dir.File("tokens");
  std::string token;
  std::ofstream(path) << TokenLine("alice", "user", &token);
  struct Case {
    mode_t mode;
    std::string says;
  };
  for (const Case& c : {Case{0666, "mode 0666 lets group and others write it"},
                        Case{0620, "mode 0620 lets its group write it"},
                        Case{0602, "mode 0602 lets others write it"}}) {
    ASSERT_EQ(::chmod(path.c_str(), c.mode), 0);
    StatusOr<server::TokenTable> t = server::TokenTable::Load(path);
    EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument) << c.says;
    EXPECT_NE(t.status().message().find(c.says), std::string::npos) << t.status().message();
  }
  for (mode_t ok : {0600, 0640, 0644, 0400}) {
    ASSERT_EQ(::chmod(path.c_str(), ok), 0);
    EXPECT_TRUE(server::TokenTable::Load(path).ok()) << std::oct << ok;
  }
  // The daemon refuses to start with such a file (exit 2, the mode named).
  ASSERT_EQ(::chmod(path.c_str(), 0666), 0);
  // `timeout`: a daemon that accepted the file would serve on; it must exit at once.
  CommandResult r = RunCommand("timeout 20 " + std::string(DRUMSIMD_PATH) +
                               " --listen unix:" + dir.File("d.sock") + " --store " +
                               dir.File("x.db") + " --tokens " + path);
  EXPECT_EQ(r.code, 2) << r.output;
  EXPECT_NE(r.output.find("mode 0666"), std::string::npos) << r.output;
}

TEST(TokensFileTest, SighupReloadsTheTokensAndABadFileKeepsTheOldOnes) {
  TempDir dir;
  const std::string path = dir.File("tokens");
  std::string alice, bob;
  const std::string alice_line = TokenLine("alice", "user", &alice);
  const std::string bob_line = TokenLine("bob", "user", &bob);
  std::ofstream(path) << alice_line;
  DaemonProcess daemon(dir.path(), {"--workers", "1", "--tokens", path});
  daemon.set_listen("unix:" + dir.File("d.sock"));
  DrumClient::Options probe;
  probe.token = alice;
  daemon.set_client_options(probe);
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  auto as = [&](const std::string& token) {
    DrumClient::Options o;
    o.server = daemon.address();
    o.timeout_seconds = 10;
    o.token = token;
    return DrumClient(o).ListRuns({}).status().code();
  };
  EXPECT_EQ(as(alice), StatusCode::kOk);
  EXPECT_EQ(as(bob), StatusCode::kUnauthenticated);

  std::ofstream(path, std::ios::trunc) << bob_line;  // bob in, alice out
  daemon.Signal(SIGHUP);
  ASSERT_TRUE(Eventually([&] { return as(bob) == StatusCode::kOk; })) << daemon.Log();
  EXPECT_EQ(as(alice), StatusCode::kUnauthenticated);
  EXPECT_NE(daemon.Log().find("reloaded " + path + ": 1 users"), std::string::npos) << daemon.Log();

  ASSERT_EQ(::chmod(path.c_str(), 0666), 0);  // refused: the old table stays
  daemon.Signal(SIGHUP);
  ASSERT_TRUE(Eventually([&] {
    return daemon.Log().find("kept the previous tokens") != std::string::npos;
  })) << daemon.Log();
  EXPECT_EQ(as(bob), StatusCode::kOk);
  EXPECT_TRUE(daemon.running());
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(30), 0) << daemon.Log();
}

// ---- Callers on a unix socket without tokens ----

// Each caller is its peer's uid (SO_PEERCRED): runs record it as owner, and a
// user other than root and the daemon's may cancel only its own. Runs the CLI
// as the user nobody (setpriv), so it needs root.
TEST(UnixPeerTest, ThePeersUidIsTheCallerAndOwnersApply) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to run a client as another uid";
  TempDir dir;
  ASSERT_EQ(::chmod(dir.path().c_str(), 0755), 0);  // nobody reaches the socket
  const std::string sock = dir.File("d.sock");
  DaemonProcess daemon(dir.path(), {"--workers", "1"});
  daemon.set_listen("unix:" + sock);
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  ASSERT_EQ(::chmod(sock.c_str(), 0666), 0);
  const std::string scene = dir.File("long.json");
  std::ofstream(scene) << TinyScene(600, 0.1).dump();
  ASSERT_EQ(::chmod(scene.c_str(), 0644), 0);
  const std::string as_nobody =
      "env HOME=/nonexistent setpriv --reuid=65534 --regid=65534 --clear-groups ";
  auto cli = [&](const std::string& as, const std::string& args) {
    return RunCommand(as + DRUMSIM_PATH + " " + args + " --server unix:" + sock);
  };
  auto first_line = [](const std::string& s) { return s.substr(0, s.find('\n')); };

  CommandResult mine = cli("", "submit --scene " + scene);
  ASSERT_EQ(mine.code, 0) << mine.output;
  const std::string root_run = first_line(mine.output);
  CommandResult theirs = cli(as_nobody, "submit --scene " + scene);
  ASSERT_EQ(theirs.code, 0) << theirs.output << daemon.Log();
  const std::string nobody_run = first_line(theirs.output);

  DrumClient::Options o;
  o.server = daemon.address();
  o.timeout_seconds = 10;
  StatusOr<drum::v1::Run> a = DrumClient(o).GetRun(root_run);
  StatusOr<drum::v1::Run> b = DrumClient(o).GetRun(nobody_run);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->owner(), "root");
  EXPECT_EQ(b->owner(), "nobody");
  CommandResult denied = cli(as_nobody, "cancel " + root_run);
  EXPECT_EQ(denied.code, 7) << denied.output;
  EXPECT_NE(denied.output.find("owned by root"), std::string::npos) << denied.output;
  CommandResult own = cli(as_nobody, "cancel " + nobody_run);
  EXPECT_EQ(own.code, 0) << own.output;
  EXPECT_TRUE(DrumClient(o).CancelRun(root_run).ok());  // root is an admin
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(30), 0) << daemon.Log();
}

// ---- Request ids per owner ----

TEST(RequestIdTest, AnotherUsersEqualRequestIdIsAnotherRun) {
  TempDir dir;
  const std::string path = dir.File("tokens");
  std::string alice, bob;
  std::ofstream(path) << TokenLine("alice", "user", &alice) << TokenLine("bob", "user", &bob);
  DaemonProcess daemon(dir.path(), {"--workers", "1", "--tokens", path});
  daemon.set_listen("unix:" + dir.File("d.sock"));
  DrumClient::Options probe;
  probe.token = alice;
  daemon.set_client_options(probe);
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  auto create = [&](const std::string& token, const std::string& scene) {
    DrumClient::Options o;
    o.server = daemon.address();
    o.timeout_seconds = 10;
    o.token = token;
    drum::v1::CreateRunRequest r;
    r.set_scene_json(scene);
    r.set_request_id("shared-id");
    return DrumClient(o).CreateRun(r);
  };
  const std::string scene = TinyScene(0.02, 0.01).dump();
  StatusOr<drum::v1::Run> a = create(alice, scene);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  // Bob reusing the id with the same scene does not get alice's run back...
  StatusOr<drum::v1::Run> b = create(bob, scene);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_NE(b->id(), a->id());
  EXPECT_EQ(b->owner(), "bob");
  EXPECT_EQ(b->request_id(), "shared-id");
  // ...and his squatting the id does not refuse alice's retry with a new scene
  // being hers to judge: her retry gets her run, a different scene her refusal.
  StatusOr<drum::v1::Run> again = create(alice, scene);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->id(), a->id());
  EXPECT_EQ(create(alice, TinyScene(0.03, 0.01).dump()).status().code(),
            StatusCode::kAlreadyExists);
  StatusOr<drum::v1::Run> bob_again = create(bob, scene);
  ASSERT_TRUE(bob_again.ok());
  EXPECT_EQ(bob_again->id(), b->id());
}

// ---- The store ----

// A 0444 store: exit 1 with "store is read-only"; its mode and bytes stay.
TEST(ReadOnlyStoreTest, TheDaemonRefusesAReadOnlyStoreAndNeverChmodsIt) {
  TempDir dir;
  const std::string store = dir.File("drumsim.db");
  {
    StatusOr<std::unique_ptr<storage::RunStore>> s = storage::RunStore::Open(store);
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    ASSERT_TRUE((*s)->CreateRun(TinyScene(1, 0.1).dump(), "", "", -1, nullptr).ok());
  }
  ASSERT_EQ(::chmod(store.c_str(), 0444), 0);
  const std::string before = ReadAll(store);
  // `timeout`: a daemon that took the store would serve on; it must exit at once.
  CommandResult r = RunCommand("timeout 20 " + std::string(DRUMSIMD_PATH) +
                               " --listen 127.0.0.1:0 --store " + store + " --workers 1");
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("store is read-only: " + store + " has mode 0444"), std::string::npos)
      << r.output;
  EXPECT_EQ(r.output.find("INTERNAL"), std::string::npos) << r.output;
  struct stat st {};
  ASSERT_EQ(::stat(store.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0444u) << std::oct << (st.st_mode & 07777);
  EXPECT_EQ(ReadAll(store), before);
  EXPECT_FALSE(fs::exists(store + ".lock"));
}

// A readable-by-others store loses only the group's and others' bits.
TEST(ReadOnlyStoreTest, AStoreReadableByOthersKeepsItsOwnersBits) {
  TempDir dir;
  const std::string store = dir.File("drumsim.db");
  { ASSERT_TRUE(storage::RunStore::Open(store).ok()); }
  ASSERT_EQ(::chmod(store.c_str(), 0644), 0);
  DaemonProcess daemon(dir.path(), {"--workers", "1"});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  struct stat st {};
  ASSERT_EQ(::stat(store.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u) << std::oct << (st.st_mode & 0777);
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(30), 0);
}

// Bytes that are not UTF-8 in one run's stored text: repaired, the listing works.
TEST(StoredTextTest, InvalidUtf8InOneRunDoesNotBreakListRuns) {
  TempDir dir;
  const std::string store = dir.File("drumsim.db");
  std::string bad_id;
  {
    StatusOr<std::unique_ptr<storage::RunStore>> s = storage::RunStore::Open(store);
    ASSERT_TRUE(s.ok());
    ASSERT_TRUE((*s)->CreateRun(TinyScene(1, 0.1).dump(), "", "", -1, nullptr, "", "good").ok());
    StatusOr<storage::RunRecord> bad =
        (*s)->CreateRun(TinyScene(1, 0.1).dump(), "", "", -1, nullptr, "", "bad");
    ASSERT_TRUE(bad.ok());
    bad_id = bad->id;
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(store.c_str(), &db), SQLITE_OK);
  const std::string sql =
      "UPDATE runs SET name = CAST(X'41FF42' AS TEXT), failure_reason = CAST(X'C328' AS TEXT), "
      "owner = CAST(X'EDA080' AS TEXT) WHERE id = '" +
      bad_id + "'";
  ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);

  DaemonProcess daemon(dir.path(), {"--workers", "1"});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  DrumClient::Options o;
  o.server = daemon.address();
  o.timeout_seconds = 10;
  StatusOr<drum::v1::ListRunsResponse> list = DrumClient(o).ListRuns({});
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->runs_size(), 2);
  const std::string replacement = "\xef\xbf\xbd";
  EXPECT_EQ(list->runs(0).id(), bad_id);
  EXPECT_EQ(list->runs(0).name(), "A" + replacement + "B");
  EXPECT_EQ(list->runs(0).owner(), replacement + replacement + replacement);
  EXPECT_EQ(list->runs(1).name(), "good");
  StatusOr<drum::v1::Run> got = DrumClient(o).GetRun(bad_id);
  EXPECT_TRUE(got.ok()) << got.status().ToString();
  CommandResult cli = RunCommand(std::string(DRUMSIM_PATH) + " list --server " + daemon.address());
  EXPECT_EQ(cli.code, 0) << cli.output;
  daemon.Signal(SIGTERM);
  EXPECT_EQ(daemon.Wait(30), 0);
}

}  // namespace
}  // namespace drum::server_test
