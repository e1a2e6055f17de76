// Validation and cost bounds for scenes that are valid-looking but poisonous:
// the neighbour grid of a huge drum, deeply nested JSON, extreme doubles and
// the quantities derived from them, the CostLimits, and the O(N)
// explicit-particle overlap check. Each test fails on code without these
// bounds (a crash, an accepted scene, or O(N^2) work).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "engine/bounded_json.h"
#include "engine/cost_limits.h"
#include "engine/neighbor_list.h"
#include "engine/run_scene.h"
#include "engine/scene.h"
#include "engine/simulation.h"

namespace drum::engine {
namespace {

constexpr double kDenormal = 5e-324;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// One grain in a 29.43 m x 5 mm drum: a neighbour grid of terabytes unless bounded.
nlohmann::json HugeDrumOneGrain() {
  return nlohmann::json::parse(
      R"({"particles":{"explicit":[{"position":[0,0,0]}]},"drum":{"diameter":29.43,"length":0.005,)"
      R"("omega_rpm":0},"vibration":{"amplitude":0},"gravity":[0,0,0],)"
      R"("time":{"duration":0.01}})");
}

std::string Nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

Scene Valid(const nlohmann::json& j) {
  StatusOr<Scene> s = SceneFromJson(j);
  EXPECT_TRUE(s.ok()) << s.status().message();
  return s.ok() ? *s : Scene();
}

// --- 1. neighbour grid --------------------------------------------------------

TEST(SceneLimitsTest, GridShapeOfAHugeDrumIsCountedIn64Bits) {
  // 29.43 m / 1.1 mm = 26,754 cells across y and z: 4.3e9 cells, more than an int.
  const Scene s = Valid(HugeDrumOneGrain());
  const double margin = 0.5 * s.drum_diameter + s.particle_diameter + 0.1 * s.particle_diameter;
  const GridShape g =
      NeighborList::Shape({-0.01, -margin, -margin}, {0.01, margin, margin}, 1.1e-3);
  EXPECT_EQ(g.cells, g.nx * g.ny * g.nz);
  EXPECT_GT(g.cells, int64_t{std::numeric_limits<int32_t>::max()});
  EXPECT_GT(NeighborGridBytes(s), int64_t{16} << 30);  // > 16 GiB: it will not fit
  EXPECT_LT(NeighborGridBytes(s), std::numeric_limits<int64_t>::max());
}

TEST(SceneLimitsTest, GridBytesSaturateInsteadOfOverflowing) {
  const GridShape g = NeighborList::Shape({-50, -50, -50}, {50, 50, 50}, 1e-6);  // 1e24 cells
  EXPECT_EQ(g.cells, std::numeric_limits<int64_t>::max());
  EXPECT_EQ(NeighborList::GridBytes(g), std::numeric_limits<int64_t>::max());
  const GridShape nan = NeighborList::Shape({0, 0, 0}, {kNaN, 1, 1}, 0.1);
  EXPECT_EQ(nan.nx, 1);
}

TEST(SceneLimitsTest, HugeDrumIsRefusedBeforeAnythingIsAllocated) {
  const Scene s = Valid(HugeDrumOneGrain());
  Status st = CheckSceneCost(s, CostLimits{});
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_NE(st.message().find("neighbour-grid bytes"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find("drumsimd --max-grid-bytes"), std::string::npos) << st.message();
}

TEST(SceneLimitsTest, RunSceneGivenLimitsRefusesAHugeDrumBeforeAllocating) {
  // The worker's last line of defence (a scene stored before the limits existed).
  RunOptions options;
  options.cost_limits = CostLimits{};
  const RunOutcome out = RunScene(Valid(HugeDrumOneGrain()), options, {});
  EXPECT_EQ(out.status.code(), StatusCode::kResourceExhausted) << out.status.message();
  EXPECT_NE(out.status.message().find("--max-grid-bytes"), std::string::npos);
}

TEST(SceneLimitsTest, HalfMetreDrumWithOneGrainIsRefusedByTheDefaultGridLimit) {
  // Took 1.1 GB for one grain before.
  nlohmann::json j = HugeDrumOneGrain();
  j["drum"]["diameter"] = 0.5;
  j["drum"]["length"] = 0.5;
  const Scene s = Valid(j);
  EXPECT_GT(NeighborGridBytes(s), CostLimits{}.max_grid_bytes);
  EXPECT_EQ(CheckSceneCost(s, CostLimits{}).code(), StatusCode::kResourceExhausted);
  // The paper's scene and a 2M-grain drum are far below it.
  EXPECT_LT(NeighborGridBytes(PaperScene()), int64_t{1} << 20);
  EXPECT_TRUE(CheckSceneCost(PaperScene(), CostLimits{}).ok());
}

TEST(SceneLimitsTest, SixtyFourBitCellIndicesKeepCellOrderAndPairs) {
  // The counting sort without a scratch array keeps each cell in index order.
  NeighborList list;
  list.Configure({-0.01, -0.01, -0.01}, {0.01, 0.01, 0.01}, 1.1e-3);
  const std::vector<Vec3> pos = {{0.005, 0, 0},
                                 {0.0003, 0.0003, 0.0003},
                                 {0.0003, 0.00135, 0.0003},
                                 {0.0005, 0.0005, 0.0003},
                                 {0, 0.004, 0}};
  list.Rebuild(pos);
  EXPECT_EQ(list.pair_count(), 3);  // (1,2) (1,3) (2,3); 0 and 4 are alone
  const std::vector<int32_t> order = list.CellOrder(pos);
  ASSERT_EQ(order.size(), pos.size());
  // 1 and 3 share a cell: 1 comes first.
  auto at = [&](int32_t i) { return std::find(order.begin(), order.end(), i) - order.begin(); };
  EXPECT_EQ(at(3), at(1) + 1);
}

// --- 2. JSON depth and echoed values -----------------------------------------

TEST(SceneLimitsTest, DeeplyNestedSceneTextIsRefusedWithAShortMessage) {
  // 100,000 levels (200 KB) killed the daemon and the CLI.
  const std::string text = R"({"drum":)" + Nested(100000) + "}";
  StatusOr<Scene> s = SceneFromJsonText(text);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("nesting depth exceeds the limit 64"), std::string::npos)
      << s.status().message();
  EXPECT_LT(s.status().message().size(), 400u);
}

TEST(SceneLimitsTest, DeepValueBuiltInMemoryIsEchoedCut) {
  // nlohmann's own parser is iterative, so a caller can hold such a value; every
  // message that quotes it must stay short and must not recurse 100,000 times.
  nlohmann::json deep = nlohmann::json::parse(Nested(100000));
  for (const char* path :
       {"drum", "gravity", "time.dt", "particles.count", "contact.clip_normal_force",
        "contact.wall_calibration", "particles.explicit"}) {
    nlohmann::json j = nlohmann::json::object();
    std::string p(path);
    const size_t dot = p.find('.');
    if (dot == std::string::npos)
      j[p] = deep;
    else
      j[p.substr(0, dot)][p.substr(dot + 1)] = deep;
    StatusOr<Scene> s = SceneFromJson(j);
    ASSERT_FALSE(s.ok()) << path;
    EXPECT_LT(s.status().message().size(), 600u)
        << path << ": " << s.status().message().substr(0, 300);
  }
  nlohmann::json particles = {
      {"particles", {{"explicit", nlohmann::json::array({{{"position", deep}}})}}}};
  StatusOr<Scene> s = SceneFromJson(particles);
  ASSERT_FALSE(s.ok());
  EXPECT_LT(s.status().message().size(), 600u);
}

TEST(SceneLimitsTest, DepthLimitCountsBracketsOutsideStringsOnly) {
  EXPECT_TRUE(CheckJsonDepth(Nested(64), 64, "x").ok());
  EXPECT_FALSE(CheckJsonDepth(Nested(65), 64, "x").ok());
  EXPECT_TRUE(CheckJsonDepth("[\"" + std::string(1000, '[') + "\\\"[[\"]", 2, "x").ok());
  EXPECT_FALSE(ParseJsonBounded("{\"a\": [}", 64, "x").ok());
  StatusOr<nlohmann::json> ok = ParseJsonBounded(R"({"a": "[[[["})", 2, "x");
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ((*ok)["a"], "[[[[");
  EXPECT_EQ(JsonDepth(nlohmann::json::parse(Nested(10)), 64), 10);
  EXPECT_EQ(JsonDepth(nlohmann::json::parse(Nested(1000)), 64), 65);
  // The scene JSON parse honours a tighter configured depth.
  EXPECT_FALSE(SceneFromJsonText(R"({"particles":{"explicit":[{"position":[0,0,0]}]}})", 3).ok());
}

TEST(SceneLimitsTest, SetOverrideWithADeepValueIsRefused) {
  nlohmann::json j = nlohmann::json::object();
  Status st = ApplySceneOverride("drum.diameter=" + Nested(100000), &j);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("nesting depth"), std::string::npos);
  EXPECT_LT(st.message().size(), 400u);
}

TEST(SceneLimitsTest, EchoCutsLongValuesWithoutSplittingUtf8) {
  const std::string big(1'000'000, 'x');
  EXPECT_LE(EchoJson(nlohmann::json(big)).size(), kMaxEchoBytes + 3);
  EXPECT_LE(EchoJson(nlohmann::json::parse(Nested(100000))).size(), kMaxEchoBytes + 3);
  EXPECT_EQ(EchoJson(nlohmann::json::parse(R"({"a":[1,2]})")), R"({"a":[1,2]})");
  std::string euros;
  for (int i = 0; i < 200; ++i) euros += "\xE2\x82\xAC";  // 3-byte sequences
  const std::string cut = EchoText(euros, 100);
  EXPECT_EQ(cut.size(), 99u + 3u);  // 33 whole euro signs + "..."
  // A huge unknown key is cut too.
  nlohmann::json j = {{std::string(100000, 'k'), 1}};
  StatusOr<Scene> s = SceneFromJson(j);
  ASSERT_FALSE(s.ok());
  EXPECT_LT(s.status().message().size(), 400u);
}

// --- 3. extreme doubles and derived quantities -------------------------------

Status WithValue(const std::string& path, double v) {
  nlohmann::json j = nlohmann::json::object();
  const size_t dot = path.find('.');
  j[path.substr(0, dot)][path.substr(dot + 1)] = v;
  return SceneFromJson(j).status();
}

TEST(SceneLimitsTest, DenormalDtIsRefusedNotRunAsOneStep) {
  Status st = WithValue("time.dt", kDenormal);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(st.message().rfind("time.dt: value 4.94065645841e-324 is out of range; allowed [", 0),
            0u)
      << st.message();
  EXPECT_NE(st.message().find("steps (at most 1e15)"), std::string::npos) << st.message();
}

TEST(SceneLimitsTest, DenormalCollisionTimeIsRefusedNotComparedAsNaN) {
  Status st = WithValue("contact.collision_time", kDenormal);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(
      st.message().rfind("contact.collision_time: value 4.94065645841e-324 is out of range", 0), 0u)
      << st.message();
  EXPECT_NE(st.message().find("k_n = inf"), std::string::npos) << st.message();
}

TEST(SceneLimitsTest, DenormalSnapshotIntervalIsRefused) {
  Status st = WithValue("output.snapshot_interval", kDenormal);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(
      st.message().rfind("output.snapshot_interval: value 4.94065645841e-324 is out of range; "
                         "allowed 0 or [time.dt = 1e-05, ",
                         0),
      0u)
      << st.message();
  EXPECT_TRUE(WithValue("output.snapshot_interval", 1e-5).ok());
}

TEST(SceneLimitsTest, TinyOmegaGivingAThousandYearRunIsRefused) {
  // 2 turns at 1e-7 rpm: 1.2e9 s (38 years); 1e-300 rpm: infinite.
  for (double rpm : {1e-7, 1e-300}) {
    Status st = WithValue("drum.omega_rpm", rpm);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << rpm;
    EXPECT_EQ(
        st.message().rfind(
            "drum.omega_rpm: value " + FormatNumber(rpm) + " is out of range; allowed 0 or [", 0),
        0u)
        << st.message();
    EXPECT_NE(st.message().find("at most 1e6 s"), std::string::npos) << st.message();
  }
  EXPECT_TRUE(WithValue("drum.omega_rpm", 1e-3).ok());  // 2 turns = 1.2e5 s
}

TEST(SceneLimitsTest, SampleAndSettlingStepCountsAreBounded) {
  // A dt that the rotating phase allows but sampling or settling would not.
  nlohmann::json j = {{"time", {{"dt", 1e-20}, {"duration", 1e-6}, {"sample_interval", 1.0}}},
                      {"vibration", {{"amplitude", 0}}}};
  Status st = SceneFromJson(j).status();
  EXPECT_EQ(st.message().rfind("time.sample_interval: value 1 is out of range", 0), 0u)
      << st.message();
  j["time"]["sample_interval"] = 1e-7;
  st = SceneFromJson(j).status();
  EXPECT_EQ(st.message().rfind("time.dt: value 1e-20 is out of range", 0), 0u) << st.message();
  EXPECT_NE(st.message().find("settling"), std::string::npos) << st.message();
}

// Every numeric key at every extreme double: refused, or accepted with every
// derived quantity finite and in range.
TEST(SceneLimitsTest, EveryNumericKeyHoldsForExtremeDoubles) {
  for (const NumericSceneKey& k : NumericSceneKeys()) {
    for (double v : {kNaN, kInf, -kInf, 1e308, -1e308, kDenormal, -kDenormal, 0.0, -0.0}) {
      StatusOr<Scene> s = [&] {
        nlohmann::json j = nlohmann::json::object();
        const size_t dot = k.path.find('.');
        j[k.path.substr(0, dot)][k.path.substr(dot + 1)] = v;
        return SceneFromJson(j);
      }();
      if (!s.ok()) {
        EXPECT_EQ(s.status().code(), StatusCode::kInvalidArgument);
        continue;
      }
      EXPECT_TRUE(std::isfinite(v)) << k.path << " accepted " << v;
      const SceneCost c = EstimateSceneCost(*s);
      EXPECT_TRUE(c.run_steps >= 1 && c.run_steps <= kMaxStepCount) << k.path << " = " << v;
      EXPECT_TRUE(c.settle_steps >= 0 && c.settle_steps <= kMaxStepCount) << k.path << " = " << v;
      EXPECT_TRUE(c.samples >= 0 && c.samples <= c.run_steps) << k.path << " = " << v;
      EXPECT_TRUE(c.snapshots >= 0 && c.snapshots <= c.run_steps + 1) << k.path << " = " << v;
      const ContactParams cp = DeriveContactParams(*s);
      EXPECT_TRUE(std::isfinite(cp.pair.k_n) && std::isfinite(cp.wall.eta_n))
          << k.path << " = " << v;
      EXPECT_TRUE(cp.dt_critical > 0 && s->dt / cp.dt_critical <= 1) << k.path << " = " << v;
    }
  }
}

TEST(SceneLimitsTest, NaNInAStructBuiltSceneFailsEveryCrossKeyCheck) {
  // ValidateScene on a Scene built in code (not from JSON): NaN must fail.
  for (int field = 0; field < 4; ++field) {
    Scene s = PaperScene();
    if (field == 0) s.omega = kNaN;
    if (field == 1) s.explicit_particles = {ExplicitParticle{{kNaN, 0, 0}, {}, {}}};
    if (field == 2) s.gravity = {0, kNaN, 0};
    if (field == 3) s.duration = kNaN;
    if (field == 1) s.duration = 0.01;
    EXPECT_FALSE(ValidateScene(s).ok()) << field;
  }
}

// --- 4. cost limits -------------------------------------------------------------

TEST(SceneLimitsTest, ParticleStepsLimitNamesValueAndSetting) {
  const Scene s = Valid({{"time", {{"duration", 1e6}}}});  // 4500 x 1e11 steps
  Status st = CheckSceneCost(s, CostLimits{});
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.message(),
            "particle-steps 4.500014625e+14 (4500 particles x 100000325000 steps, settling and the "
            "vibration floor probe included) exceed "
            "the limit 1e+13 (drumsimd --max-particle-steps)");
  EXPECT_NE(CheckSceneCost(s, CostLimits{}, "drumsim run")
                .message()
                .find("(drumsim run --max-particle-steps)"),
            std::string::npos);
  CostLimits raised;
  raised.max_particle_steps = 1'000'000'000'000'000;
  raised.max_samples = 1'000'000'000;
  EXPECT_TRUE(CheckSceneCost(s, raised).ok()) << CheckSceneCost(s, raised).message();
}

TEST(SceneLimitsTest, SamplesSnapshotsAndExplicitParticlesLimits) {
  // Sampling every step for 100 s: 1e7 samples.
  Scene s = Valid({{"time", {{"duration", 100}, {"sample_interval", 1e-5}}}});
  Status st = CheckSceneCost(s, CostLimits{});
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.message().rfind("samples 10000000 (", 0), 0u) << st.message();
  EXPECT_NE(st.message().find("(drumsimd --max-samples)"), std::string::npos);

  // A snapshot every step of a 0.05 s run: 5001 files; the limit 1000 refuses it.
  s = Valid({{"time", {{"duration", 0.05}}}, {"output", {{"snapshot_interval", 1e-5}}}});
  CostLimits limits;
  limits.max_snapshots = 1000;
  st = CheckSceneCost(s, limits);
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.message().rfind("snapshots 5001 (", 0), 0u) << st.message();
  EXPECT_NE(st.message().find("exceed the limit 1000 (drumsimd --max-snapshots)"),
            std::string::npos);

  nlohmann::json three = nlohmann::json::parse(R"({"particles":{"explicit":[
      {"position":[0,0,0]},{"position":[0,0.003,0]},{"position":[0,0.006,0]}]},)"
                                               R"("time":{"duration":0.01}})");
  limits = CostLimits{};
  limits.max_explicit_particles = 2;
  st = CheckSceneCost(Valid(three), limits);
  EXPECT_EQ(st.code(), StatusCode::kResourceExhausted);
  EXPECT_EQ(st.message(),
            "particles.explicit: explicit particles 3 exceed the limit 2 (drumsimd "
            "--max-explicit-particles)");
  EXPECT_EQ(CheckExplicitCountJson(three, limits).code(), StatusCode::kResourceExhausted);
  EXPECT_TRUE(CheckExplicitCountJson(three, CostLimits{}).ok());
}

