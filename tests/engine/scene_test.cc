// The scene format: defaults, overrides and every validation error (key path,
// value and allowed range in the message).
#include "engine/scene.h"

#include <gtest/gtest.h>

namespace drum::engine {
namespace {

TEST(SceneTest, DefaultsAreThePapers) {
  Scene s = PaperScene();
  EXPECT_EQ(s.ParticleCount(), 4500);
  EXPECT_DOUBLE_EQ(s.particle_diameter, 1e-3);
  EXPECT_NEAR(s.ParticleMass(), 1.308997e-6, 1e-12);
  EXPECT_NEAR(s.OmegaRpm(), 10.0, 1e-12);
  EXPECT_NEAR(s.RunDuration(), 12.0, 1e-9);  // two turns at 10 rpm
  EXPECT_TRUE(ValidateScene(s).ok());
}

TEST(SceneTest, JsonRoundTripAndOverrides) {
  nlohmann::json j = nlohmann::json::object();
  ASSERT_TRUE(ApplySceneOverride("drum.omega_rpm=3", &j).ok());
  ASSERT_TRUE(ApplySceneOverride("vibration.amplitude=1.2e-6", &j).ok());
  ASSERT_TRUE(ApplySceneOverride("contact.wall_calibration=single_stiffness", &j).ok());
  auto s = SceneFromJson(j);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_NEAR(s->OmegaRpm(), 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(s->vibration_amplitude, 1.2e-6);
  EXPECT_EQ(s->wall_calibration, WallCalibration::kSingleStiffness);
  auto back = SceneFromJson(SceneToJson(*s));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(SceneToJson(*back), SceneToJson(*s));
  EXPECT_EQ(ApplySceneOverride("novalue", &j).code(), StatusCode::kInvalidArgument);
}

// The vibration and wall-spring options: the defaults keep the standard model, both
// values parse, and the resolved scene (what `drumsim scene defaults` prints)
// names them.
TEST(SceneTest, WallSpringAndVibrationModeKeys) {
  const nlohmann::json defaults = SceneToJson(PaperScene());
  EXPECT_EQ(defaults["contact"]["wall_sliding_spring"], "projected");
  EXPECT_EQ(defaults["vibration"]["mode"], "together");
  EXPECT_EQ(PaperScene().wall_sliding_spring, WallSlidingSpring::kProjected);
  EXPECT_EQ(PaperScene().vibration_mode, VibrationMode::kTogether);
  nlohmann::json j = nlohmann::json::object();
  ASSERT_TRUE(ApplySceneOverride("contact.wall_sliding_spring=unprojected", &j).ok());
  ASSERT_TRUE(ApplySceneOverride("vibration.mode=breathing", &j).ok());
  ASSERT_TRUE(ApplySceneOverride("contact.rolling_stiffness_ratio=0.4", &j).ok());
  auto s = SceneFromJson(j);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->wall_sliding_spring, WallSlidingSpring::kUnprojected);
  EXPECT_EQ(s->vibration_mode, VibrationMode::kBreathing);
  EXPECT_DOUBLE_EQ(s->rolling_stiffness_ratio, 0.4);
  const nlohmann::json back = SceneToJson(*s);
  EXPECT_EQ(back["contact"]["wall_sliding_spring"], "unprojected");
  EXPECT_EQ(back["vibration"]["mode"], "breathing");
  auto again = SceneFromJson(back);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(SceneToJson(*again), back);
}

struct BadCase {
  const char* assignment;
  const char* must_mention;
};

class SceneValidationTest : public ::testing::TestWithParam<BadCase> {};

TEST_P(SceneValidationTest, NamesKeyValueAndRange) {
  nlohmann::json j = nlohmann::json::object();
  ASSERT_TRUE(ApplySceneOverride(GetParam().assignment, &j).ok());
  auto s = SceneFromJson(j);
  ASSERT_FALSE(s.ok()) << GetParam().assignment;
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find(GetParam().must_mention), std::string::npos)
      << s.status().message();
  std::string key(GetParam().assignment);
  key = key.substr(0, key.find('='));
  EXPECT_NE(s.status().message().find(key), std::string::npos) << s.status().message();
}

INSTANTIATE_TEST_SUITE_P(
    EveryKey, SceneValidationTest,
    ::testing::Values(
        BadCase{"particles.count=0", "[1, 2000000]"}, BadCase{"particles.count=2.5", "integer"},
        BadCase{"particles.count=100000", "fill fraction"},
        BadCase{"particles.diameter=-1", "allowed"}, BadCase{"particles.density=0", "allowed"},
        BadCase{"particles.seed=-3", "non-negative"},
        BadCase{"drum.diameter=0.0015", "> 2 particles.diameter"},
        BadCase{"drum.length=0", "allowed"}, BadCase{"drum.omega_rpm=500", "[0, 120] rpm"},
        BadCase{"drum.omega_rpm=-1", "rpm"}, BadCase{"vibration.amplitude=0.01", "allowed"},
        BadCase{"vibration.frequency=-5", "allowed"},
        BadCase{"vibration.frequency=9000", "20 steps per vibration period"},
        BadCase{"contact.collision_time=0", "allowed"},
        BadCase{"contact.restitution=1.5", "(0, 1]"},
        BadCase{"contact.sliding_friction_particle=-0.1", "allowed"},
        BadCase{"contact.sliding_friction_wall=11", "allowed"},
        BadCase{"contact.rolling_friction_particle=-1", "allowed"},
        BadCase{"contact.rolling_friction_wall=\"x\"", "expected a number in [0, 10], got"},
        BadCase{"contact.wall_calibration=sometimes", "per_contact"},
        BadCase{"contact.clip_normal_force=3", "true or false"},
        BadCase{"contact.wall_sliding_spring=rotated",
                "contact.wall_sliding_spring: value \"rotated\" is not allowed; allowed "
                "\"projected\" or \"unprojected\""},
        BadCase{"contact.wall_sliding_spring=1",
                "value 1 is not allowed; allowed \"projected\" or \"unprojected\""},
        BadCase{"vibration.mode=antiphase",
                "vibration.mode: value \"antiphase\" is not allowed; allowed \"together\" or "
                "\"breathing\""},
        BadCase{"vibration.mode=true",
                "value true is not allowed; allowed \"together\" or \"breathing\""},
        BadCase{"gravity=[0,0]", "3 numbers"}, BadCase{"gravity=[0,0,-5000]", "[-1000, 1000]"},
        BadCase{"time.dt=0", "allowed"}, BadCase{"time.dt=0.001", "stability limit"},
        BadCase{"time.turns=0", "allowed"}, BadCase{"time.duration=-1", "allowed"},
        BadCase{"time.sample_interval=1e-6", "time.dt"},
        BadCase{"filling.reuse=2", "true or false"},
        BadCase{"analysis.steady_window_start=1.2", "allowed"},
        BadCase{"numerics.skin_fraction=5", "allowed"},
        BadCase{"drum.colour=3", "unknown scene key"},
        BadCase{"drum.omega=3", "drum.omega: unknown scene key; did you mean drum.omega_rpm?"},
        BadCase{"vibration.amplitud=1e-6", "did you mean vibration.amplitude?"},
        BadCase{"vibration.amplitude=0.0006",
                "value 0.0006 is out of range; allowed [0, particles.diameter/2 = 0.0005] m"},
        BadCase{"analysis.steady_window_end=0.4",
                "value 0.4 is out of range; allowed (analysis.steady_window_start = 0.5, 1]"},
        BadCase{"filling.pre_rotation_deg=91", "value 91 is out of range; allowed [0, 90] deg"},
        BadCase{"numerics.max_energy_factor=0.5", "value 0.5 is out of range; allowed [1, 1e+12]"},
        BadCase{"output.snapshot_interval=-1", "value -1 is out of range; allowed [0, 1000000] s"},
        BadCase{"contact.tangential_stiffness_ratio=0", "value 0 is out of range; allowed (0, 10]"},
        BadCase{"particles.explicit=[{\"position\":[0,0,-0.02],\"velocity\":[1,2]}]",
                "particles.explicit[0].velocity: expected an array of 3 numbers"},
        BadCase{"particles.explicit=[{\"position\":[0,0,-0.02],\"angular_velocity\":\"spin\"}]",
                "particles.explicit[0].angular_velocity"},
        BadCase{"particles.explicit=5", "list"}));

// Every numeric key, just outside each end of its documented range and with a
// wrong type: the message names the key path, the value (or what it got) and
// the allowed range text.
TEST(SceneTest, EveryNumericKeyOutOfRangeNamesKeyValueAndRange) {
  const std::vector<NumericSceneKey> keys = NumericSceneKeys();
  ASSERT_GE(keys.size(), 26u);
  for (const NumericSceneKey& k : keys) {
    std::vector<double> bad = {k.max * 10 + 1};
    bad.push_back(k.min_exclusive ? k.min : k.min - (std::abs(k.min) + 1));
    for (double v : bad) {
      nlohmann::json j = nlohmann::json::object();
      ASSERT_TRUE(ApplySceneOverride(k.path + "=" + FormatNumber(v), &j).ok()) << k.path;
      auto s = SceneFromJson(j);
      ASSERT_FALSE(s.ok()) << k.path << " = " << v;
      const std::string& m = s.status().message();
      EXPECT_EQ(
          m.rfind(k.path + ": value " + FormatNumber(v) + " is out of range; allowed " + k.range,
                  0),
          0u)
          << m;
    }
    nlohmann::json j = nlohmann::json::object();
    ASSERT_TRUE(ApplySceneOverride(k.path + "=\"x\"", &j).ok());
    auto typed = SceneFromJson(j);
    ASSERT_FALSE(typed.ok());
    EXPECT_EQ(typed.status().message(),
              k.path + ": expected a number in " + k.range + ", got \"x\"");
  }
}

TEST(SceneTest, StillDrumNeedsDuration) {
  nlohmann::json j = {{"drum", {{"omega_rpm", 0}}}};
  auto s = SceneFromJson(j);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("time.duration"), std::string::npos);
}

