// Open streams cost no thread and are capped per client: health
// watches are callback reactors, and the daemon refuses a client's stream
// beyond --max-streams-per-client with RESOURCE_EXHAUSTED naming the setting.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/drum_client.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "tests/server/test_util.h"

namespace drum::server_test {
namespace {

using grpc::health::v1::HealthCheckRequest;
using grpc::health::v1::HealthCheckResponse;

int ThreadsOf(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("Threads:", 0) == 0) return std::stoi(line.substr(8));
  }
  return -1;
}

struct WatchCall {
  grpc::ClientContext context;
  HealthCheckResponse response;
  std::unique_ptr<grpc::ClientAsyncReader<HealthCheckResponse>> reader;
  grpc::Status status;
  bool served = false, finished = false;
};

TEST(StreamLimitsTest, HealthWatchesTakeNoThreadEachAndAreCappedPerClient) {
  TempDir dir;
  DaemonProcess daemon(dir.path(), {"--workers", "1", "--max-streams-per-client", "150"});
  daemon.Start();
  ASSERT_TRUE(daemon.WaitServing(20)) << daemon.Log();
  const int threads_before = ThreadsOf(daemon.pid());

  auto channel = grpc::CreateChannel(daemon.address(), grpc::InsecureChannelCredentials());
  auto stub = grpc::health::v1::Health::NewStub(channel);
  grpc::CompletionQueue cq;
  constexpr int kCalls = 200;
  std::vector<std::unique_ptr<WatchCall>> calls;
  HealthCheckRequest request;
  for (int i = 0; i < kCalls; ++i) {
    calls.push_back(std::make_unique<WatchCall>());
    WatchCall* c = calls.back().get();
    c->reader = stub->PrepareAsyncWatch(&c->context, request, &cq);
    c->reader->StartCall(reinterpret_cast<void*>(static_cast<intptr_t>(i * 4 + 0)));
  }
  // Tags: 4i + 0 started, + 1 first message read, + 2 finished.
  int served = 0, refused = 0;
  const auto deadline = std::chrono::system_clock::now() + std::chrono::seconds(30);
  while (served + refused < kCalls) {
    void* tag = nullptr;
    bool ok = false;
    if (cq.AsyncNext(&tag, &ok, deadline) != grpc::CompletionQueue::GOT_EVENT) break;
    const intptr_t t = reinterpret_cast<intptr_t>(tag);
    WatchCall* c = calls[t / 4].get();
    switch (t % 4) {
      case 0:
        c->reader->Read(&c->response, reinterpret_cast<void*>(t + 1));
        break;
      case 1:
        if (ok) {
          c->served = true;
          ++served;
          EXPECT_EQ(c->response.status(), HealthCheckResponse::SERVING);
        } else {
          c->reader->Finish(&c->status, reinterpret_cast<void*>(t + 1));
        }
        break;
      case 2:
        c->finished = true;
        ++refused;
        EXPECT_EQ(c->status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED)
            << c->status.error_message();
        EXPECT_NE(c->status.error_message().find("--max-streams-per-client"), std::string::npos)
            << c->status.error_message();
        break;
    }
  }
  EXPECT_EQ(served, 150);
  EXPECT_EQ(refused, kCalls - 150);
  const int threads_open = ThreadsOf(daemon.pid());
  EXPECT_LT(threads_open - threads_before, 20) << "threads before " << threads_before << ", with "
                                               << served << " open watches " << threads_open;

  // Closing them gives the slots back.
  for (auto& c : calls) {
    if (!c->served) continue;
    c->context.TryCancel();
    c->reader->Finish(&c->status,
                      reinterpret_cast<void*>(static_cast<intptr_t>((&c - calls.data()) * 4 + 3)));
  }
  for (int left = served; left > 0;) {
    void* tag = nullptr;
    bool ok = false;
    if (cq.AsyncNext(&tag, &ok, std::chrono::system_clock::now() + std::chrono::seconds(10)) !=
        grpc::CompletionQueue::GOT_EVENT) {
      break;
    }
    --left;
  }
  cq.Shutdown();
  void* tag;
  bool ok;
  while (cq.Next(&tag, &ok)) {
  }
  client::DrumClient::Options o;
  o.server = daemon.address();
  client::DrumClient client(o);
  bool saw = false;
  for (int attempt = 0; attempt < 50 && !saw; ++attempt) {
    Status s = client.WatchHealth(
        [&](HealthCheckResponse::ServingStatus st) {
          saw = st == HealthCheckResponse::SERVING;
          return false;
        },
        /*deadline_seconds=*/5);
    (void)s;
    if (!saw) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(saw) << "a new watch is served once the others closed";
}

}  // namespace
}  // namespace drum::server_test
