// NearestName: the known name closest to a mistyped one, for "did you mean"
// messages (scene keys, config keys, flags, subcommands). Levenshtein distance,
// case-sensitive; a name counts as near when at most max(2, length / 3) edits
// away, or when one name is a dotted/dashed prefix of the other
// (`drum.omega` -> `drum.omega_rpm`). Header only; no state.
#ifndef DRUM_BASE_NEAREST_NAME_H_
#define DRUM_BASE_NEAREST_NAME_H_

#include <algorithm>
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
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

// The nearest of `known` to `name` by the rule above; "" when none is near.
inline std::string NearestName(std::string_view name, const std::vector<std::string>& known) {
  std::string best;
  size_t best_distance = std::string::npos;
  const size_t limit = std::max<size_t>(2, name.size() / 3);
  for (const std::string& k : known) {
    const bool extends = k.size() > name.size() && k.compare(0, name.size(), name) == 0 &&
                         (k[name.size()] == '_' || k[name.size()] == '-');
    const size_t d = extends ? 1 : EditDistance(name, k);
    if (d <= limit && d < best_distance) {
      best = k;
      best_distance = d;
    }
  }
  return best;
}

// " (did you mean \"X\"?)" for the nearest known name, "" when none is near.
inline std::string DidYouMean(std::string_view name, const std::vector<std::string>& known) {
  const std::string near = NearestName(name, known);
  return near.empty() ? "" : " (did you mean \"" + near + "\"?)";
}

}  // namespace drum

#endif  // DRUM_BASE_NEAREST_NAME_H_
