#include "server/exec/run_hub.h"

#include <algorithm>
#include <utility>

#include "server/records/grpc_status.h"
#include "server/records/run_conversion.h"

namespace drum::server {

namespace {

grpc::Status EndStatusFor(const storage::RunRecord& record) {
  if (record.state == storage::RunState::kFailed) {
    return grpc::Status(grpc::StatusCode::ABORTED,
                        record.failure_reason.empty() ? "run failed" : record.failure_reason);
  }
  return grpc::Status::OK;
}

}  // namespace

// ---------------------------------------------------------------------------
// WatchSession

WatchSession::WatchSession(RunHub* hub, Options options)
    : hub_(hub), options_(std::move(options)), next_(options_.from_index) {}

WatchSession::~WatchSession() = default;

void WatchSession::Start() {
  if (!hub_->Register(shared_from_this())) {
    MutexLock lock(mu_);
    error_status_ = grpc::Status(grpc::StatusCode::UNAVAILABLE, "drumsimd is shutting down");
    mode_ = Mode::kDone;
  }
  Pump();
}

int64_t WatchSession::next_index() const {
  MutexLock lock(mu_);
  return next_;
}

void WatchSession::OnWriteDone(bool ok) {
  {
    MutexLock lock(mu_);
    writing_ = false;
    if (!buffer_.empty()) buffer_.pop_front();
    if (!ok) cancelled_ = true;
  }
  Pump();
}

void WatchSession::OnCancelled() {
  {
    MutexLock lock(mu_);
    cancelled_ = true;
  }
  Pump();
}

void WatchSession::OnDone() { hub_->Remove(this); }

void WatchSession::QueueFinalLocked(const drum::v1::Run& run, const grpc::Status& status) {
  buffer_.emplace_back();
  *buffer_.back().mutable_run() = run;
  final_status_ = status;
  mode_ = Mode::kDone;
}

void WatchSession::Pump() {
  enum class Action { kNone, kWrite, kFinish, kFill };
  Action action = Action::kNone;
  const drum::v1::WatchRunResponse* message = nullptr;
  grpc::Status status;
  {
    MutexLock lock(mu_);
    if (finish_called_ || writing_) return;
    if (cancelled_) {
      status = grpc::Status(grpc::StatusCode::CANCELLED, "watch cancelled");
      action = Action::kFinish;
    } else if (error_status_) {
      status = *error_status_;
      action = Action::kFinish;
    } else if (!buffer_.empty()) {
      action = Action::kWrite;
    } else if (progress_ && !final_status_) {
      buffer_.emplace_back();
      *buffer_.back().mutable_progress() = std::move(*progress_);
      progress_.reset();
      action = Action::kWrite;
    } else if (final_status_) {
      status = *final_status_;
      action = Action::kFinish;
    } else if (mode_ == Mode::kFilling && !fill_scheduled_) {
      fill_scheduled_ = true;
      action = Action::kFill;
    }
    if (action == Action::kFinish) {
      finish_called_ = true;
      mode_ = Mode::kDone;
      buffer_.clear();
      progress_.reset();
    } else if (action == Action::kWrite) {
      writing_ = true;
      message = &buffer_.front();  // stays put until OnWriteDone pops it
    }
  }
  switch (action) {
    case Action::kWrite:
      DoWrite(*message);
      break;
    case Action::kFinish:
      DoFinish(status);
      break;
    case Action::kFill:
      hub_->ScheduleFill(shared_from_this());
      break;
    case Action::kNone:
      break;
  }
}

// ---------------------------------------------------------------------------
// RunHub

RunHub::RunHub(storage::RunStore* store, Options options) : store_(store), options_(options) {
  const int n = std::max(1, options_.catch_up_threads);
  for (int i = 0; i < n; ++i) threads_.emplace_back([this] { CatchUpLoop(); });
}

RunHub::~RunHub() {
  {
    MutexLock lock(queue_mu_);
    stop_ = true;
    queue_.clear();
  }
  queue_cv_.notify_all();
  for (auto& t : threads_) t.join();
}

bool RunHub::Register(const std::shared_ptr<WatchSession>& session) {
  MutexLock lock(mu_);
  if (shutdown_) return false;
  sessions_[session.get()] = session;
  return true;
}

void RunHub::Remove(WatchSession* session) {
  MutexLock lock(mu_);
  sessions_.erase(session);
  auto it = runs_.find(session->run_id());
  if (it == runs_.end()) return;
  Entry& e = it->second;
  for (auto* set : {&e.live, &e.waiters}) {
    for (auto s = set->begin(); s != set->end(); ++s) {
      if (s->get() == session) {
        set->erase(s);
        break;
      }
    }
  }
  if (!e.active && e.live.empty() && e.waiters.empty()) runs_.erase(it);
}

size_t RunHub::SessionCount() const {
  MutexLock lock(mu_);
  return sessions_.size();
}

void RunHub::ScheduleFill(std::shared_ptr<WatchSession> session) {
  {
    MutexLock lock(queue_mu_);
    if (stop_) return;
    queue_.push_back(std::move(session));
  }
  queue_cv_.notify_one();
}

void RunHub::CatchUpLoop() {
  while (true) {
    std::shared_ptr<WatchSession> session;
    {
      MutexLock lock(queue_mu_);
      while (!stop_ && queue_.empty()) queue_cv_.wait(lock.native());
      if (stop_) return;
      session = std::move(queue_.front());
      queue_.pop_front();
    }
    Fill(session);
  }
}

// What Fill's first phase decided: whether the store must be read, and what.
struct RunHub::FillPlan {
  bool need_store = false;
  bool active_path = false;  // the run is active here and the cursor is behind its ring
  int64_t from = 0;          // the cursor
  int64_t limit = 0;         // samples to read at most
  uint64_t seq = 0;          // seq_ when planned: a change means the run started or stopped
};

// What the store answered (read without any lock held).
struct RunHub::FillRead {
  Status error;
  std::optional<storage::RunRecord> record;  // unless active_path
  std::vector<engine::Sample> samples;
  bool exhausted = false;    // fewer samples than asked for: the store's end
  int64_t sample_count = 0;  // for the final record, once exhausted
};

void RunHub::Fill(const std::shared_ptr<WatchSession>& s) {
  const FillPlan plan = PlanFill(s);
  if (plan.need_store) ApplyFill(s, plan, ReadForFill(*s, plan));
  s->Pump();
}

RunHub::FillPlan RunHub::PlanFill(const std::shared_ptr<WatchSession>& s) {
  using Mode = WatchSession::Mode;
  FillPlan plan;
  MutexLock hub_lock(mu_);
  MutexLock lock(s->mu_);
  const size_t cap = std::max<size_t>(2, s->options_.buffer_capacity);
  const size_t room = s->buffer_.size() < cap ? cap - s->buffer_.size() : 0;
  bool done = s->mode_ != Mode::kFilling || s->finish_called_ || room == 0;
  auto it = runs_.find(s->run_id());
  if (!done && !s->options_.stored_only && it != runs_.end() && it->second.active) {
    Entry& e = it->second;
    if (s->next_ >= e.ring_first) {
      // Everything from the cursor on is in memory: copy it, and go live once
      // the cursor reaches the newest sample.
      size_t left = room;
      while (s->next_ < e.next_index && left > 0) {
        s->buffer_.emplace_back();
        *s->buffer_.back().mutable_sample() = e.ring[static_cast<size_t>(s->next_ - e.ring_first)];
        ++s->next_;
        --left;
      }
      if (s->next_ >= e.next_index) {
        s->mode_ = Mode::kLive;
        e.live.insert(s);
      }
      done = true;
    } else {
      // Behind the ring: those samples are persisted (the ring only drops
      // persisted samples).
      plan.active_path = true;
      plan.limit = std::min<int64_t>(static_cast<int64_t>(room), e.ring_first - s->next_);
    }
  } else {
    plan.limit = static_cast<int64_t>(room);
  }
  plan.from = s->next_;
  plan.seq = seq_;
  if (done) s->fill_scheduled_ = false;
  plan.need_store = !done;
  return plan;
}

RunHub::FillRead RunHub::ReadForFill(const WatchSession& s, const FillPlan& plan) {
  const std::string& run_id = s.run_id();
  FillRead read;
  if (!plan.active_path) {
    StatusOr<storage::RunRecord> r = store_->GetRun(run_id);
    if (r.ok()) {
      read.record = std::move(*r);
    } else {
      read.error = r.status();
    }
  }
  if (read.error.ok()) {
    StatusOr<std::vector<engine::Sample>> samples =
        store_->ReadSamples(run_id, plan.from, plan.limit);
    if (samples.ok()) {
      read.samples = std::move(*samples);
    } else {
      read.error = samples.status();
    }
  }
  read.exhausted = static_cast<int64_t>(read.samples.size()) < plan.limit;
  if (read.error.ok() && read.record && read.exhausted &&
      (s.options_.stored_only || storage::IsTerminal(read.record->state))) {
    read.sample_count = store_->SampleCount(run_id);
  }
  return read;
}

void RunHub::ApplyFill(const std::shared_ptr<WatchSession>& s, const FillPlan& plan,
                       const FillRead& read) {
  using Mode = WatchSession::Mode;
  const std::string& run_id = s->run_id();
  MutexLock hub_lock(mu_);
  MutexLock lock(s->mu_);
  s->fill_scheduled_ = false;
  if (s->mode_ != Mode::kFilling || s->finish_called_) return;  // cancelled or shut down meanwhile
  if (!read.error.ok()) {
    s->error_status_ = ToGrpcStatus(read.error);
    s->mode_ = Mode::kDone;
    return;
  }
  bool gap = false;
  for (const engine::Sample& sample : read.samples) {
    if (sample.index < s->next_) continue;
    if (sample.index != s->next_) {
      gap = true;
      break;
    }
    s->buffer_.emplace_back();
    *s->buffer_.back().mutable_sample() = SampleToProto(sample);
    ++s->next_;
  }
  if (gap || (plan.active_path && read.samples.empty())) {
    s->error_status_ = ToGrpcStatus(Status::DataLoss("sample " + std::to_string(s->next_) + " of " +
                                                     run_id + " is missing from the store"));
    s->mode_ = Mode::kDone;
  } else if (!plan.active_path && read.exhausted) {
    const storage::RunRecord& record = *read.record;
    if (seq_ != plan.seq) {
      // The run started or stopped while we read: look again (Pump reschedules).
    } else if (s->options_.stored_only) {
      s->QueueFinalLocked(RunToProto(record, read.sample_count, s->options_.full_view),
                          grpc::Status::OK);
    } else if (storage::IsTerminal(record.state)) {
      s->QueueFinalLocked(RunToProto(record, read.sample_count, s->options_.full_view),
                          EndStatusFor(record));
    } else {
      // Queued (or claimed, not yet activated): wait for the worker.
      s->mode_ = Mode::kWaiting;
      runs_[run_id].waiters.insert(s);
    }
  }
}

void RunHub::TrimLocked(Entry* e) {
  while (e->ring.size() > options_.ring_capacity && e->ring_first < e->persisted) {
    e->ring.pop_front();
    ++e->ring_first;
  }
}

void RunHub::WakeAllLocked(const std::string& run_id,
                           std::vector<std::shared_ptr<WatchSession>>* to_pump) {
  auto it = runs_.find(run_id);
  if (it == runs_.end()) return;
  Entry& e = it->second;
  for (auto* set : {&e.live, &e.waiters}) {
    for (const auto& s : *set) {
      MutexLock lock(s->mu_);
      if (s->mode_ == WatchSession::Mode::kLive || s->mode_ == WatchSession::Mode::kWaiting) {
        s->mode_ = WatchSession::Mode::kFilling;
        to_pump->push_back(s);
      }
    }
    set->clear();
  }
  if (!e.active) runs_.erase(it);
}

void RunHub::Activate(const std::string& run_id) {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    ++seq_;
    Entry& e = runs_[run_id];
    e.active = true;
    e.ring.clear();
    e.ring_first = 0;
    e.next_index = 0;
    e.persisted = 0;
    WakeAllLocked(run_id, &to_pump);
  }
  for (const auto& s : to_pump) s->Pump();
}

