#include "server/records/grpc_status.h"

#include <gtest/gtest.h>

namespace drum::server {
namespace {

TEST(GrpcStatusTest, MapsEveryCodeAndKeepsTheMessage) {
  const struct {
    Status in;
    grpc::StatusCode out;
  } cases[] = {
      {Status::InvalidArgument("drum.omega_rpm: bad"), grpc::StatusCode::INVALID_ARGUMENT},
      {Status::NotFound("run-x"), grpc::StatusCode::NOT_FOUND},
      {Status::FailedPrecondition("done"), grpc::StatusCode::FAILED_PRECONDITION},
      {Status::AlreadyExists("dup"), grpc::StatusCode::ALREADY_EXISTS},
      {Status::ResourceExhausted("full"), grpc::StatusCode::RESOURCE_EXHAUSTED},
      {Status::Cancelled("stop"), grpc::StatusCode::CANCELLED},
      {Status::Diverged("nan"), grpc::StatusCode::ABORTED},
      {Status::Unavailable("busy"), grpc::StatusCode::UNAVAILABLE},
      {Status::DataLoss("corrupt"), grpc::StatusCode::DATA_LOSS},
      {Status::Internal("bug"), grpc::StatusCode::INTERNAL},
      {Status::Unauthenticated("no token"), grpc::StatusCode::UNAUTHENTICATED},
      {Status::PermissionDenied("not yours"), grpc::StatusCode::PERMISSION_DENIED},
  };
  for (const auto& c : cases) {
    grpc::Status g = ToGrpcStatus(c.in);
    EXPECT_EQ(g.error_code(), c.out) << c.in.ToString();
    EXPECT_EQ(g.error_message(), c.in.message());
  }
  EXPECT_TRUE(ToGrpcStatus(Status::Ok()).ok());
}

}  // namespace
}  // namespace drum::server
