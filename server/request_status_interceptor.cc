#include "server/request_status_interceptor.h"

#include <google/protobuf/descriptor.h>

#include <string>

namespace drum::server {

namespace {

// The request type of "/package.Service/Method" if this binary knows it
// (every service linked in registers its descriptors), else "".
std::string RequestTypeOf(const char* method) {
  if (method == nullptr || method[0] != '/') return "";
  const std::string path(method + 1);
  const size_t slash = path.find('/');
  if (slash == std::string::npos) return "";
  const google::protobuf::ServiceDescriptor* service =
      google::protobuf::DescriptorPool::generated_pool()->FindServiceByName(path.substr(0, slash));
  if (service == nullptr) return "";
  const google::protobuf::MethodDescriptor* m = service->FindMethodByName(path.substr(slash + 1));
  return m == nullptr ? "" : m->input_type()->full_name();
}

class RequestStatusInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit RequestStatusInterceptor(grpc::experimental::ServerRpcInfo* info) : info_(info) {}

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(grpc::experimental::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      if (status.error_code() == grpc::StatusCode::UNIMPLEMENTED && status.error_message().empty()) {
        const std::string type = RequestTypeOf(info_->method());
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
};

}  // namespace

grpc::experimental::Interceptor* RequestStatusInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new RequestStatusInterceptor(info);
}

std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> RequestInterceptors() {
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>> out;
  out.push_back(std::make_unique<RequestStatusInterceptorFactory>());
  return out;
}

}  // namespace drum::server
