#include "server/guard/request_status_interceptor.h"

#include <google/protobuf/descriptor.h>

#include <algorithm>
#include <string>
#include <utility>

#include "server/guard/request_log_interceptor.h"

namespace drum::server {

namespace {

// The request type of "/package.Service/Method" for a service in `services`,
// else "".
std::string RequestTypeOf(const char* method, const std::vector<std::string>& services) {
  if (method == nullptr || method[0] != '/') return "";
  const std::string path(method + 1);
  const size_t slash = path.find('/');
  if (slash == std::string::npos) return "";
  if (std::find(services.begin(), services.end(), path.substr(0, slash)) == services.end())
    return "";
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(path.substr(0, slash));
  if (service == nullptr) return "";
  const google::protobuf::MethodDescriptor* m = service->FindMethodByName(path.substr(slash + 1));
  return m == nullptr ? "" : m->input_type()->full_name();
}

class RequestStatusInterceptor final : public grpc::experimental::Interceptor {
 public:
  RequestStatusInterceptor(grpc::experimental::ServerRpcInfo* info,
                           const std::vector<std::string>* services)
      : info_(info), services_(services) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::UNIMPLEMENTED &&
          status.error_message().empty()) {
        const std::string type = RequestTypeOf(info_->method(), *services_);
        if (!type.empty()) {
          methods->ModifySendStatus(grpc::Status(
              grpc::StatusCode::INVALID_ARGUMENT,
              std::string(info_->method()) + ": the request is not a valid " + type +
                  " (malformed protobuf bytes, or a string field that is not valid UTF-8)"));
        }
      }
    }
    methods->Proceed();
  }

 private:
  grpc::experimental::ServerRpcInfo* const info_;
  const std::vector<std::string>* const
      services_;  // owned by the factory, which outlives the server
};

}  // namespace

grpc::experimental::Interceptor* RequestStatusInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new RequestStatusInterceptor(info, &services_);
}

std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
RequestInterceptors(std::vector<std::string> services) {
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> out;
  // The request log (server/guard/request_log_interceptor.h): its
  // POST_RECV_INITIAL_METADATA hook sets the request id before the handler runs.
  out.push_back(std::make_unique<RequestLogInterceptorFactory>());
  out.push_back(std::make_unique<RequestStatusInterceptorFactory>(std::move(services)));
  return out;
}

}  // namespace drum::server
