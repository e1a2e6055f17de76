#include "server/worker_main.h"

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "drum/v1/worker_service.grpc.pb.h"
#include "engine/run_driver.h"
#include "engine/scene.h"
#include "proto/summary_conversion.h"
#include "server/run_conversion.h"
#include "server/worker_session.h"

namespace drum::server {

namespace {

// Set by the signal handler; the engine polls them every step.
std::atomic<bool> g_checkpoint_and_stop{false};
std::atomic<bool> g_stop{false};
std::atomic<bool> g_signalled{false};

void OnStopSignal(int /*sig*/) {
  g_signalled.store(true, std::memory_order_relaxed);
  g_checkpoint_and_stop.store(true, std::memory_order_relaxed);
  g_stop.store(true, std::memory_order_release);
}

}  // namespace

std::string HostName() {
  char buf[256] = {0};
  if (gethostname(buf, sizeof(buf) - 1) != 0 || buf[0] == '\0') return "localhost";
  return buf;
}

namespace {

std::shared_ptr<grpc::ChannelCredentials> Credentials(const WorkerArgs& args, std::string* error) {
  if (args.ca_file.empty()) return grpc::InsecureChannelCredentials();
  std::ifstream in(args.ca_file);
  std::stringstream pem;
  pem << in.rdbuf();
  if (!in || pem.str().empty()) {
    *error = "--ca " + args.ca_file + ": cannot read the file";
    return nullptr;
  }
  grpc::SslCredentialsOptions options;
  options.pem_root_certs = pem.str();
  return grpc::SslCredentials(options);
}

// The worker's end of one Work call: writes from the engine's thread, reads
// (stops, flush acks) on a reader thread.
class WorkStream {
 public:
  WorkStream(drum::v1::WorkerService::Stub* stub) : stream_(stub->Work(&context_)) {}

  bool Write(const drum::v1::WorkerMessage& m) {
    std::lock_guard<std::mutex> lock(write_mu_);
    if (broken_) return false;
    if (!stream_->Write(m)) {
      broken_ = true;
      // The daemon is gone: stop the engine (there is nobody to report to).
      g_stop.store(true, std::memory_order_release);
    }
    return !broken_;
  }
  bool ReadAssignment(drum::v1::WorkAssignment* out) {
    drum::v1::DaemonMessage m;
    while (stream_->Read(&m)) {
      if (m.has_assignment()) {
        *out = m.assignment();
        return true;
      }
    }
    return false;
  }
  void StartReader() {
    reader_ = std::thread([this] {
      drum::v1::DaemonMessage m;
      while (stream_->Read(&m)) {
        if (m.has_stop()) {
          if (m.stop().checkpoint()) g_checkpoint_and_stop.store(true, std::memory_order_relaxed);
          g_stop.store(true, std::memory_order_release);
        } else if (m.has_flush_ack()) {
          std::lock_guard<std::mutex> lock(ack_mu_);
          acked_ = m.flush_ack().sequence();
          ack_ok_ = m.flush_ack().ok();
          ack_cv_.notify_all();
        }
      }
      std::lock_guard<std::mutex> lock(ack_mu_);
      reader_done_ = true;
      ack_cv_.notify_all();
      g_stop.store(true, std::memory_order_release);
    });
  }
  // Asks the daemon to make every sample sent so far durable; true once it has.
  bool Flush() {
    const int64_t seq = ++flush_seq_;
    drum::v1::WorkerMessage m;
    m.mutable_flush()->set_sequence(seq);
    if (!Write(m)) return false;
    std::unique_lock<std::mutex> lock(ack_mu_);
    ack_cv_.wait_for(lock, std::chrono::seconds(120), [&] { return acked_ >= seq || reader_done_; });
    return acked_ >= seq && ack_ok_;
  }
  grpc::Status Finish() {
    {
      std::lock_guard<std::mutex> lock(write_mu_);
      if (!broken_) stream_->WritesDone();
    }
    if (reader_.joinable()) reader_.join();
    return stream_->Finish();
  }
  void Cancel() { context_.TryCancel(); }

