#include "client/monitor_feed.h"

#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <thread>
#include <utility>

namespace drum::client {

namespace {

struct GrpcCode {
  int number;
  const char* name;
  int http;
};

GrpcCode CodeOf(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return {0, "OK", 200};
    case StatusCode::kCancelled:
      return {1, "CANCELLED", 499};
    case StatusCode::kInvalidArgument:
      return {3, "INVALID_ARGUMENT", 400};
    case StatusCode::kNotFound:
      return {5, "NOT_FOUND", 404};
    case StatusCode::kAlreadyExists:
      return {6, "ALREADY_EXISTS", 409};
    case StatusCode::kPermissionDenied:
      return {7, "PERMISSION_DENIED", 403};
    case StatusCode::kResourceExhausted:
      return {8, "RESOURCE_EXHAUSTED", 429};
    case StatusCode::kFailedPrecondition:
      return {9, "FAILED_PRECONDITION", 412};
    case StatusCode::kDiverged:  // a FAILED run's stream: ABORTED
      return {10, "ABORTED", 409};
    case StatusCode::kInternal:
      return {13, "INTERNAL", 500};
    case StatusCode::kUnavailable:
      return {14, "UNAVAILABLE", 503};
    case StatusCode::kDataLoss:
      return {15, "DATA_LOSS", 500};
    case StatusCode::kUnauthenticated:
      return {16, "UNAUTHENTICATED", 401};
  }
  return {2, "UNKNOWN", 500};
}

// A stream that ended before its final record for a reason that is not the
// caller's (UNAVAILABLE: the daemon drains or restarts; a stream that ended
// without its final record) is opened again after this pause, from where it
// stopped. NOT_FOUND, PERMISSION_DENIED and the like end the feed.
constexpr auto kRetryPause = std::chrono::seconds(2);

bool Retryable(const Status& s) {
  return s.code() == StatusCode::kUnavailable || s.code() == StatusCode::kInternal ||
         s.code() == StatusCode::kCancelled;
}

}  // namespace

std::string ErrorJson(const Status& status) {
  const GrpcCode c = CodeOf(status.code());
  return nlohmann::json{{"code", c.number}, {"status", c.name}, {"message", status.message()}}
      .dump();
}

int HttpStatusFor(const Status& status) { return CodeOf(status.code()).http; }

std::string ProtoJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(message, &out, options).ok()) return "{}";
  return out;
}

// ---- Feed -----------------------------------------------------------------------

void Feed::Append(std::string name, std::string data) {
  {
    MutexLock lock(mu_);
    events_.push_back({std::move(name), std::move(data)});
  }
  cv_.notify_all();
}

void Feed::SetProgress(std::string data) {
  {
    MutexLock lock(mu_);
    progress_ = Event{"progress", std::move(data)};
    ++progress_version_;
  }
  cv_.notify_all();
}

void Feed::Finish(std::string name, std::string data) {
  {
    MutexLock lock(mu_);
    final_ = Event{std::move(name), std::move(data)};
  }
  cv_.notify_all();
}

int64_t Feed::size() {
  MutexLock lock(mu_);
  return static_cast<int64_t>(events_.size());
}

bool Feed::finished() {
  MutexLock lock(mu_);
  return final_.has_value();
}

int Feed::readers() {
  MutexLock lock(mu_);
  return readers_;
}

void Feed::AddReader() {
  MutexLock lock(mu_);
  ++readers_;
}

void Feed::RemoveReader() {
  MutexLock lock(mu_);
  --readers_;
}

Feed::Batch Feed::Read(int64_t next, uint64_t progress_seen, double timeout_seconds) {
  MutexLock lock(mu_);
  const auto has_news = [&]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_) {
    return next < static_cast<int64_t>(events_.size()) || progress_version_ != progress_seen ||
           final_.has_value();
  };
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                            std::chrono::duration<double>(timeout_seconds));
  while (!has_news()) {
    if (cv_.wait_until(lock.native(), deadline) == std::cv_status::timeout) break;
  }
  Batch batch;
  batch.progress_version = progress_version_;
  if (next < 0) next = 0;
  // At most 2000 events a batch, so a tab catching up on a long run gets them
  // in pieces and a new final record is never held back long.
  const int64_t end = std::min<int64_t>(static_cast<int64_t>(events_.size()), next + 2000);
  for (int64_t i = next; i < end; ++i) batch.events.push_back(events_[i]);
  if (progress_version_ != progress_seen && progress_.has_value() && !final_.has_value()) {
    batch.progress = progress_;
  }
  if (final_.has_value() && end == static_cast<int64_t>(events_.size())) {
    batch.final_event = final_;
    batch.final_id = static_cast<int64_t>(events_.size());
  }
  return batch;
}

