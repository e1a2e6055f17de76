// numerics.precision = "mixed": the particle-pair law in float with the state
// and the springs in double. Its errors against the double kernel, contact by
// contact: restitution and duration by contact phase against the closed form
// and against double, friction (gross slip and sticking), the springs keeping
// double digits, and a rotating bed's energies against double. (A bed at rest
// without energy creep: bed_test.cc, BedAtRestTest/Mixed; bit-identity across
// thread counts: threads_test.cc.
// The accuracy rows on drums: `drumsim bench accuracy --precision`.)
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>

#include "engine/contact_law.h"
#include "engine/contact_params.h"
#include "engine/contact_probe.h"
#include "engine/run_scene.h"
#include "tests/engine/test_scenes.h"

namespace drum::engine {
namespace {

Scene WithPrecision(Scene s, Precision p) {
  s.precision = p;
  return s;
}

// Restitution of the head-on pair at t_c/50 by contact phase: the mixed kernel
// within 2e-5 of double at every phase (float's 6e-8 relative rounding on
// overlap and relative velocity, accumulated over the ~50 steps of a contact;
// the measured difference: docs/validation.md section 5), so within the
// closed-form tolerance of contact_test.cc;
// the duration the same to a step.
TEST(MixedPrecisionTest, PairRestitutionAndDurationByPhaseMatchDouble) {
  const Scene dbl = testing::EmptyLab();
  const Scene mix = WithPrecision(dbl, Precision::kMixed);
  const ContactParams p = DeriveContactParams(dbl);
  const testing::ClosedForm exact =
      testing::SpringDashpot(p.pair.k_n, p.pair.eta_n, 0.5 * dbl.ParticleMass(), false);
  double worst = 0;
  for (double speed : {0.01, 0.1, 0.5, 2.0}) {
    for (int k = 0; k < 8; ++k) {
      const double phase = (k + 0.5) / 8;
      const PairImpact a = MeasureHeadOnPairImpact(dbl, speed, phase);
      const PairImpact b = MeasureHeadOnPairImpact(mix, speed, phase);
      ASSERT_TRUE(a.completed && b.completed) << speed << " " << phase;
      EXPECT_NEAR(b.restitution, a.restitution, 2e-5) << "speed " << speed << " phase " << phase;
      EXPECT_NEAR(b.restitution, exact.restitution, 1e-2) << "speed " << speed;
      EXPECT_NEAR(b.duration, a.duration, 1.01 * dbl.dt) << "speed " << speed;
      worst = std::max(worst, std::fabs(b.restitution - a.restitution));
    }
  }
  // The float kernel really ran: some phase differs from double in its bits.
  EXPECT_GT(worst, 0.0);
}

// Oblique pair impacts with sliding friction (mu = 0.4), gross slip and
// sticking: every output velocity and spin within 1e-4 of double (relative to
// the impact speed); the closed forms of friction_test.cc then hold for mixed too.
TEST(MixedPrecisionTest, ObliquePairImpactsMatchDouble) {
  for (double u_over_v : {0.2, 1.0, 5.0}) {
    ParticleState out[2][2];
    for (int m = 0; m < 2; ++m) {
      Scene s = WithPrecision(testing::EmptyLab(), m == 0 ? Precision::kDouble : Precision::kMixed);
      s.sliding_friction_particle = 0.4;
      s.collision_time = 1e-5;
      s.dt = s.collision_time / 50;
      const double v_n = 0.05, u_t = u_over_v * v_n;
      const double d = s.particle_diameter, gap = 2 * v_n * s.dt * 3.3;
      Simulation sim(s);
      sim.SetState({{{0, 0.5 * (d + gap), 0}, {0.5 * u_t, -v_n, 0}, {}},
                    {{0, -0.5 * (d + gap), 0}, {-0.5 * u_t, v_n, 0}, {}}});
      for (int step = 0; step < 400; ++step) ASSERT_TRUE(sim.Step().ok());
      const auto st = sim.State();
      out[m][0] = st[0];
      out[m][1] = st[1];
    }
    const double v = 0.05, r = testing::EmptyLab().ParticleRadius();
    for (int i = 0; i < 2; ++i) {
      const ParticleState &a = out[0][i], &b = out[1][i];
      EXPECT_NEAR(b.velocity.x, a.velocity.x, 1e-4 * v) << u_over_v;
      EXPECT_NEAR(b.velocity.y, a.velocity.y, 1e-4 * v) << u_over_v;
      EXPECT_NEAR(b.angular_velocity.z * r, a.angular_velocity.z * r, 1e-4 * v) << u_over_v;
    }
    // The contact did act: the spheres turned round.
    EXPECT_GT(out[1][0].velocity.y, 0);
  }
}

// A sticking contact whose spring is large against its per-step growth: xi
// starts at 10 um, v_t = 1e-7 m/s adds 1e-12 m per step, about one float ulp
// of the spring. With increments added in double the spring ends within 1e-16 m
// of the exact 10 um + 1 nm after 1000 steps; a float-stored spring would move
// in whole ulps and could miss by up to ~4e-10 m (half an ulp per step, estimated).
TEST(MixedPrecisionTest, SpringIncrementsKeepTheSpringInDouble) {
  ContactCoefficients c;
  c.k_n = 26.17;
  c.eta_n = 9.3e-4;
  c.k_t = 7.48;
  c.eta_t = 2.7e-4;
  c.mu_s = 0.4;
  const ContactCoefficientsF cf(c);
  const double dt = 1e-5, v_t = 1e-7, delta = 1e-5;
  Vec3 spring{1e-5, 0, 0};
  for (int step = 0; step < 1000; ++step) {
    Vec3f inc{static_cast<float>(spring.x), static_cast<float>(spring.y),
              static_cast<float>(spring.z)};
    Vec3f unused{};
    EvaluateContact<true, false, false, true, true, float>(
        cf, static_cast<float>(dt), Vec3f{0, 0, 1}, static_cast<float>(delta),
        Vec3f{static_cast<float>(v_t), 0, 0}, Vec3f{}, 5e-4f, 5e-4f, &inc, &unused);
    spring += Vec3{inc.x, inc.y, inc.z};
  }
  // Sticking all along: k_t |xi| = 7.5e-5 N is far below mu F_n = 1.0e-4 N.
  EXPECT_NEAR(spring.x, 1e-5 + 1000 * dt * v_t, 1e-16);
  EXPECT_EQ(spring.y, 0);
  EXPECT_EQ(spring.z, 0);
}

// A rotating, vibrated 300-grain bed for 0.3 s from one settled bed: mixed and
// double differ in their bits but not in their energies: each sample's K
// within 0.1% of double's (docs/validation.md section 5) and the potential within
// 1e-3 m g d per grain. (Over seconds a flowing bed's chaos takes over: the
// seed-to-seed spread is the yardstick there, docs/validation.md section 4.)
TEST(MixedPrecisionTest, RotatingBedEnergiesFollowDouble) {
  Scene s = testing::SmallDrum();
  s.omega = 2 * std::numbers::pi * 10.0 / 60.0;
  s.vibration_amplitude = 1e-6;
  // One settled bed for both (settling in each precision would give two beds).
  Scene bed = s;
  bed.duration = bed.dt;
  bed.sample_interval = bed.dt;
  const RunOutcome settled = RunScene(bed, {}, {});
  ASSERT_TRUE(settled.status.ok());
  for (const ParticleState& p : settled.final_state)
    s.explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
  const RunOutcome a = RunScene(s, {}, {});
  const RunOutcome b = RunScene(WithPrecision(s, Precision::kMixed), {}, {});
  ASSERT_TRUE(a.status.ok() && b.status.ok());
  ASSERT_EQ(a.samples.size(), b.samples.size());
  const double mgd = s.ParticleMass() * 9.81 * s.particle_diameter;
  bool differ = false;
  for (size_t k = 0; k < a.samples.size(); ++k) {
    const double ka = a.samples[k].kinetic_translational + a.samples[k].kinetic_rotational;
    const double kb = b.samples[k].kinetic_translational + b.samples[k].kinetic_rotational;
    EXPECT_NEAR(kb, ka, 1e-3 * ka) << "sample " << k;
    EXPECT_NEAR(b.samples[k].potential, a.samples[k].potential, 1e-3 * mgd * s.particle_count);
    differ |= ka != kb;
  }
  EXPECT_TRUE(differ) << "the mixed kernel gave double's bits: it did not run";
}

TEST(MixedPrecisionTest, SceneKeyParsesAndRefusesOtherValues) {
  StatusOr<Scene> mixed =
      SceneFromJson(nlohmann::json::parse(R"({"numerics":{"precision":"mixed"}})"));
  ASSERT_TRUE(mixed.ok()) << mixed.status().ToString();
  EXPECT_EQ(mixed->precision, Precision::kMixed);
  EXPECT_EQ(SceneToJson(*mixed)["numerics"]["precision"], "mixed");
  EXPECT_EQ(SceneFromJson(nlohmann::json::object())->precision, Precision::kDouble);
  StatusOr<Scene> bad =
      SceneFromJson(nlohmann::json::parse(R"({"numerics":{"precision":"single"}})"));
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("numerics.precision"), std::string::npos);
  EXPECT_NE(bad.status().message().find("\"single\""), std::string::npos);
  EXPECT_NE(bad.status().message().find("\"mixed\""), std::string::npos);
}

}  // namespace
}  // namespace drum::engine
