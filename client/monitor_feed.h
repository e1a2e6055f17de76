// The monitor's live streams (`drumsim monitor`, docs/monitor.md): one
// WatchRun per run and one WatchSweep per sweep at the daemon, however many
// browser tabs follow it. A Feed keeps every event of its stream in order (as
// the proto's JSON mapping, ready for Server-Sent Events), so a tab that
// connects late or resumes by Last-Event-ID reads the events it has not seen
// from memory; the daemon sees one stream.
//
// Event ids: the position in the feed's list, which for a run is the sample
// index (the feed watches from index 0 and WatchRun's indices are
// consecutive). Progress events are not listed: only the latest is kept and
// sent to each reader when it changes. The last event is the final record
// ("run" or "sweep") or an "error" with the gRPC code and message.
//
// Thread-safety: every method may be called from any thread. A feed's stream
// runs on its own thread, which ends with the stream; a feed whose stream has
// ended stays in its FeedHub (bounded; the oldest unread ended feeds go first).
#ifndef DRUM_CLIENT_MONITOR_FEED_H_
#define DRUM_CLIENT_MONITOR_FEED_H_

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/mutex.h"
#include "base/status.h"
#include "client/drum_client.h"

namespace drum::client {

// The JSON body of an error: {"code": <gRPC code number>, "status": "NOT_FOUND",
// "message": "..."}; and the HTTP status of a drum::Status (gRPC's usual map:
// 400, 401, 403, 404, 409, 412, 429, 499, 500, 503).
std::string ErrorJson(const Status& status);
int HttpStatusFor(const Status& status);

// A protobuf message in the proto's JSON mapping (proto field names, enums by
// name, every field printed).
std::string ProtoJson(const google::protobuf::Message& message);

class Feed {
 public:
  struct Event {
    std::string name;  // "sample", "point", "omega_c_fit", "model_fit", "progress", "run", ...
    std::string data;  // JSON
  };
  // What a reader gets from Read: the listed events from its position on, the
  // latest progress if it changed since `progress_seen`, and the final event
  // once the reader has every listed event.
  struct Batch {
    std::vector<Event> events;  // ids next, next + 1, ...
    std::optional<Event> progress;
    uint64_t progress_version = 0;
    std::optional<Event> final_event;
    int64_t final_id = 0;  // the id the final event carries (= the list's size)
  };

  Feed() = default;
  Feed(const Feed&) = delete;
  Feed& operator=(const Feed&) = delete;

  // Called by the stream's thread.
  void Append(std::string name, std::string data);
  void SetProgress(std::string data);
  void Finish(std::string name, std::string data);
  int64_t size();

  // Waits up to `timeout_seconds` until there is something beyond `next` (or
  // newer progress, or the end), then returns it (empty on timeout).
  Batch Read(int64_t next, uint64_t progress_seen, double timeout_seconds);

  bool finished();
  // Readers attached now (HTTP streams open on this feed).
  int readers();
  void AddReader();
  void RemoveReader();

 private:
  Mutex mu_;
  std::condition_variable cv_;
  std::vector<Event> events_ ABSL_GUARDED_BY(mu_);
  std::optional<Event> progress_ ABSL_GUARDED_BY(mu_);
  uint64_t progress_version_ ABSL_GUARDED_BY(mu_) = 0;
  std::optional<Event> final_ ABSL_GUARDED_BY(mu_);
  int readers_ ABSL_GUARDED_BY(mu_) = 0;
};

// The feeds of one monitor, by run or sweep id. Get starts the stream on the
// first request for an id, with the requester's DrumClient (its identity; the
// caller authorizes later readers itself, e.g. by a GetRun with theirs).
class FeedHub {
 public:
  explicit FeedHub(size_t max_ended_feeds = 64) : max_ended_(max_ended_feeds) {}
  FeedHub(const FeedHub&) = delete;
  FeedHub& operator=(const FeedHub&) = delete;

  std::shared_ptr<Feed> RunFeed(const std::string& run_id, std::shared_ptr<DrumClient> client);
  std::shared_ptr<Feed> SweepFeed(const std::string& sweep_id, std::shared_ptr<DrumClient> client);

  // Streams opened at the daemon so far (WatchRun and WatchSweep calls,
  // reopened ones included).
  int64_t streams_opened();

 private:
  using Starter = std::function<void(std::shared_ptr<Feed>)>;
  std::shared_ptr<Feed> GetOrStart(const std::string& key, const Starter& start);
  void WatchRunLoop(std::string run_id, std::shared_ptr<DrumClient> client,
                    std::shared_ptr<Feed> feed);
  void WatchSweepLoop(std::string sweep_id, std::shared_ptr<DrumClient> client,
                      std::shared_ptr<Feed> feed);

  const size_t max_ended_;
  Mutex mu_;
  std::map<std::string, std::shared_ptr<Feed>> feeds_ ABSL_GUARDED_BY(mu_);
  std::vector<std::string> order_ ABSL_GUARDED_BY(mu_);  // keys, oldest first
  int64_t streams_opened_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace drum::client

#endif  // DRUM_CLIENT_MONITOR_FEED_H_
