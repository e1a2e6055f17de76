// Requests a client written from the proto alone may send: bytes
// that are not the request message, invalid UTF-8 in a string field, a run
// whose resolved scene is megabytes (60,000 explicit grains) listed and
// watched by default clients.
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <future>
#include <random>
#include <string>
#include <thread>

#include "client/drum_client.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

grpc::Status RawUnary(const std::string& address, const std::string& method,
                      const std::string& body) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::Slice slice(body);
  grpc::ByteBuffer in(&slice, 1), out;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, method, grpc::StubOptions(), &in, &out,
                 [&done](grpc::Status s) { done.set_value(s); });
  return done.get_future().get();
}

class MalformedRequestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    daemon_ =
        std::make_unique<DaemonProcess>(dir_.path(), std::vector<std::string>{"--workers", "1"});
    daemon_->Start();
    ASSERT_TRUE(daemon_->WaitServing(20)) << daemon_->Log();
  }
  TempDir dir_;
  std::unique_ptr<DaemonProcess> daemon_;
};

TEST_F(MalformedRequestTest, RandomBytesAndInvalidUtf8AreInvalidArgumentWithAMessage) {
  std::mt19937 rng(7);
  std::string junk(64, '\0');
  for (char& c : junk) c = static_cast<char>(rng());
  for (const char* method : {"/drum.v1.DrumService/CreateRun", "/drum.v1.DrumService/GetRun",
                             "/drum.v1.DrumService/CreateSweep"}) {
    grpc::Status s = RawUnary(daemon_->address(), method, junk);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT)
        << method << ": " << s.error_message();
    EXPECT_NE(s.error_message().find("is not a valid drum.v1."), std::string::npos)
        << s.error_message();
  }
  // An unknown method stays UNIMPLEMENTED.
  EXPECT_EQ(RawUnary(daemon_->address(), "/drum.v1.DrumService/NoSuchMethod", "").error_code(),
            grpc::StatusCode::UNIMPLEMENTED);
  // CreateRunRequest{scene_json (2): "\xff\xfe"}: a proto3 string that is not UTF-8.
  const std::string bad_utf8("\x12\x02\xff\xfe", 4);
  grpc::Status s = RawUnary(daemon_->address(), "/drum.v1.DrumService/CreateRun", bad_utf8);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_NE(s.error_message().find("UTF-8"), std::string::npos) << s.error_message();
  EXPECT_TRUE(daemon_->running());
}

// A run with 60,000 explicit grains: its resolved scene is megabytes. Lists
// and watches carry the basic view (no scene), so every default client keeps
// working; GetRun's full view fits the client's receive limit.
TEST_F(MalformedRequestTest, ARunWithSixtyThousandGrainsLeavesListWatchAndGetUsable) {
  client::DrumClient::Options o;
  o.server = daemon_->address();
  o.timeout_seconds = 30;
  client::DrumClient client(o);
  // Keep the single worker busy, so the big run stays queued (nothing to compute).
  drum::v1::CreateRunRequest blocker_request;
  blocker_request.set_scene_json(TinyScene(600.0, 0.1).dump());
  StatusOr<drum::v1::Run> blocker = client.CreateRun(blocker_request);
  ASSERT_TRUE(blocker.ok()) << blocker.status().ToString();

  nlohmann::json particles = nlohmann::json::array();
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j)
      for (int k = 0; k < 38; ++k)
        particles.push_back(
            {{"position", {-0.028 + 0.0015 * k, -0.03 + 0.0015 * i, -0.03 + 0.0015 * j}}});
  ASSERT_GE(particles.size(), 60000u);
  nlohmann::json scene = {{"particles", {{"explicit", particles}}},
                          {"drum", {{"diameter", 0.2}, {"length", 0.08}}},
                          {"time", {{"duration", 0.01}}}};
  drum::v1::CreateRunRequest request;
  request.set_scene_json(scene.dump());
  request.set_view(drum::v1::RUN_VIEW_BASIC);
  StatusOr<drum::v1::Run> big = client.CreateRun(request);
  ASSERT_TRUE(big.ok()) << big.status().ToString();
  EXPECT_TRUE(big->scene_json().empty()) << "basic view";

  StatusOr<drum::v1::ListRunsResponse> list = client.ListRuns(drum::v1::ListRunsRequest());
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  ASSERT_EQ(list->runs_size(), 2);
  EXPECT_LT(list->ByteSizeLong(), 10000u) << "a list carries no scenes";
  StatusOr<drum::v1::Run> full = client.GetRun(big->id());
  ASSERT_TRUE(full.ok()) << full.status().ToString();
  EXPECT_GT(full->scene_json().size(), size_t{4} << 20) << "more than gRPC's default 4 MB";

  ASSERT_TRUE(client.CancelRun(big->id()).ok());
  drum::v1::WatchRunRequest watch;
  watch.set_run_id(big->id());
  StatusOr<drum::v1::Run> final_run = client.WatchRun(
      watch, [](const drum::v1::WatchRunResponse&) { return true; }, 30);
  ASSERT_TRUE(final_run.ok()) << final_run.status().ToString();
  EXPECT_EQ(final_run->state(), drum::v1::RUN_STATE_CANCELLED);
  EXPECT_TRUE(final_run->scene_json().empty());
  ASSERT_TRUE(client.CancelRun(blocker->id()).ok());
}

}  // namespace
}  // namespace drum::server_test
