// "Did you mean": the known name nearest to a mistyped one, for the messages
// about unknown scene keys (engine/scene_keys.cc), flags and subcommands
// (client/cli_errors.cc) and drumsimd's config keys and flags (server/daemon/daemon_config.cc).
// Header-only, pure, thread-safe.
//
// Nearness is the Levenshtein edit distance (insertions, deletions and
// substitutions of single bytes). A name counts as near when the distance is at
// most max(2, |typed| / 3), or when the candidate starts with what was typed
// (at least 3 bytes: an abbreviation, "drum.omega" -> "drum.omega_rpm"); among
// the near names the smallest distance wins, then the first in the list.
#ifndef DRUM_BASE_NEAREST_NAME_H_
#define DRUM_BASE_NEAREST_NAME_H_

#include <algorithm>
#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace drum {

inline size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t above = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = above;
    }
  }
  return row[b.size()];
}

// The candidate nearest to `typed` (see the header comment), or "" if none is near.
inline std::string NearestName(std::string_view typed, const std::vector<std::string>& candidates) {
  const size_t limit = std::max<size_t>(2, typed.size() / 3);
  std::string best;
  size_t best_distance = static_cast<size_t>(-1);
  for (const std::string& c : candidates) {
    if (c == typed) continue;
    const size_t d = EditDistance(typed, c);
    const bool prefix =
        typed.size() >= 3 && c.size() > typed.size() && c.compare(0, typed.size(), typed) == 0;
    if ((d <= limit || prefix) && d < best_distance) {
      best = c;
      best_distance = d;
    }
  }
  return best;
}

// " (did you mean \"X\"?)" for the nearest candidate, "" when none is near.
inline std::string DidYouMean(std::string_view typed, const std::vector<std::string>& candidates) {
  const std::string near = NearestName(typed, candidates);
  return near.empty() ? "" : " (did you mean \"" + near + "\"?)";
}

}  // namespace drum

#endif  // DRUM_BASE_NEAREST_NAME_H_
