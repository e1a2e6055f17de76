// The contact observables of a sample against closed forms:
//  - two grains pressed together with overlap delta, at rest: elastic energy
//    1/2 k_n delta^2, one pair contact (contacts_per_particle = 2 * 1 / 2 = 1);
//  - a grain resting on the cylinder under gravity: wall overlap m g / k_w, so
//    elastic energy (m g)^2 / (2 k_w), wall_contacts_per_particle = 1;
//  - two grains stacked on the cylinder: pair overlap m g / k_p, wall overlap
//    2 m g / k_w, elastic energy (m g)^2 / (2 k_p) + (2 m g)^2 / (2 k_w),
//    contacts_per_particle = 1, wall_contacts_per_particle = 1/2.
// And the field table itself: every Sample member appears once.
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>

#include "engine/contact_params.h"
#include "engine/run_scene.h"
#include "engine/sample.h"
#include "engine/simulation.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

using testing::EmptyLab;

TEST(SampleFieldsTest, TableCoversEveryMemberOnce) {
  std::set<std::string> names;
  size_t bytes = 0;
  for (const SampleField& f : kSampleFields) {
    EXPECT_TRUE(names.insert(std::string(f.name)).second) << f.name;
    EXPECT_NE(f.is_integer(), f.double_member != nullptr) << f.name;
    EXPECT_EQ(f.csv_digits == 0, f.is_integer()) << f.name;
    EXPECT_FALSE(f.unit.empty()) << f.name;
    bytes += f.is_integer() ? sizeof(int64_t) : sizeof(double);
  }
  EXPECT_EQ(bytes, sizeof(Sample));  // a member missing from the table fails here
  EXPECT_EQ(kSampleFields[0].kind, SampleKind::kKey);
}

TEST(SampleFieldsTest, SameSampleComparesEveryFieldAndAbsentEqualsAbsent) {
  Sample a, b;
  EXPECT_TRUE(SameSample(a, b));  // the new fields are absent (NaN) in both
  for (const SampleField& f : kSampleFields) {
    Sample c = a;
    if (f.is_integer()) {
      c.*f.int_member += 1;
    } else {
      c.*f.double_member = 1.5;
    }
    EXPECT_FALSE(SameSample(a, c)) << f.name;
  }
}

TEST(ContactObservablesTest, PressedPairAtRestStoresHalfKnDeltaSquared) {
  const Scene s = EmptyLab();
  const double d = s.particle_diameter, delta0 = 0.01 * d;
  Simulation sim(s);
  sim.SetState({{{0, 0.5 * (d - delta0), 0}, {}, {}}, {{0, -0.5 * (d - delta0), 0}, {}, {}}});
  EXPECT_EQ(sim.ComputeContactObservables().pair_contacts, 0);  // no contact list before a step
  ASSERT_TRUE(sim.Step().ok());
  const std::vector<ParticleState> st = sim.State();
  const double delta = d - Norm(st[0].position - st[1].position);
  EXPECT_NEAR(delta, delta0, 0.01 * delta0);  // one step barely moves them
  const double k_n = DeriveContactParams(s).pair.k_n;
  const ContactObservables c = sim.ComputeContactObservables();
  EXPECT_EQ(c.pair_contacts, 1);
  EXPECT_EQ(c.wall_contacts, 0);
  EXPECT_NEAR(c.elastic_energy, 0.5 * k_n * delta * delta, 1e-12 * k_n * delta * delta);
}

// A still drum with gravity; grains stacked on the cylinder's lowest line at
// their equilibrium overlaps, so they stay at rest.
Scene StackScene(int grains) {
  Scene s = EmptyLab();
  s.gravity = {0, 0, -9.81};
  s.duration = 0.01;
  s.sample_interval = 0.002;
  const ContactParams p = DeriveContactParams(s);
  const double w = s.ParticleMass() * 9.81, r = s.ParticleRadius(), R = 0.5 * s.drum_diameter;
  double z = -(R - r + grains * w / p.wall.k_n);
  for (int i = 0; i < grains; ++i) {
    ExplicitParticle e;
    e.position = {0, 0, z};
    s.explicit_particles.push_back(e);
    z += 2 * r - (grains - 1 - i) * w / p.pair.k_n;  // the grains above weigh on this contact
  }
  return s;
}

TEST(ContactObservablesTest, GrainRestingOnTheCylinder) {
  const Scene s = StackScene(1);
  const double w = s.ParticleMass() * 9.81, k_w = DeriveContactParams(s).wall.k_n;
  RunOutcome out = RunScene(s, RunOptions(), RunCallbacks());
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.samples.size(), 5u);
  for (const Sample& x : out.samples) {
    EXPECT_EQ(x.wall_contacts_per_particle, 1.0) << x.index;
    EXPECT_EQ(x.contacts_per_particle, 0.0) << x.index;
    EXPECT_NEAR(x.elastic_energy, w * w / (2 * k_w), 1e-6 * w * w / (2 * k_w)) << x.index;
  }
}

TEST(ContactObservablesTest, TwoGrainsStackedOnTheCylinder) {
  const Scene s = StackScene(2);
  const ContactParams p = DeriveContactParams(s);
  const double w = s.ParticleMass() * 9.81;
  const double expected = w * w / (2 * p.pair.k_n) + 4 * w * w / (2 * p.wall.k_n);
  RunOutcome out = RunScene(s, RunOptions(), RunCallbacks());
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_FALSE(out.samples.empty());
  for (const Sample& x : out.samples) {
    EXPECT_EQ(x.contacts_per_particle, 1.0) << x.index;
    EXPECT_EQ(x.wall_contacts_per_particle, 0.5) << x.index;
    EXPECT_NEAR(x.elastic_energy, expected, 1e-6 * expected) << x.index;
  }
}

}  // namespace
}  // namespace drum::engine