TEST(SceneTest, ExplicitParticlesOverlapIsRefusedWithThePair) {
  nlohmann::json j = nlohmann::json::parse(R"({
    "time": {"duration": 0.01},
    "particles": {"explicit": [
      {"position": [0, 0, 0]}, {"position": [0, 0.003, 0]}, {"position": [0, 0.0035, 0]}]}})");
  auto s = SceneFromJson(j);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("particles.explicit[1] and particles.explicit[2] overlap"),
            std::string::npos)
      << s.status().message();
}

TEST(SceneTest, ExplicitParticleOutsideDrumIsRefused) {
  nlohmann::json j = nlohmann::json::parse(R"({
    "time": {"duration": 0.01}, "particles": {"explicit": [{"position": [0, 0.03, 0]}]}})");
  auto s = SceneFromJson(j);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("particles.explicit[0].position"), std::string::npos);
}

TEST(SceneTest, ExplicitParticleUnknownKey) {
  nlohmann::json j = nlohmann::json::parse(R"({
    "time": {"duration": 0.01}, "particles": {"explicit": [{"position": [0, 0, 0], "spin": [1,2,)"
                                           R"(3]}]}})");
  auto s = SceneFromJson(j);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.status().message().find("particles.explicit[0].spin"), std::string::npos);
}

}  // namespace
}  // namespace drum::engine