void RunHub::Deactivate(const std::string& run_id) {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    ++seq_;
    auto it = runs_.find(run_id);
    if (it == runs_.end()) return;
    it->second.active = false;
    it->second.ring.clear();
    WakeAllLocked(run_id, &to_pump);
  }
  for (const auto& s : to_pump) s->Pump();
}

void RunHub::Poke(const std::string& run_id) {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    ++seq_;
    WakeAllLocked(run_id, &to_pump);
  }
  for (const auto& s : to_pump) s->Pump();
}

void RunHub::Publish(const std::string& run_id, const engine::Sample& sample) {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    auto it = runs_.find(run_id);
    if (it == runs_.end() || !it->second.active) return;
    Entry& e = it->second;
    if (sample.index < e.next_index) return;  // already published
    if (sample.index > e.next_index) {
      // The engine skipped indices (never expected): restart the ring there so it
      // stays contiguous; watchers behind it read the store.
      e.ring.clear();
      e.ring_first = sample.index;
    }
    e.ring.push_back(SampleToProto(sample));
    e.next_index = sample.index + 1;
    const drum::v1::Sample& proto = e.ring.back();
    for (auto s_it = e.live.begin(); s_it != e.live.end();) {
      const std::shared_ptr<WatchSession>& s = *s_it;
      bool drop = false;
      {
        MutexLock s_lock(s->mu_);
        const size_t cap = std::max<size_t>(2, s->options_.buffer_capacity);
        if (s->mode_ != WatchSession::Mode::kLive) {
          drop = true;
        } else if (proto.index() < s->next_) {
          // A restarted run re-producing samples this watcher already has.
        } else if (proto.index() == s->next_ && s->buffer_.size() < cap) {
          s->buffer_.emplace_back();
          *s->buffer_.back().mutable_sample() = proto;
          ++s->next_;
          to_pump.push_back(s);
        } else {
          // Buffer full (a slow client) or out of step: catch up from ring/store.
          s->mode_ = WatchSession::Mode::kFilling;
          drop = true;
          to_pump.push_back(s);
        }
      }
      s_it = drop ? e.live.erase(s_it) : std::next(s_it);
    }
    TrimLocked(&e);
  }
  for (const auto& s : to_pump) s->Pump();
}

