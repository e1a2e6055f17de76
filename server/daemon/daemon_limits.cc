#include "server/daemon/daemon_limits.h"

#include <cctype>

#include "engine/scene.h"

namespace drum::server {

Status ValidateListen(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return Status::Ok();
  const size_t colon = listen.rfind(':');
  const std::string port = colon == std::string::npos ? "" : listen.substr(colon + 1);
  bool digits = !port.empty() && port.size() <= 10;
  for (char c : port) digits = digits && std::isdigit(static_cast<unsigned char>(c));
  if (!digits || std::stoll(port) > 65535) {
    return Status::InvalidArgument("listen (--listen): \"" + engine::EchoText(listen) +
                                   "\": the port must be a number in [0, 65535] (0 picks a free "
                                   "one); expected HOST:PORT or unix:PATH");
  }
  return Status::Ok();
}

}  // namespace drum::server
