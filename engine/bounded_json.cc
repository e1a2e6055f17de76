#include "engine/bounded_json.h"

#include <utility>
#include <vector>

namespace drum::engine {

namespace {

// Appends `v` to *out until out->size() exceeds `limit`. Each nesting level
// appends at least one byte before recursing, so the recursion depth is at
// most limit + 1.
void AppendBounded(const nlohmann::json& v, size_t limit, std::string* out) {
  if (out->size() > limit) return;
  if (v.is_array()) {
    out->push_back('[');
    bool first = true;
    for (const auto& e : v) {
      if (out->size() > limit) return;
      if (!first) out->push_back(',');
      first = false;
      AppendBounded(e, limit, out);
    }
    out->push_back(']');
  } else if (v.is_object()) {
    out->push_back('{');
    bool first = true;
    for (auto it = v.begin(); it != v.end(); ++it) {
      if (out->size() > limit) return;
      if (!first) out->push_back(',');
      first = false;
      *out += EchoText(
          nlohmann::json(it.key()).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace),
          limit);
      out->push_back(':');
      AppendBounded(it.value(), limit, out);
    }
    out->push_back('}');
  } else if (v.is_string()) {
    const std::string& s = v.get_ref<const std::string&>();
    // Quote only a prefix of a huge string (the cut is finished by EchoText).
    const nlohmann::json prefix = s.size() > limit + 4 ? nlohmann::json(s.substr(0, limit + 4)) : v;
    *out += prefix.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    *out += v.dump();  // a scalar: short
  }
}

}  // namespace

Status CheckJsonDepth(std::string_view text, int max_depth, const std::string& what) {
  int depth = 0;
  bool in_string = false, escaped = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (escaped)
        escaped = false;
      else if (c == '\\')
        escaped = true;
      else if (c == '"')
        in_string = false;
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > max_depth) {
        return Status::InvalidArgument(what + ": JSON nesting depth exceeds the limit " +
                                       std::to_string(max_depth) + " (at byte " +
                                       std::to_string(i) + "); allowed at most " +
                                       std::to_string(max_depth) + " nested arrays/objects");
      }
    } else if (c == ']' || c == '}') {
      if (depth > 0) --depth;
    }
  }
  return Status::Ok();
}

StatusOr<nlohmann::json> ParseJsonBounded(std::string_view text, int max_depth,
                                          const std::string& what) {
  DRUM_RETURN_IF_ERROR(CheckJsonDepth(text, max_depth, what));
  nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr,
                                           /*allow_exceptions=*/false);
  if (j.is_discarded()) return Status::InvalidArgument(what + ": not valid JSON");
  return j;
}

int JsonDepth(const nlohmann::json& value, int max_depth) {
  // Iterative walk: (node, depth) pairs.
  int deepest = 0;
  std::vector<std::pair<const nlohmann::json*, int>> stack = {{&value, 0}};
  while (!stack.empty()) {
    auto [node, depth] = stack.back();
    stack.pop_back();
    if (!node->is_structured()) continue;
    const int inner = depth + 1;
    if (inner > deepest) deepest = inner;
    if (deepest > max_depth) return deepest;
    for (const auto& child : *node) stack.push_back({&child, inner});
  }
  return deepest;
}

std::string EchoText(std::string_view text, size_t max_bytes) {
  if (text.size() <= max_bytes) return std::string(text);
  size_t cut = max_bytes;
  // Do not split a UTF-8 sequence: back off over continuation bytes.
  while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;
  return std::string(text.substr(0, cut)) + "...";
}

std::string EchoJson(const nlohmann::json& value, size_t max_bytes) {
  std::string out;
  AppendBounded(value, max_bytes, &out);
  return EchoText(out, max_bytes);
}

}  // namespace drum::engine