// --- 5. validation cost -------------------------------------------------------------

TEST(SceneLimitsTest, OverlapCheckIsLinearForGrainsInOnePlane) {
  // 20,000 grains in the plane x = 0 on a 1.02 d square lattice (sort-and-sweep on
  // x compared every pair: 2e8 distance tests).
  Scene s;
  s.drum_diameter = 0.35;
  s.omega = 0;
  s.duration = 0.01;
  const double d = s.particle_diameter, step = 1.02 * d;
  for (int i = 0; i < 20000; ++i) {
    const double y = (i % 142 - 71) * step, z = (i / 142 - 71) * step;
    s.explicit_particles.push_back(ExplicitParticle{{0, y, z}, {}, {}});
  }
  int64_t comparisons = 0;
  ASSERT_TRUE(CheckExplicitOverlaps(s, &comparisons).ok());
  EXPECT_LT(comparisons, 10 * 20000);
  EXPECT_TRUE(ValidateScene(s).ok()) << ValidateScene(s).message();
  // One overlapping grain at the end is found, named with its partner.
  s.explicit_particles.push_back(ExplicitParticle{{0, -71 * step + 0.1 * d, -71 * step}, {}, {}});
  Status st = CheckExplicitOverlaps(s, &comparisons);
  EXPECT_EQ(st.message().rfind("particles.explicit[0] and particles.explicit[20000] overlap by", 0),
            0u)
      << st.message();
  EXPECT_LT(comparisons, 10 * 20001);
}

}  // namespace
}  // namespace drum::engine
