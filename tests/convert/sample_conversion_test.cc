// engine::Sample <-> drum.v1.Sample by field name (convert/sample_conversion.h):
// the proto has exactly the table's fields, every field survives the round
// trip bit for bit, and an absent (NaN) observable stays absent: unset in the
// proto (`optional`), NaN again after the round trip, never 0.
#include "convert/sample_conversion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "engine/sample.h"

namespace drum {
namespace {

engine::Sample Full() {
  engine::Sample s;
  double v = 0.1;
  for (const engine::SampleField& f : engine::kSampleFields) {
    if (f.is_integer()) {
      s.*f.int_member = static_cast<int64_t>(v * 1000);
    } else {
      s.*f.double_member = v / 3;
    }
    v += 0.1;
  }
  return s;
}

TEST(SampleConversionTest, ProtoHasExactlyTheTablesFields) {
  Status st = CheckSampleProtoMatchesFieldTable();
  EXPECT_TRUE(st.ok()) << st.ToString();
}

TEST(SampleConversionTest, RoundTripKeepsEveryField) {
  const engine::Sample s = Full();
  const drum::v1::Sample m = SampleToProto(s);
  EXPECT_EQ(m.index(), s.index);
  EXPECT_EQ(m.step(), s.step);
  EXPECT_EQ(m.kinetic_rigid(), s.kinetic_rigid);
  EXPECT_TRUE(m.has_elastic_energy());
  EXPECT_EQ(m.elastic_energy(), s.elastic_energy);
  EXPECT_EQ(m.wall_contacts_per_particle(), s.wall_contacts_per_particle);
  EXPECT_TRUE(engine::SameSample(SampleFromProto(m), s));
}

TEST(SampleConversionTest, AbsentStaysAbsent) {
  engine::Sample s = Full();
  s.elastic_energy = engine::kAbsent;
  s.contacts_per_particle = engine::kAbsent;
  s.wall_contacts_per_particle = engine::kAbsent;
  const drum::v1::Sample m = SampleToProto(s);
  EXPECT_FALSE(m.has_elastic_energy());
  EXPECT_FALSE(m.has_contacts_per_particle());
  EXPECT_FALSE(m.has_wall_contacts_per_particle());
  const engine::Sample back = SampleFromProto(m);
  EXPECT_TRUE(std::isnan(back.elastic_energy));
  EXPECT_TRUE(std::isnan(back.contacts_per_particle));
  EXPECT_TRUE(std::isnan(back.wall_contacts_per_particle));
  EXPECT_TRUE(engine::SameSample(back, s));
  // A present zero is not absent.
  s.elastic_energy = 0;
  EXPECT_TRUE(SampleToProto(s).has_elastic_energy());
  EXPECT_EQ(SampleFromProto(SampleToProto(s)).elastic_energy, 0.0);
  // A message without the optional fields (an old peer) reads them as absent.
  EXPECT_TRUE(std::isnan(SampleFromProto(drum::v1::Sample()).elastic_energy));
}

}  // namespace
}  // namespace drum
