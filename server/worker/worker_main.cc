#include "server/worker/worker_main.h"

#include <grpcpp/grpcpp.h>
#include <signal.h>
#include <sys/prctl.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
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
#include <vector>

#include "base/mutex.h"
#include "convert/progress_conversion.h"
#include "convert/sample_conversion.h"
#include "convert/summary_conversion.h"
#include "convert/work_assignment.h"
#include "drum/v1/worker_service.grpc.pb.h"
#include "engine/particle_csv.h"
#include "engine/run_scene.h"
#include "engine/scene.h"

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

// A status with which the daemon itself ended the call on purpose (it gave
// up on this worker, refused it, or recorded the result): never reconnect.
bool IsFinalAnswer(const grpc::Status& s) {
  switch (s.error_code()) {
    case grpc::StatusCode::OK:
    case grpc::StatusCode::ABORTED:
    case grpc::StatusCode::INVALID_ARGUMENT:
    case grpc::StatusCode::FAILED_PRECONDITION:
      return true;
    default:
      return false;  // UNAVAILABLE, CANCELLED, ...: the daemon or the link died
  }
}

// The worker's end of its Work calls: writes from the engine's thread (the
// only writer: hello, samples, progress, flushes and the result all come from
// it), reads (stops, flush acks) on a reader thread per call. When the call
// breaks without a final answer from the daemon (the daemon was killed or
// restarted), the writer pauses the engine where it is, says hello again with
// the same secret until a daemon takes the attempt back or
// `reconnect_timeout` seconds pass, then resends the samples the store does
// not hold (WorkAssignment.stored_samples) and goes on: a restarted daemon
// re-opens the sessions of the Slurm jobs it finds still running.
class WorkLink {
 public:
  static constexpr int kOpenRetrySeconds = 30;

  WorkLink(drum::v1::WorkerService::Stub* stub, drum::v1::WorkerMessage hello,
           double reconnect_timeout, std::string tag)
      : stub_(stub),
        hello_(std::move(hello)),
        reconnect_timeout_(reconnect_timeout),
        tag_(std::move(tag)) {}
  ~WorkLink() { Close(); }

  // The first call: hello, then the assignment. False if the daemon refused
  // the worker or went away; `status` says why.
  // A refusal by the daemon's guard against strangers (its cap of calls
  // without a hello is full, or the hello came after its deadline) is for now,
  // not for good: the call is tried again for up to kOpenRetrySeconds.
  bool Open(drum::v1::WorkAssignment* out, grpc::Status* status) {
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::seconds(kOpenRetrySeconds);
    double pause = 0.25;
    while (!Connect(out)) {
      *status = CloseCall();
      const bool busy = status->error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED ||
                        status->error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
      if (!busy || g_signalled.load(std::memory_order_relaxed) ||
          std::chrono::steady_clock::now() + std::chrono::duration<double>(pause) > deadline) {
        return false;
      }
      std::fprintf(stderr, "%s: the daemon is busy (%s); trying again\n", tag_.c_str(),
                   status->error_message().c_str());
      std::this_thread::sleep_for(std::chrono::duration<double>(pause));
      pause = std::min(2 * pause, 2.0);
    }
    return true;
  }
  // Sends a message, reconnecting if the call broke. Samples are kept (a
  // reconnect resends those the store lacks). False when the daemon is gone
  // for good: the engine is stopped.
  bool Write(const drum::v1::WorkerMessage& m) {
    if (m.has_samples()) {
      for (const drum::v1::Sample& s : m.samples().samples()) kept_.push_back(s);
    }
    while (true) {
      if (gone_) return false;
      if (!broken() && call_->stream->Write(m)) return true;
      if (!Reconnect()) {
        gone_ = true;
        g_stop.store(true, std::memory_order_release);
        return false;
      }
      if (m.has_samples()) return true;  // resent with the kept ones
    }
  }
  // Asks the daemon to make every sample sent so far durable; true once it has
  // (false: the store failed, or the daemon is gone for good).
  bool Flush() {
    while (!gone_) {
      const int64_t seq = ++flush_seq_;
      const uint64_t generation = generation_;
      drum::v1::WorkerMessage m;
      m.mutable_flush()->set_sequence(seq);
      if (!Write(m)) return false;
      if (generation != generation_) continue;  // reconnected while sending: ask again
      MutexLock lock(ack_mu_);
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
      while (acked_ < seq && !reader_done_) {
        if (ack_cv_.wait_until(lock.native(), deadline) == std::cv_status::timeout) break;
      }
      if (acked_ >= seq) return ack_ok_;
      if (!reader_done_) return false;  // no answer in 120 s
      // The call broke before the ack: the next Write reconnects; ask again.
    }
    return false;
  }
  // Sends the result and ends the call; reconnects (and sends it again) if the
  // daemon went away before it answered. OK once the daemon has it.
  grpc::Status SendResult(const drum::v1::WorkerMessage& result) {
    while (true) {
      if (!Write(result)) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the daemon is gone");
      grpc::Status s = CloseCall();
      if (s.ok() || IsFinalAnswer(s) || !Reconnect(/*closed=*/true)) return s;
    }
  }

