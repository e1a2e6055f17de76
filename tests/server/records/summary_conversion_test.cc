// The run summary's one JSON form (convert/summary_conversion.h): the proto's
// JSON mapping with 64-bit integers as numbers; absent values left out; the
// canonical mapping's int64 strings and the JSON older builds stored
// (runs.summary_json and summary.json, null for absent) load.
#include "convert/summary_conversion.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "server/records/run_conversion.h"

namespace drum {
namespace {

// runs.summary_json as engine::RunSummaryToJson wrote it before the proto
// mapping (one stored by an older daemon, with a reused twin).
constexpr const char* kOldStoredSummary = R"({"avalanche_count":3,"bed_from_cache":true,
  "build_id":"0.1.0+g1234/abcdef","build_version":"0.1.0+g1234","cpu_seconds":0.19,)"
                                          R"("delta_k_min":null,
  "dt_over_critical":0.021,"mean_avalanche_period":0.5,"particle_steps_per_second":15000000.0,
  "regime":"discrete","resumed_from_step":500,"reused_from_run":"run-0123456789ab","settle_steps":0,
  "settle_wall_seconds":0.0,"steps":2000,"surface_angle_after":null,"surface_angle_before":31.5,
  "wall_seconds":0.2,"warnings":["dt is 0.3 of the stability limit"]})";

// summary.json of an older `drumsim run`: the same plus the local keys.
constexpr const char* kOldLocalSummary = R"({"avalanche_count":0,"bed_from_cache":false,
  "build_id":"b","build_version":"v","cpu_seconds":2.0,"delta_k_min":0.25,"dt_over_critical":0.02,
  "failure_reason":"x","neighbor_rebuilds":12,"particle_steps_per_cpu_second":1500.0,
  "particle_steps_per_second":1400.0,"particles":3,)"
                                         R"("profile_ns_per_particle_step":{"integration":4.0,
  "neighbor_search":1.0,"pair_forces":2.0,"sampling":5.0,"wall_forces":3.0},"regime":"continuous",
  "scene":{"drum":{"omega_rpm":20}},"seed":18446744073709551615,"settle_steps":100,
  "settle_wall_seconds":0.5,"status":"SUCCEEDED","steps":1000,"wall_seconds":2.1,"warnings":[]})";

TEST(SummaryConversionTest, OldStoredSummaryLoads) {
  drum::v1::RunSummary s;
  ASSERT_TRUE(SummaryFromJson(kOldStoredSummary, &s).ok());
  EXPECT_FALSE(s.has_delta_k_min()) << "null is absent";
  EXPECT_EQ(s.avalanche_count(), 3);
  EXPECT_TRUE(s.bed_from_cache());
  EXPECT_EQ(s.build_id(), "0.1.0+g1234/abcdef");
  EXPECT_EQ(s.build_version(), "0.1.0+g1234");
  EXPECT_DOUBLE_EQ(s.cpu_seconds(), 0.19);
  EXPECT_DOUBLE_EQ(s.dt_over_critical(), 0.021);
  EXPECT_DOUBLE_EQ(s.mean_avalanche_period(), 0.5);
  EXPECT_DOUBLE_EQ(s.particle_steps_per_second(), 1.5e7);
  EXPECT_EQ(s.regime(), "discrete");
  EXPECT_EQ(s.resumed_from_step(), 500);
  EXPECT_EQ(s.reused_from_run(), "run-0123456789ab");
  EXPECT_EQ(s.steps(), 2000);
  EXPECT_FALSE(s.has_surface_angle_after());
  EXPECT_DOUBLE_EQ(s.surface_angle_before(), 31.5);
  EXPECT_DOUBLE_EQ(s.wall_seconds(), 0.2);
  ASSERT_EQ(s.warnings_size(), 1);
  EXPECT_EQ(s.warnings(0), "dt is 0.3 of the stability limit");
}

TEST(SummaryConversionTest, OldLocalSummaryJsonLoadsIgnoringTheRunsOwnKeys) {
  drum::v1::RunSummary s;
  Status st = SummaryFromJson(kOldLocalSummary, &s);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_DOUBLE_EQ(s.delta_k_min(), 0.25);
  EXPECT_EQ(s.seed(), 18446744073709551615ull);
  EXPECT_EQ(s.particles(), 3);
  EXPECT_EQ(s.neighbor_rebuilds(), 12);
  EXPECT_DOUBLE_EQ(s.particle_steps_per_cpu_second(), 1500.0);
  EXPECT_DOUBLE_EQ(s.profile_ns_per_particle_step().neighbor_search(), 1.0);
  EXPECT_DOUBLE_EQ(s.profile_ns_per_particle_step().sampling(), 5.0);
  EXPECT_EQ(s.settle_steps(), 100);
}

