#include "server/records/run_name.h"

#include "engine/bounded_json.h"

namespace drum::server {

Status CheckRunName(const std::string& field, const std::string& name) {
  const std::string allowed = "allowed: at most " + std::to_string(kMaxRunNameBytes) +
                              " bytes of UTF-8 without control characters";
  if (name.size() > kMaxRunNameBytes) {
    return Status::InvalidArgument(field + ": " + std::to_string(name.size()) +
                                   " bytes is too long; " + allowed);
  }
  for (unsigned char c : name) {
    if (c < 0x20 || c == 0x7f) {
      return Status::InvalidArgument(field + ": value \"" + engine::EchoText(name) +
                                     "\" has a control character; " + allowed);
    }
  }
  return Status::Ok();
}

}  // namespace drum::server
