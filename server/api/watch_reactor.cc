#include "server/api/watch_reactor.h"

#include <utility>

namespace drum::server {

// The session's transport calls, bound to the reactor. The session may outlive
// the reactor (a catch-up thread can hold it), but it never calls DoWrite or
// DoFinish after DoFinish, and OnDone (which deletes the reactor) comes only
// after Finish.
class WatchReactor::Session final : public WatchSession {
 public:
  Session(WatchReactor* reactor, RunHub* hub, Options options)
      : WatchSession(hub, std::move(options)), reactor_(reactor) {}

 protected:
  void DoWrite(const drum::v1::WatchRunResponse& message) override {
    reactor_->StartWrite(&message);
  }
  void DoFinish(const grpc::Status& status) override { reactor_->Finish(status); }

 private:
  WatchReactor* const reactor_;
};

WatchReactor* WatchReactor::Create(RunHub* hub, WatchSession::Options options,
                                   StreamQuota::Ticket ticket) {
  auto* reactor = new WatchReactor();
  reactor->ticket_ = std::move(ticket);
  reactor->session_ = std::make_shared<Session>(reactor, hub, std::move(options));
  reactor->session_->Start();
  return reactor;
}

void WatchReactor::OnWriteDone(bool ok) { session_->OnWriteDone(ok); }

void WatchReactor::OnCancel() { session_->OnCancelled(); }

void WatchReactor::OnDone() {
  session_->OnDone();
  delete this;
}

}  // namespace drum::server