 private:
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<drum::v1::WorkerMessage, drum::v1::DaemonMessage>> stream_;
  std::mutex write_mu_;
  bool broken_ = false;  // GUARDED_BY(write_mu_)
  std::thread reader_;
  int64_t flush_seq_ = 0;  // engine thread only
  std::mutex ack_mu_;
  std::condition_variable ack_cv_;
  int64_t acked_ = 0;        // GUARDED_BY(ack_mu_)
  bool ack_ok_ = false;      // GUARDED_BY(ack_mu_)
  bool reader_done_ = false;  // GUARDED_BY(ack_mu_)
};

}  // namespace

int RunWorker(const WorkerArgs& args) {
  struct sigaction sa = {};
  sa.sa_handler = OnStopSignal;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) sigaction(sig, &sa, nullptr);
  sigset_t unblock;
  sigemptyset(&unblock);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) sigaddset(&unblock, sig);
  pthread_sigmask(SIG_UNBLOCK, &unblock, nullptr);

  const std::string tag = "drumsimd worker (run " + args.run_id + ")";
  // Started by the daemon's local executor: die with it (a daemon killed with
  // SIGKILL must not leave engines behind), unless it is already gone.
  if (const char* parent = std::getenv("DRUMSIM_WORKER_PARENT_PID")) {
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (std::to_string(getppid()) != parent) {
      std::fprintf(stderr, "%s: the daemon that started this worker is gone\n", tag.c_str());
      return 1;
    }
  }
  std::string error;
  std::shared_ptr<grpc::ChannelCredentials> credentials = Credentials(args, &error);
  if (!credentials) {
    std::fprintf(stderr, "%s: %s\n", tag.c_str(), error.c_str());
    return 2;
  }
  std::shared_ptr<grpc::Channel> channel = grpc::CreateChannel(args.server, credentials);
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(30))) {
    std::fprintf(stderr, "%s: cannot reach the daemon at %s within 30 s\n", tag.c_str(), args.server.c_str());
    return 1;
  }
  auto stub = drum::v1::WorkerService::NewStub(channel);
  WorkStream stream(stub.get());

  drum::v1::WorkerMessage hello;
  hello.mutable_hello()->set_run_id(args.run_id);
  hello.mutable_hello()->set_secret(args.secret);
  hello.mutable_hello()->set_worker_name(args.worker_name.empty()
                                             ? HostName() + "/pid " + std::to_string(getpid())
                                             : args.worker_name);
  drum::v1::WorkAssignment assignment;
  if (!stream.Write(hello) || !stream.ReadAssignment(&assignment)) {
    grpc::Status s = stream.Finish();
    std::fprintf(stderr, "%s: the daemon at %s refused the worker: %s\n", tag.c_str(), args.server.c_str(),
                 s.error_message().c_str());
    return 1;
  }
  stream.StartReader();

  drum::v1::WorkerResult result;
  const std::optional<engine::CostLimits> limits = CostLimitsOf(assignment);
  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(assignment.scene_json());
  if (!scene.ok()) {
    result.set_status_code(static_cast<int32_t>(scene.status().code()));
    result.set_status_message(scene.status().message());
  } else {
    engine::RunOptions options;
    options.bed_cache_dir = assignment.bed_cache_dir();
    options.snapshot_dir = assignment.snapshot_dir();
    options.progress_interval = assignment.progress_interval() > 0 ? assignment.progress_interval() : 0.5;
    options.keep_samples = true;  // the end-of-run analysis needs them
    options.checkpoint_path = assignment.checkpoint_path();
    options.checkpoint_interval = assignment.checkpoint_interval();
    options.cost_limits = limits;
    const size_t batch = assignment.batch_samples() > 1 ? static_cast<size_t>(assignment.batch_samples()) : 1;

    drum::v1::WorkerMessage pending;  // samples not yet sent
    auto send_samples = [&] {
      if (pending.samples().samples_size() == 0) return;
      stream.Write(pending);
      pending.Clear();
    };
    engine::RunCallbacks callbacks;
    callbacks.cancel = &g_stop;
    callbacks.checkpoint_and_stop = &g_checkpoint_and_stop;
    callbacks.before_checkpoint = [&] {
      send_samples();
      return stream.Flush();
    };
    callbacks.on_sample = [&](const engine::Sample& s) {
      *pending.mutable_samples()->add_samples() = SampleToProto(s);
      if (static_cast<size_t>(pending.samples().samples_size()) >= batch) send_samples();
    };
    callbacks.on_progress = [&](const engine::Progress& p) {
      send_samples();
      drum::v1::WorkerMessage m;
      *m.mutable_progress() = ProgressToProto(p);
      stream.Write(m);
    };
    engine::RunOutcome outcome;
    try {
      outcome = engine::RunScene(*scene, options, callbacks);
    } catch (const std::exception& e) {
      outcome.status = Status::Internal(std::string("engine exception: ") + e.what());
    }
    send_samples();
    result.set_status_code(static_cast<int32_t>(outcome.status.code()));
    result.set_status_message(outcome.status.message());
    if (outcome.status.ok() || outcome.status.code() == StatusCode::kDiverged) {
      result.set_summary_json(SummaryToJsonText(SummaryToProto(*scene, outcome.summary)));
    }
    result.set_checkpointed_at_stop(outcome.summary.checkpointed_at_stop);
    result.set_resumed_from_step(outcome.summary.resumed_from_step);
    result.set_stopped_by_signal(g_signalled.load(std::memory_order_relaxed));
  }
  drum::v1::WorkerMessage last;
  *last.mutable_result() = result;
  const bool sent = stream.Write(last);
  grpc::Status s = stream.Finish();
  if (!sent || !s.ok()) {
    std::fprintf(stderr, "%s: could not report the outcome to the daemon: %s\n", tag.c_str(),
                 s.error_message().c_str());
    return 1;
  }
  return 0;
}

int WorkerMain(const std::vector<std::string>& words) {
  CLI::App app{"drumsimd worker: run one attempt of one run for drumsimd (started by the daemon's executor)"};
  WorkerArgs args;
  std::string secret_file;
  app.add_option("--server", args.server, "the daemon's address, host:port or unix:PATH")->required();
  app.add_option("--run", args.run_id, "the run id")->required();
  app.add_option("--name", args.worker_name, "the worker's name shown by `drumsim get`");
  app.add_option("--secret-file", secret_file,
                 "file holding the attempt's secret (default: $DRUMSIM_WORKER_SECRET)");
  app.add_option("--ca", args.ca_file, "PEM CA bundle: connect with TLS");
  std::vector<std::string> reversed(words.rbegin(), words.rend());
  try {
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (!secret_file.empty()) {
    std::ifstream in(secret_file);
    std::getline(in, args.secret);
    if (!in && args.secret.empty()) {
      std::fprintf(stderr, "drumsimd worker: --secret-file %s: cannot read it\n", secret_file.c_str());
      return 2;
    }
  } else if (const char* env = std::getenv("DRUMSIM_WORKER_SECRET")) {
    args.secret = env;
  }
  if (args.secret.empty()) {
    std::fprintf(stderr, "drumsimd worker: no secret: set DRUMSIM_WORKER_SECRET or --secret-file\n");
    return 2;
  }
  return RunWorker(args);
}

}  // namespace drum::server