 private:
  struct Call {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<drum::v1::WorkerMessage, drum::v1::DaemonMessage>>
        stream;
    std::thread reader;
    bool finished = false;
    grpc::Status status;
  };

  bool broken() {
    MutexLock lock(ack_mu_);
    return reader_done_;
  }
  // Starts a call (the run and secret in its metadata, then the hello), reads
  // the assignment, then starts the reader thread.
  bool Connect(drum::v1::WorkAssignment* out) {
    call_ = std::make_unique<Call>();
    // The daemon admits the call on its metadata before it reads the hello.
    call_->context.AddMetadata(kWorkRunMetadataKey, hello_.hello().run_id());
    call_->context.AddMetadata(kWorkSecretMetadataKey, hello_.hello().secret());
    call_->stream = stub_->Work(&call_->context);
    {
      MutexLock lock(ack_mu_);
      reader_done_ = false;
    }
    if (!call_->stream->Write(hello_)) return false;
    drum::v1::DaemonMessage m;
    bool got = false;
    while (!got && call_->stream->Read(&m)) got = m.has_assignment();
    if (!got) return false;
    *out = m.assignment();
    ++generation_;
    Call* call = call_.get();
    call_->reader = std::thread([this, call] {
      drum::v1::DaemonMessage msg;
      while (call->stream->Read(&msg)) {
        if (msg.has_stop()) {
          if (msg.stop().checkpoint()) g_checkpoint_and_stop.store(true, std::memory_order_relaxed);
          g_stop.store(true, std::memory_order_release);
        } else if (msg.has_flush_ack()) {
          MutexLock lock(ack_mu_);
          acked_ = msg.flush_ack().sequence();
          ack_ok_ = msg.flush_ack().ok();
          ack_cv_.notify_all();
        }
      }
      MutexLock lock(ack_mu_);
      reader_done_ = true;
      ack_cv_.notify_all();
    });
    return true;
  }
  // Ends the current call (half-close, join the reader) and returns its status.
  grpc::Status CloseCall() {
    if (!call_ || call_->finished) return call_ ? call_->status : grpc::Status::OK;
    call_->stream->WritesDone();
    if (call_->reader.joinable()) {
      // The daemon answers a half-close by ending the call; a dead one may not.
      bool reader_done = false;
      {
        MutexLock lock(ack_mu_);
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
        while (!reader_done_) {
          if (ack_cv_.wait_until(lock.native(), deadline) == std::cv_status::timeout) break;
        }
        reader_done = reader_done_;
      }
      if (!reader_done) call_->context.TryCancel();
    }
    if (call_->reader.joinable()) call_->reader.join();
    call_->status = call_->stream->Finish();
    call_->finished = true;
    return call_->status;
  }
  void Close() {
    if (call_ && !call_->finished) {
      call_->context.TryCancel();
      CloseCall();
    }
  }
  // The call broke: ends it and, unless the daemon ended it on purpose, says
  // hello again until a daemon takes the attempt back. Then resends the kept
  // samples from the index the store holds. False: give up (the engine stops).
  bool Reconnect(bool closed = false) {
    grpc::Status last = closed ? call_->status : CloseCall();
    if (IsFinalAnswer(last) && !closed) {
      std::fprintf(stderr, "%s: the daemon ended the call: %s\n", tag_.c_str(),
                   last.error_message().c_str());
      return false;
    }
    if (reconnect_timeout_ <= 0) return false;
    std::fprintf(stderr,
                 "%s: lost the daemon (%s); reconnecting for up to %g s, the engine paused\n",
                 tag_.c_str(), last.error_message().c_str(), reconnect_timeout_);
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(reconnect_timeout_));
    double pause = 0.5;
    while (std::chrono::steady_clock::now() < deadline) {
      if (g_signalled.load(std::memory_order_relaxed)) {
        std::fprintf(stderr, "%s: a signal while reconnecting: giving up\n", tag_.c_str());
        return false;
      }
      drum::v1::WorkAssignment again;
      if (Connect(&again)) {
        const int64_t from = again.stored_samples();
        drum::v1::WorkerMessage batch;
        bool ok = true;
        for (const drum::v1::Sample& s : kept_) {
          if (s.index() < from) continue;
          *batch.mutable_samples()->add_samples() = s;
          if (batch.samples().samples_size() >= 256) {
            ok = ok && call_->stream->Write(batch);
            batch.Clear();
          }
        }
        if (batch.samples().samples_size() > 0) ok = ok && call_->stream->Write(batch);
        if (ok) {
          std::fprintf(stderr, "%s: reconnected; resent the samples from index %lld on\n",
                       tag_.c_str(), static_cast<long long>(from));
          return true;
        }
      }
      grpc::Status s = CloseCall();
      if (s.error_code() == grpc::StatusCode::ABORTED ||
          s.error_code() == grpc::StatusCode::FAILED_PRECONDITION) {
        std::fprintf(stderr, "%s: the daemon refused the reconnect: %s\n", tag_.c_str(),
                     s.error_message().c_str());
        return false;
      }
      // PERMISSION_DENIED too: a restarted daemon re-opens its sessions only
      // once it has reconciled with Slurm; until then it does not know us.
      std::this_thread::sleep_for(std::chrono::duration<double>(pause));
      pause = std::min(2 * pause, 5.0);
    }
    std::fprintf(stderr, "%s: no daemon took the attempt back within %g s\n", tag_.c_str(),
                 reconnect_timeout_);
    return false;
  }

  drum::v1::WorkerService::Stub* const stub_;
  const drum::v1::WorkerMessage hello_;
  const double reconnect_timeout_;  // s; 0 = never reconnect
  const std::string tag_;
  std::unique_ptr<Call> call_;          // writer thread only
  std::vector<drum::v1::Sample> kept_;  // writer thread only: every sample of this attempt
  bool gone_ = false;                   // writer thread only
  uint64_t generation_ = 0;             // writer thread only: calls opened
  int64_t flush_seq_ = 0;               // writer thread only
  Mutex ack_mu_;
  std::condition_variable ack_cv_;
  int64_t acked_ ABSL_GUARDED_BY(ack_mu_) = 0;
  bool ack_ok_ ABSL_GUARDED_BY(ack_mu_) = false;
  bool reader_done_ ABSL_GUARDED_BY(ack_mu_) = false;  // the current call's reader ended
};