TEST(SummaryConversionTest, WritesInt64AsNumbersAndReadsTheMappingsStrings) {
  drum::v1::RunSummary s;
  s.set_steps(1234567890123);
  s.set_seed(18446744073709551615ull);
  s.set_regime("discrete");
  s.add_warnings("w");
  const nlohmann::json j = SummaryToJson(s);
  EXPECT_TRUE(j["steps"].is_number_integer());
  EXPECT_EQ(j["steps"].get<int64_t>(), 1234567890123);
  EXPECT_EQ(j["seed"].get<uint64_t>(), 18446744073709551615ull);
  EXPECT_EQ(j["avalanche_count"], 0) << "every plain field is printed";
  EXPECT_FALSE(j.contains("delta_k_min")) << "absent stays absent";
  EXPECT_FALSE(j.contains("mean_avalanche_period"));
  drum::v1::RunSummary back;
  ASSERT_TRUE(SummaryFromJson(SummaryToJsonText(s), &back).ok());
  EXPECT_EQ(back.SerializeAsString(), s.SerializeAsString());
  // The canonical mapping (what `drumsim get -o json` printed before): strings.
  ASSERT_TRUE(
      SummaryFromJson(R"({"steps":"1234567890123","seed":"18446744073709551615"})", &back).ok());
  EXPECT_EQ(back.steps(), 1234567890123);
  EXPECT_EQ(back.seed(), 18446744073709551615ull);
}

TEST(SummaryConversionTest, GarbageIsInvalidArgumentAndLeavesNothing) {
  drum::v1::RunSummary s;
  s.set_steps(5);
  EXPECT_EQ(SummaryFromJson("not json", &s).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.steps(), 0);
}

TEST(SummaryConversionTest, StoredOldSummaryReachesTheRunMessage) {
  storage::RunRecord r;
  r.id = "run-000000000001";
  r.state = storage::RunState::kSucceeded;
  r.summary_json = kOldStoredSummary;
  const drum::v1::Run run = server::RunToProto(r, 0);
  EXPECT_EQ(run.summary().steps(), 2000);
  EXPECT_EQ(run.summary().regime(), "discrete");
  EXPECT_FALSE(run.summary().has_delta_k_min());
}

TEST(SummaryConversionTest, SummaryOfARunHasTheScenesSeedAndProfile) {
  engine::Scene scene;
  scene.seed = 42;
  engine::RunSummary s;
  s.steps = 100;
  s.cpu_seconds = 2;
  s.profile.steps = 100;
  s.profile.rebuilds = 7;
  s.profile.pair_forces = 1e-3;
  const drum::v1::RunSummary m = SummaryToProto(scene, s);
  const double n = static_cast<double>(scene.ParticleCount());
  EXPECT_EQ(m.seed(), 42u);
  EXPECT_EQ(m.particles(), scene.ParticleCount());
  EXPECT_EQ(m.neighbor_rebuilds(), 7);
  EXPECT_DOUBLE_EQ(m.particle_steps_per_cpu_second(), n * 100 / 2);
  EXPECT_DOUBLE_EQ(m.profile_ns_per_particle_step().pair_forces(), 1e9 * 1e-3 / 100 / n);
  EXPECT_FALSE(m.has_delta_k_min()) << "no steady-window sample";
  EXPECT_EQ(m.regime(), "") << "no analysis";
  EXPECT_EQ(m.build_version(), engine::BuildVersion());
}

}  // namespace
}  // namespace drum

namespace drum {
namespace {

// Each Delta K_min definition, the strict regime and the
// vibration floor reach the JSON; an unmeasured floor stays absent.
TEST(SummaryConversionTest, TheDeltaKMinDefinitionsAndTheFloorReachTheJson) {
  engine::Scene scene;
  engine::RunSummary s;
  s.delta_k_min_valid = true;
  s.delta_k_min = 3e-9;
  s.delta_k_min_definition = "gap_mean";
  s.analysis.valid = true;
  s.analysis.delta_k_min_lowest = 1e-9;
  s.analysis.delta_k_min_gap_mean = 3e-9;
  s.analysis.delta_k_min_gap_median = 2e-9;
  s.analysis.regime_strict = analysis::Regime::kContinuous;
  s.analysis.gaps = 5;
  s.analysis.gaps_returned_strict = 2;
  s.vibration_floor_measured = true;
  s.vibration_floor = 4e-10;
  s.vibration_response_ratio = 7.5;
  s.vibration_probe_steps = 25000;
  nlohmann::json j = SummaryToJson(SummaryToProto(scene, s));
  EXPECT_DOUBLE_EQ(j["delta_k_min"].get<double>(), 3e-9);
  EXPECT_DOUBLE_EQ(j["delta_k_min_lowest"].get<double>(), 1e-9);
  EXPECT_DOUBLE_EQ(j["delta_k_min_gap_mean"].get<double>(), 3e-9);
  EXPECT_DOUBLE_EQ(j["delta_k_min_gap_median"].get<double>(), 2e-9);
  EXPECT_EQ(j["delta_k_min_definition"], "gap_mean");
  EXPECT_EQ(j["regime_strict"], "continuous");
  EXPECT_EQ(j["gaps"], 5);
  EXPECT_EQ(j["gaps_returned_strict"], 2);
  EXPECT_DOUBLE_EQ(j["vibration_floor"].get<double>(), 4e-10);
  EXPECT_DOUBLE_EQ(j["vibration_response_ratio"].get<double>(), 7.5);
  EXPECT_EQ(j["vibration_probe_steps"], 25000);
  s.vibration_floor_measured = false;
  j = SummaryToJson(SummaryToProto(scene, s));
  EXPECT_FALSE(j.contains("vibration_floor"));
}

}  // namespace
}  // namespace drum
