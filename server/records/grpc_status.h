// The one mapping from drumsim's Status to the gRPC status a client sees.
#ifndef DRUM_SERVER_RECORDS_GRPC_STATUS_H_
#define DRUM_SERVER_RECORDS_GRPC_STATUS_H_

#include <grpcpp/support/status.h>

#include "base/status.h"

namespace drum::server {

// Maps `status` to a grpc::Status with the same message. The table
// (docs/service.md, "Errors") uses the codes gRPC never generates itself for the
// application verdicts:
//   kOk -> OK, kInvalidArgument -> INVALID_ARGUMENT, kNotFound -> NOT_FOUND,
//   kFailedPrecondition -> FAILED_PRECONDITION, kAlreadyExists -> ALREADY_EXISTS,
//   kResourceExhausted -> RESOURCE_EXHAUSTED, kCancelled -> CANCELLED,
//   kDiverged -> ABORTED (a run outcome; it reaches clients only as the status
//   ending the WatchRun stream of a FAILED run), kUnavailable -> UNAVAILABLE,
//   kDataLoss -> DATA_LOSS, kInternal -> INTERNAL.
grpc::Status ToGrpcStatus(const Status& status);

}  // namespace drum::server

#endif  // DRUM_SERVER_RECORDS_GRPC_STATUS_H_
