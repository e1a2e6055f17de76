// The determinism hash (box2d's habit): a short paper-like run (300 grains of
// the paper's scene, random filling with the default seed, settled, then
// 0.05 s at the default Omega and vibration) whose final particle state
// hashes (engine Fnv1a64 over the raw doubles of positions, velocities and
// spins) to the constant below, for the default instruction-set level
// (DRUM_ISA=x86-64-v3; the same binary gives the same bits on every CPU that
// runs it).
//
// A change that fails this test moves every trajectory, and with it every
// stored result and every reused run: make it on purpose. To update: run
//   build/tests/engine/engine_tests --gtest_filter=DeterminismTest.*
// read the hash it prints, put it in kExpectedHash in the same commit as the
// change, and say in the commit message why trajectories move.
#include <cstdio>
#include <cstring>
#include <string>

#include <gtest/gtest.h>

#include "engine/run_driver.h"
#include "engine/scene.h"

namespace drum::engine {
namespace {

constexpr uint64_t kExpectedHash = 0xb3cf6dcd73777708ULL;

TEST(DeterminismTest, PaperLikeRunHashesToTheRecordedValue) {
  StatusOr<Scene> scene =
      SceneFromJson(nlohmann::json::parse(R"({"particles": {"count": 300}, "time": {"duration": 0.05}})"));
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  RunOptions options;  // no bed cache: the filling and settling are part of the hash
  RunOutcome out = RunScene(*scene, options, RunCallbacks());
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.final_state.size(), 300u);
  std::string bytes(out.final_state.size() * sizeof(ParticleState), '\0');
  std::memcpy(bytes.data(), out.final_state.data(), bytes.size());
  const uint64_t hash = Fnv1a64(bytes);
  std::printf("final state hash: 0x%016llxULL\n", static_cast<unsigned long long>(hash));
  EXPECT_EQ(hash, kExpectedHash) << "trajectories moved; see the comment at the top to update on purpose";
}

}  // namespace
}  // namespace drum::engine
