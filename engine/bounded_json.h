// Bounded JSON input and echo: parsing untrusted JSON text with a nesting-depth
// limit, and quoting untrusted values in error messages with a size limit.
//
// Why: nlohmann's dump() recurses once per nesting level, so a 200 KB request of
// 100,000 nested arrays overflowed the stack when a message echoed it; and a
// message that echoes a multi-megabyte value is itself a hazard. Every place that
// parses scene JSON from a user (engine SceneFromJsonText, the service's
// scene_json, the CLI's --scene and --set) goes through ParseJsonBounded, and
// every value a scene message quotes goes through EchoJson.
//
// All functions are pure and thread-safe. Costs: CheckJsonDepth is one O(n)
// pass without allocation; EchoJson touches at most ~max_bytes of the value.
#ifndef DRUM_ENGINE_BOUNDED_JSON_H_
#define DRUM_ENGINE_BOUNDED_JSON_H_

#include <cstddef>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "base/status.h"

namespace drum::engine {

// Default nesting limit of user JSON (arrays and objects). A scene needs 4
// ({"particles":{"explicit":[{"position":[...]}]}}); 64 leaves room for any
// future structure and is far below what recursion on a worker stack tolerates.
inline constexpr int kDefaultMaxJsonDepth = 64;

// Values quoted in error messages are cut to at most this many bytes (+ "...").
inline constexpr size_t kMaxEchoBytes = 200;

// INVALID_ARGUMENT "<what>: JSON nesting depth exceeds the limit <max_depth> ..."
// when arrays/objects in `text` nest deeper than max_depth (brackets inside
// strings do not count). Does not check that the text is valid JSON otherwise.
Status CheckJsonDepth(std::string_view text, int max_depth, const std::string& what);

// CheckJsonDepth, then nlohmann::json::parse without exceptions.
// INVALID_ARGUMENT "<what>: not valid JSON" for a syntax error.
StatusOr<nlohmann::json> ParseJsonBounded(std::string_view text, int max_depth,
                                          const std::string& what);

// The nesting depth of an already built value (scalars 0, [] 1, [[1]] 2),
// counted iteratively; stops at max_depth + 1.
int JsonDepth(const nlohmann::json& value, int max_depth);

// `value` serialised compactly, cut to at most max_bytes (then "..." is
// appended, never splitting a UTF-8 sequence). Never recurses deeper than
// max_bytes levels, whatever the value's depth; invalid UTF-8 is replaced.
std::string EchoJson(const nlohmann::json& value, size_t max_bytes = kMaxEchoBytes);

// `text` cut the same way (for raw strings such as file names or flag values).
std::string EchoText(std::string_view text, size_t max_bytes = kMaxEchoBytes);

}  // namespace drum::engine

#endif  // DRUM_ENGINE_BOUNDED_JSON_H_
