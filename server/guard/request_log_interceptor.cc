#include "server/guard/request_log_interceptor.h"

#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <random>
#include <string_view>

#include "server/metrics/metrics.h"

namespace drum::server {

namespace {

// "/drum.v1.DrumService/CreateRun" -> "CreateRun".
std::string_view ShortMethod(const char* method) {
  if (method == nullptr) return "?";
  std::string_view m(method);
  const size_t slash = m.rfind('/');
  return slash == std::string_view::npos ? m : m.substr(slash + 1);
}

bool ChangesState(std::string_view method) {
  return method.starts_with("Create") || method.starts_with("Cancel");
}

class RequestLogInterceptor final : public grpc::experimental::Interceptor {
 public:
  RequestLogInterceptor(grpc::experimental::ServerRpcInfo* info,
                        RequestLogInterceptorFactory* factory)
      : info_(info),
        factory_(factory),
        start_(std::chrono::steady_clock::now()),
        streaming_(info->type() == grpc::experimental::ServerRpcInfo::Type::SERVER_STREAMING ||
                   info->type() == grpc::experimental::ServerRpcInfo::Type::BIDI_STREAMING) {
    if (streaming_) DaemonMetrics::Get().StreamOpened(ShortMethod(info_->method()));
  }
  // A stream whose status was never sent (the server shut down) closes here.
  ~RequestLogInterceptor() override {
    if (streaming_ && !closed_) DaemonMetrics::Get().StreamClosed(ShortMethod(info_->method()));
  }

  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    using grpc::experimental::InterceptionHookPoints;
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::POST_RECV_INITIAL_METADATA)) {
      auto* md = methods->GetRecvInitialMetadata();
      if (md != nullptr) {
        auto it = md->find(kRequestIdKey);
        if (it != md->end())
          id_ = SanitizedRequestId(std::string(it->second.data(), it->second.size()));
        if (id_.empty()) {
          id_ = factory_->NextId();
          if (it != md->end()) md->erase(it);  // an unusable client id is replaced
        }
        if (md->find(kRequestIdKey) == md->end()) md->emplace(kRequestIdKey, id_);
      }
    }
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      auto* md = methods->GetSendInitialMetadata();
      if (md != nullptr && !id_.empty()) md->emplace(kRequestIdKey, id_);
    }
    if (methods->QueryInterceptionHookPoint(InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      Log(status);
      const std::string_view method = ShortMethod(info_->method());
      DaemonMetrics::Get().RpcFinished(
          method, StatusCodeName(status.error_code()),
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count());
      if (streaming_ && !closed_) DaemonMetrics::Get().StreamClosed(method);
      closed_ = true;
    }
    methods->Proceed();
  }

 private:
  void Log(const grpc::Status& status) const {
    const std::string_view method = ShortMethod(info_->method());
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
            .count();
    const grpc::StatusCode code = status.error_code();
    spdlog::level::level_enum level = spdlog::level::debug;
    if (code == grpc::StatusCode::INTERNAL || code == grpc::StatusCode::UNKNOWN ||
        code == grpc::StatusCode::DATA_LOSS) {
      level = spdlog::level::warn;
    } else if (ChangesState(method) || code != grpc::StatusCode::OK) {
      level = spdlog::level::info;  // what changed, and who was refused
    }
    if (!spdlog::should_log(level)) return;
    const grpc::ServerContextBase* context = info_->server_context();
    const std::string peer = context != nullptr ? context->peer() : "?";
    spdlog::log(level, "rpc {} req={} peer={} -> {}{}{} ({:.1f} ms)", method,
                id_.empty() ? "-" : id_, peer, StatusCodeName(code), status.ok() ? "" : ": ",
                status.error_message().substr(0, 200), ms);
  }

  static const char* StatusCodeName(grpc::StatusCode c) {
    static const char* const kNames[] = {"OK",
                                         "CANCELLED",
                                         "UNKNOWN",
                                         "INVALID_ARGUMENT",
                                         "DEADLINE_EXCEEDED",
                                         "NOT_FOUND",
                                         "ALREADY_EXISTS",
                                         "PERMISSION_DENIED",
                                         "RESOURCE_EXHAUSTED",
                                         "FAILED_PRECONDITION",
                                         "ABORTED",
                                         "OUT_OF_RANGE",
                                         "UNIMPLEMENTED",
                                         "INTERNAL",
                                         "UNAVAILABLE",
                                         "DATA_LOSS",
                                         "UNAUTHENTICATED"};
    const int k = static_cast<int>(c);
    return k >= 0 && k < 17 ? kNames[k] : "?";
  }

  grpc::experimental::ServerRpcInfo* const info_;
  RequestLogInterceptorFactory* const factory_;  // outlives the server
  const std::chrono::steady_clock::time_point start_;
  const bool streaming_;  // counted in drumsim_open_streams while open
  bool closed_ = false;
  std::string id_;  // the call's request id; owns the bytes the metadata refers to
};

}  // namespace

RequestLogInterceptorFactory::RequestLogInterceptorFactory()
    : prefix_(static_cast<uint32_t>(std::random_device{}())) {}

std::string RequestLogInterceptorFactory::NextId() {
  const uint32_t n = counter_.fetch_add(1, std::memory_order_relaxed);
  char buf[32];
  std::snprintf(buf, sizeof buf, "d-%06x%06x", prefix_ & 0xffffffu, n & 0xffffffu);
  return buf;
}

grpc::experimental::Interceptor* RequestLogInterceptorFactory::CreateServerInterceptor(
    grpc::experimental::ServerRpcInfo* info) {
  return new RequestLogInterceptor(info, this);
}

std::string RequestIdOf(const grpc::ServerContextBase& context) {
  auto it = context.client_metadata().find(kRequestIdKey);
  if (it == context.client_metadata().end()) return "";
  return std::string(it->second.data(), it->second.size());
}

std::string SanitizedRequestId(const std::string& raw) {
  if (raw.empty() || raw.size() > 64) return "";
  for (const char c : raw) {
    if (c <= ' ' || c > '~') return "";
  }
  return raw;
}

}  // namespace drum::server