// SIGTERM, SIGINT and SIGUSR1 stop the engine with a checkpoint (OnStopSignal);
// unblocked, since a parent may have blocked them.
void InstallStopSignals() {
  struct sigaction sa = {};
  sa.sa_handler = OnStopSignal;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) sigaction(sig, &sa, nullptr);
  sigset_t unblock;
  sigemptyset(&unblock);
  for (int sig : {SIGTERM, SIGINT, SIGUSR1}) sigaddset(&unblock, sig);
  pthread_sigmask(SIG_UNBLOCK, &unblock, nullptr);
}

// A stub on a channel to the daemon (TLS with --ca) that connected within 30 s;
// null after printing why, with the exit code in *exit_code.
std::unique_ptr<drum::v1::WorkerService::Stub> ConnectToDaemon(const WorkerArgs& args,
                                                               const std::string& tag,
                                                               int* exit_code) {
  std::string error;
  std::shared_ptr<grpc::ChannelCredentials> credentials = Credentials(args, &error);
  if (!credentials) {
    std::fprintf(stderr, "%s: %s\n", tag.c_str(), error.c_str());
    *exit_code = 2;
    return nullptr;
  }
  std::shared_ptr<grpc::Channel> channel = grpc::CreateChannel(args.server, credentials);
  if (!channel->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(30))) {
    std::fprintf(stderr, "%s: cannot reach the daemon at %s within 30 s\n", tag.c_str(),
                 args.server.c_str());
    *exit_code = 1;
    return nullptr;
  }
  return drum::v1::WorkerService::NewStub(channel);
}

// The worker's hello: its run, the attempt's secret and the worker's name.
drum::v1::WorkerMessage WorkerHello(const WorkerArgs& args) {
  drum::v1::WorkerMessage hello;
  hello.mutable_hello()->set_run_id(args.run_id);
  hello.mutable_hello()->set_secret(args.secret);
  hello.mutable_hello()->set_worker_name(args.worker_name.empty()
                                             ? HostName() + "/pid " + std::to_string(getpid())
                                             : args.worker_name);
  return hello;
}