void RunHub::SetPersisted(const std::string& run_id, int64_t next_unpersisted) {
  MutexLock lock(mu_);
  auto it = runs_.find(run_id);
  if (it == runs_.end() || !it->second.active) return;
  it->second.persisted = std::max(it->second.persisted, next_unpersisted);
  TrimLocked(&it->second);
}

void RunHub::PublishProgress(const std::string& run_id, const engine::Progress& progress) {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    auto it = runs_.find(run_id);
    if (it == runs_.end() || !it->second.active) return;
    const drum::v1::RunProgress proto = ProgressToProto(progress);
    for (const auto& s : it->second.live) {
      MutexLock s_lock(s->mu_);
      if (s->mode_ != WatchSession::Mode::kLive) continue;
      s->progress_ = proto;
      to_pump.push_back(s);
    }
  }
  for (const auto& s : to_pump) s->Pump();
}

void RunHub::Shutdown() {
  std::vector<std::shared_ptr<WatchSession>> to_pump;
  {
    MutexLock lock(mu_);
    shutdown_ = true;
    for (auto& [run_id, e] : runs_) {
      e.live.clear();
      e.waiters.clear();
    }
    for (auto& [ptr, weak] : sessions_) {
      std::shared_ptr<WatchSession> s = weak.lock();
      if (!s) continue;
      MutexLock s_lock(s->mu_);
      if (s->finish_called_) continue;
      s->error_status_ = grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                      "drumsimd is shutting down; watch again from index " +
                                          std::to_string(s->next_) + " later");
      s->mode_ = WatchSession::Mode::kDone;
      to_pump.push_back(s);
    }
  }
  for (const auto& s : to_pump) s->Pump();
}

}  // namespace drum::server
