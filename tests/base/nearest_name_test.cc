// base/nearest_name.h: Levenshtein distances by hand, the nearness rule, and
// the prefix rule (drum.omega -> drum.omega_rpm).
#include "base/nearest_name.h"

#include <gtest/gtest.h>

namespace drum {
namespace {

TEST(NearestNameTest, EditDistanceMatchesHandCountedCases) {
  EXPECT_EQ(EditDistance("", ""), 0u);
  EXPECT_EQ(EditDistance("abc", ""), 3u);
  EXPECT_EQ(EditDistance("kitten", "sitting"), 3u);
  EXPECT_EQ(EditDistance("wrokers", "workers"), 2u);  // two substitutions
  EXPECT_EQ(EditDistance("flaw", "lawn"), 2u);
}

TEST(NearestNameTest, PicksTheNearestAndRefusesFarNames) {
  const std::vector<std::string> keys = {"workers", "listen", "queue-limit", "store"};
  EXPECT_EQ(NearestName("wrokers", keys), "workers");
  EXPECT_EQ(NearestName("queue_limit", keys), "queue-limit");
  EXPECT_EQ(NearestName("banana", keys), "");
  EXPECT_EQ(DidYouMean("lisen", keys), " (did you mean \"listen\"?)");
  EXPECT_EQ(DidYouMean("zzzzzzzz", keys), "");
}

TEST(NearestNameTest, APrefixBeforeAnUnderscoreOrDashIsNear) {
  EXPECT_EQ(NearestName("drum.omega", {"drum.omega_rpm", "drum.diameter"}), "drum.omega_rpm");
  EXPECT_EQ(NearestName("max", {"max-samples", "workers"}), "max-samples");
}

}  // namespace
}  // namespace drum