// The engine's options as the assignment gives them.
engine::RunOptions RunOptionsOf(const drum::v1::WorkAssignment& assignment) {
  engine::RunOptions options;
  options.bed_cache_dir = assignment.bed_cache_dir();
  options.snapshot_dir = assignment.snapshot_dir();
  options.progress_interval =
      assignment.progress_interval() > 0 ? assignment.progress_interval() : 0.5;
  options.keep_samples = true;  // the end-of-run analysis needs them
  options.checkpoint_path = assignment.checkpoint_path();
  options.checkpoint_interval = assignment.checkpoint_interval();
  options.cost_limits = CostLimitsOf(assignment);
  options.threads = std::max(1, assignment.engine_threads());
  return options;
}

// Runs the assigned scene, streaming its samples (in batches) and progress to
// the daemon and flushing them before each checkpoint; returns the result to
// report (the particles file written when the run succeeds).
drum::v1::WorkerResult RunAssignment(const drum::v1::WorkAssignment& assignment, WorkLink* stream,
                                     const std::string& tag) {
  drum::v1::WorkerResult result;
  StatusOr<engine::Scene> scene = engine::SceneFromJsonText(assignment.scene_json());
  if (!scene.ok()) {
    result.set_status_code(static_cast<int32_t>(scene.status().code()));
    result.set_status_message(scene.status().message());
    return result;
  }
  const engine::RunOptions options = RunOptionsOf(assignment);
  const size_t batch =
      assignment.batch_samples() > 1 ? static_cast<size_t>(assignment.batch_samples()) : 1;
  drum::v1::WorkerMessage pending;  // samples not yet sent
  auto send_samples = [&] {
    if (pending.samples().samples_size() == 0) return;
    stream->Write(pending);
    pending.Clear();
  };
  engine::RunCallbacks callbacks;
  callbacks.cancel = &g_stop;
  callbacks.checkpoint_and_stop = &g_checkpoint_and_stop;
  callbacks.before_checkpoint = [&] {
    send_samples();
    return stream->Flush();
  };
  callbacks.on_sample = [&](const engine::Sample& s) {
    *pending.mutable_samples()->add_samples() = SampleToProto(s);
    if (static_cast<size_t>(pending.samples().samples_size()) >= batch) send_samples();
  };
  callbacks.on_progress = [&](const engine::Progress& p) {
    send_samples();
    drum::v1::WorkerMessage m;
    *m.mutable_progress() = ProgressToProto(p);
    stream->Write(m);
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
  if (outcome.status.ok() && !assignment.particles_path().empty()) {
    // The daemon serves it (ReadRunFile); a failure to write it is not the run's.
    if (Status st = engine::WriteParticlesCsv(assignment.particles_path(), outcome.final_state);
        !st.ok()) {
      std::fprintf(stderr, "%s: %s\n", tag.c_str(), st.message().c_str());
    }
  }
  result.set_checkpointed_at_stop(outcome.summary.checkpointed_at_stop);
  result.set_resumed_from_step(outcome.summary.resumed_from_step);
  result.set_stopped_by_signal(g_signalled.load(std::memory_order_relaxed));
  return result;
}

}  // namespace

int RunWorker(const WorkerArgs& args) {
  InstallStopSignals();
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
  int exit_code = 1;
  std::unique_ptr<drum::v1::WorkerService::Stub> stub = ConnectToDaemon(args, tag, &exit_code);
  if (!stub) return exit_code;
  WorkLink stream(stub.get(), WorkerHello(args), args.reconnect_timeout, tag);
  drum::v1::WorkAssignment assignment;
  grpc::Status refused;
  if (!stream.Open(&assignment, &refused)) {
    std::fprintf(stderr, "%s: the daemon at %s refused the worker: %s\n", tag.c_str(),
                 args.server.c_str(), refused.error_message().c_str());
    return 1;
  }
  drum::v1::WorkerMessage last;
  *last.mutable_result() = RunAssignment(assignment, &stream, tag);
  grpc::Status s = stream.SendResult(last);
  if (!s.ok()) {
    std::fprintf(stderr, "%s: could not report the outcome to the daemon: %s\n", tag.c_str(),
                 s.error_message().c_str());
    return 1;
  }
  return 0;
}

StatusOr<ArrayIndexEntry> ReadArrayIndex(const std::string& path, int64_t task) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("--array-index " + path + ": cannot read the file");
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.empty()) continue;
    const size_t a = line.find('\t');
    const size_t b = a == std::string::npos ? a : line.find('\t', a + 1);
    if (b == std::string::npos || line.find('\t', b + 1) != std::string::npos) {
      return Status::InvalidArgument("--array-index " + path + " line " + std::to_string(n) +
                                     ": expected \"<task>\\t<run id>\\t<secret file>\"");
    }
    char* end = nullptr;
    const long long k = std::strtoll(line.c_str(), &end, 10);
    if (end != line.c_str() + a) {
      return Status::InvalidArgument("--array-index " + path + " line " + std::to_string(n) +
                                     ": task \"" + line.substr(0, a) + "\" is not an integer");
    }
    if (k == task) return ArrayIndexEntry{line.substr(a + 1, b - a - 1), line.substr(b + 1)};
  }
  return Status::NotFound("--array-index " + path + ": no line for array task " +
                          std::to_string(task));
}

