// WatchReactor: one WatchRun stream, a grpc::ServerWriteReactor driving a
// WatchSession (server/exec/run_hub.h) with at most one write in flight. Its reactions
// only move state and start the next write; store reads happen on the hub's
// catch-up threads.
#ifndef DRUM_SERVER_API_WATCH_REACTOR_H_
#define DRUM_SERVER_API_WATCH_REACTOR_H_

#include <grpcpp/grpcpp.h>

#include <memory>

#include "drum/v1/drum_service.pb.h"
#include "server/exec/run_hub.h"
#include "server/guard/stream_quota.h"

namespace drum::server {

class WatchReactor final : public grpc::ServerWriteReactor<drum::v1::WatchRunResponse> {
 public:
  // Creates the reactor and starts streaming. gRPC owns the result: it is deleted
  // in OnDone. Return it from the WatchRun handler.
  // `ticket`: the caller's StreamQuota slot, held until the stream ends.
  static WatchReactor* Create(RunHub* hub, WatchSession::Options options,
                              StreamQuota::Ticket ticket = {});

  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

 private:
  class Session;
  WatchReactor() = default;

  std::shared_ptr<Session> session_;
  StreamQuota::Ticket ticket_;
};

}  // namespace drum::server

#endif  // DRUM_SERVER_API_WATCH_REACTOR_H_