// ---- FeedHub ---------------------------------------------------------------------

int64_t FeedHub::streams_opened() {
  MutexLock lock(mu_);
  return streams_opened_;
}

std::shared_ptr<Feed> FeedHub::GetOrStart(const std::string& key, const Starter& start) {
  std::shared_ptr<Feed> feed;
  {
    MutexLock lock(mu_);
    auto it = feeds_.find(key);
    if (it != feeds_.end()) return it->second;
    // Make room: drop the oldest ended feeds nobody reads.
    size_t ended = 0;
    for (const auto& [k, f] : feeds_) ended += f->finished() ? 1 : 0;
    for (auto o = order_.begin(); ended >= max_ended_ && o != order_.end();) {
      auto f = feeds_.find(*o);
      if (f != feeds_.end() && f->second->finished() && f->second->readers() == 0) {
        feeds_.erase(f);
        o = order_.erase(o);
        --ended;
      } else {
        ++o;
      }
    }
    feed = std::make_shared<Feed>();
    feeds_[key] = feed;
    order_.push_back(key);
  }
  start(feed);
  return feed;
}

std::shared_ptr<Feed> FeedHub::RunFeed(const std::string& run_id,
                                       std::shared_ptr<DrumClient> client) {
  return GetOrStart("run/" + run_id, [&](std::shared_ptr<Feed> feed) {
    std::thread(&FeedHub::WatchRunLoop, this, run_id, client, std::move(feed)).detach();
  });
}

std::shared_ptr<Feed> FeedHub::SweepFeed(const std::string& sweep_id,
                                         std::shared_ptr<DrumClient> client) {
  return GetOrStart("sweep/" + sweep_id, [&](std::shared_ptr<Feed> feed) {
    std::thread(&FeedHub::WatchSweepLoop, this, sweep_id, client, std::move(feed)).detach();
  });
}

void FeedHub::WatchRunLoop(std::string run_id, std::shared_ptr<DrumClient> client,
                           std::shared_ptr<Feed> feed) {
  for (;;) {
    drum::v1::WatchRunRequest request;
    request.set_run_id(run_id);
    request.set_from_index(feed->size());
    request.set_view(drum::v1::RUN_VIEW_BASIC);
    {
      MutexLock lock(mu_);
      ++streams_opened_;
    }
    StatusOr<drum::v1::Run> run =
        client->WatchRun(request, [&](const drum::v1::WatchRunResponse& event) {
          if (event.has_sample()) {
            // Indices are consecutive from from_index; anything else is not listed.
            if (event.sample().index() == feed->size()) {
              feed->Append("sample", ProtoJson(event.sample()));
            }
          } else if (event.has_progress()) {
            feed->SetProgress(ProtoJson(event.progress()));
          }
          return true;
        });
    if (run.ok()) {
      feed->Finish("run", ProtoJson(*run));
      return;
    }
    if (!Retryable(run.status())) {
      feed->Finish("error", ErrorJson(run.status()));
      return;
    }
    std::fprintf(
        stderr, "drumsim monitor: WatchRun %s ended early (%s); reopening from sample %lld\n",
        run_id.c_str(), run.status().ToString().c_str(), static_cast<long long>(feed->size()));
    std::this_thread::sleep_for(kRetryPause);
  }
}

void FeedHub::WatchSweepLoop(std::string sweep_id, std::shared_ptr<DrumClient> client,
                             std::shared_ptr<Feed> feed) {
  for (;;) {
    {
      MutexLock lock(mu_);
      ++streams_opened_;
    }
    // A reopened WatchSweep starts again with every point's state: listed
    // again, those events only repeat what a reader already applied.
    StatusOr<drum::v1::Sweep> sweep =
        client->WatchSweep(sweep_id, [&](const drum::v1::WatchSweepResponse& event) {
          if (event.has_point()) {
            feed->Append("point", ProtoJson(event.point()));
          } else if (event.has_omega_c_fit()) {
            feed->Append("omega_c_fit", ProtoJson(event.omega_c_fit()));
          } else if (event.has_model_fit()) {
            feed->Append("model_fit", ProtoJson(event.model_fit()));
          }
          return true;
        });
    if (sweep.ok()) {
      feed->Finish("sweep", ProtoJson(*sweep));
      return;
    }
    if (!Retryable(sweep.status())) {
      feed->Finish("error", ErrorJson(sweep.status()));
      return;
    }
    std::this_thread::sleep_for(kRetryPause);
  }
}

}  // namespace drum::client