namespace {

// The attempt's secret into `args`: the first line of `secret_file`, else
// $DRUMSIM_WORKER_SECRET. The run id and the secret go into the call's
// metadata, which takes only printable ASCII. Returns 0, or the exit code of a
// usage error (reported on stderr).
int ReadCredentials(const std::string& secret_file, WorkerArgs* args) {
  if (!secret_file.empty()) {
    std::ifstream in(secret_file);
    std::getline(in, args->secret);
    if (!in && args->secret.empty()) {
      std::fprintf(stderr, "drumsimd worker: --secret-file %s: cannot read it\n",
                   secret_file.c_str());
      return 2;
    }
  } else if (const char* env = std::getenv("DRUMSIM_WORKER_SECRET")) {
    args->secret = env;
  }
  if (args->secret.empty()) {
    std::fprintf(stderr,
                 "drumsimd worker: no secret: set DRUMSIM_WORKER_SECRET or --secret-file\n");
    return 2;
  }
  auto metadata_safe = [](const std::string& v) {
    return !v.empty() &&
           std::all_of(v.begin(), v.end(), [](char c) { return c > 0x20 && c < 0x7f; });
  };
  if (!metadata_safe(args->run_id) || !metadata_safe(args->secret)) {
    std::fprintf(stderr,
                 "drumsimd worker: the run id and the secret must be printable ASCII without "
                 "spaces\n");
    return 2;
  }
  return 0;
}

}  // namespace

int WorkerMain(const std::vector<std::string>& words) {
  CLI::App app{
      "drumsimd worker: run one attempt of one run for drumsimd (started by the daemon's "
      "executor)"};
  WorkerArgs args;
  std::string secret_file;
  app.add_option("--server", args.server, "the daemon's address, host:port or unix:PATH")
      ->required();
  CLI::Option* run_option = app.add_option("--run", args.run_id, "the run id");
  app.add_option("--name", args.worker_name, "the worker's name shown by `drumsim get`");
  app.add_option("--secret-file", secret_file,
                 "file holding the attempt's secret (default: $DRUMSIM_WORKER_SECRET)");
  app.add_option("--ca", args.ca_file, "PEM CA bundle: connect with TLS");
  std::string array_index;
  int64_t array_task = -1;
  app.add_option(
      "--array-index", array_index,
      "a Slurm job array's index file: the run and secret file of this element (instead of --run)");
  app.add_option("--array-task", array_task,
                 "the element's task id (default: $SLURM_ARRAY_TASK_ID)");
  app.add_option(
         "--reconnect-timeout", args.reconnect_timeout,
         "s to keep reconnecting, the engine paused, when the daemon goes away (0: stop at once)")
      ->check(CLI::Range(0.0, 86400.0));
  std::vector<std::string> reversed(words.rbegin(), words.rend());
  try {
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (!array_index.empty()) {
    if (!args.run_id.empty() || !secret_file.empty()) {
      std::fprintf(stderr,
                   "drumsimd worker: --array-index takes the place of --run and --secret-file\n");
      return 2;
    }
    if (array_task < 0) {
      const char* env = std::getenv("SLURM_ARRAY_TASK_ID");
      char* end = nullptr;
      array_task = env != nullptr ? std::strtoll(env, &end, 10) : -1;
      if (env == nullptr || *env == '\0' || *end != '\0' || array_task < 0) {
        std::fprintf(stderr,
                     "drumsimd worker: --array-index needs --array-task K or $SLURM_ARRAY_TASK_ID "
                     "(a non-negative integer; got \"%s\")\n",
                     env != nullptr ? env : "");
        return 2;
      }
    }
    StatusOr<ArrayIndexEntry> entry = ReadArrayIndex(array_index, array_task);
    if (!entry.ok()) {
      std::fprintf(stderr, "drumsimd worker: %s\n", entry.status().message().c_str());
      return 2;
    }
    args.run_id = entry->run_id;
    secret_file = entry->secret_file;
  } else if (run_option->count() == 0) {
    std::fprintf(stderr, "drumsimd worker: --run ID (or --array-index FILE) is required\n");
    return 2;
  }
  if (const int code = ReadCredentials(secret_file, &args); code != 0) return code;
  return RunWorker(args);
}

}  // namespace drum::server
