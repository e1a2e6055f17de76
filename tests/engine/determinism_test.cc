// The determinism hash (box2d's habit): a short paper-like run (300 grains of
// the paper's scene, random filling with the default seed, settled, then
// 0.05 s at the default Omega and vibration) whose final particle state
// hashes (engine Fnv1a64 over the raw doubles of positions, velocities and
// spins) to the constant recorded below for the engine's instruction-set
// level (DRUM_ISA: the default build is x86-64-v4 on a machine with AVX-512,
// else x86-64-v3; the same binary gives the same bits on every CPU that runs
// it, and the two levels differ in their last bits). Other levels (native,
// the baseline) have no recorded value and skip.
//
// A change that fails this test moves every trajectory, and with it every
// stored result and every reused run: make it on purpose. To update: run
//   build/tests/engine/engine_tests --gtest_filter=DeterminismTest.*
// read the hash it prints, put it in kExpectedHash for that level (build the
// other level with -DDRUM_ISA=... to update its value too) in the same commit
// as the change, and say in the commit message why trajectories move.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <string>

#include "engine/run_scene.h"
#include "engine/scene.h"

namespace drum::engine {
namespace {

// The level this test binary's engine was built for (tests/engine/CMakeLists.txt).
#ifndef DRUM_ENGINE_ISA
#define DRUM_ENGINE_ISA "unknown"
#endif

struct RecordedHash {
  const char* isa;
  uint64_t hash;
};
constexpr RecordedHash kExpectedHash[] = {
    {"x86-64-v3", 0xb3cf6dcd73777708ULL},
    {"x86-64-v4", 0x92d9a2d6742e3751ULL},
};

TEST(DeterminismTest, PaperLikeRunHashesToTheRecordedValue) {
  uint64_t expected = 0;
  bool recorded = false;
  for (const RecordedHash& r : kExpectedHash) {
    if (std::string(r.isa) == DRUM_ENGINE_ISA) {
      expected = r.hash;
      recorded = true;
    }
  }
  StatusOr<Scene> scene = SceneFromJson(
      nlohmann::json::parse(R"({"particles": {"count": 300}, "time": {"duration": 0.05}})"));
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  RunOptions options;  // no bed cache: the filling and settling are part of the hash
  RunOutcome out = RunScene(*scene, options, RunCallbacks());
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.final_state.size(), 300u);
  std::string bytes(out.final_state.size() * sizeof(ParticleState), '\0');
  std::memcpy(bytes.data(), out.final_state.data(), bytes.size());
  const uint64_t hash = Fnv1a64(bytes);
  std::printf("final state hash: 0x%016llxULL\n", static_cast<unsigned long long>(hash));
  if (!recorded) GTEST_SKIP() << "no recorded hash for DRUM_ISA=" << DRUM_ENGINE_ISA;
  EXPECT_EQ(hash, expected)
      << "DRUM_ISA=" << DRUM_ENGINE_ISA
      << ": trajectories moved; see the comment at the top to update on purpose";
}

}  // namespace
}  // namespace drum::engine
