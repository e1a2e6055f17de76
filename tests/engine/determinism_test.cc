// The determinism hashes (box2d's habit): a short paper-like run (300 grains of
// the paper's scene, random filling with the default seed, settled, then
// 0.05 s at the default Omega and vibration) whose final particle state
// hashes (engine Fnv1a64 over the raw doubles of positions, velocities and
// spins), and the settled bed alone (the same filling settled with the drum
// still: what the bed cache stores and every filled run starts from), each to
// the constant recorded below for the engine's instruction-set level
// (DRUM_ISA: the default build is x86-64-v4 on a machine with AVX-512, else
// x86-64-v3; the same binary gives the same bits on every CPU that runs it,
// and the two levels differ in their last bits, the settled bed already).
// Other levels (native, the baseline) have no recorded value and skip. The
// same run through the daemon with its bed cache, fresh and on a cache hit,
// is tests/server/daemon/bed_cache_determinism_test.cc.
//
// A change that fails this test moves every trajectory, and with it every
// stored result and every reused run: make it on purpose. To update: run
//   build/tests/engine/engine_tests --gtest_filter=DeterminismTest.*
// read the hashes it prints, put them in kExpectedHash and kExpectedSettledHash
// for that level (build the other level with -DDRUM_ISA=... to update its
// values too) in the same commit as the change, and say in the commit message
// why trajectories move.
#include <gtest/gtest.h>

#include <cstdio>
#include <cstring>
#include <iterator>
#include <string>
#include <vector>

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
// The settled bed of the same scene (SettledBed without a cache: filled and
// settled now), in the cell order the cache stores it in.
constexpr RecordedHash kExpectedSettledHash[] = {
    {"x86-64-v3", 0x2c2f8e1256bd355fULL},
    {"x86-64-v4", 0xf33fdf9f95c2b37aULL},
};

// The value recorded for this binary's level in `table`, if any.
bool RecordedFor(const RecordedHash* begin, const RecordedHash* end, uint64_t* hash) {
  for (const RecordedHash* r = begin; r != end; ++r) {
    if (std::string(r->isa) == DRUM_ENGINE_ISA) {
      *hash = r->hash;
      return true;
    }
  }
  return false;
}

uint64_t StateHash(const std::vector<ParticleState>& state) {
  std::string bytes(state.size() * sizeof(ParticleState), '\0');
  std::memcpy(bytes.data(), state.data(), bytes.size());
  return Fnv1a64(bytes);
}

constexpr const char* kPaperLikeScene =
    R"({"particles": {"count": 300}, "time": {"duration": 0.05}})";

TEST(DeterminismTest, PaperLikeRunHashesToTheRecordedValue) {
  uint64_t expected = 0;
  const bool recorded = RecordedFor(std::begin(kExpectedHash), std::end(kExpectedHash), &expected);
  StatusOr<Scene> scene = SceneFromJson(nlohmann::json::parse(kPaperLikeScene));
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  RunOptions options;  // no bed cache: the filling and settling are part of the hash
  RunOutcome out = RunScene(*scene, options, RunCallbacks());
  ASSERT_TRUE(out.status.ok()) << out.status.ToString();
  ASSERT_EQ(out.final_state.size(), 300u);
  const uint64_t hash = StateHash(out.final_state);
  std::printf("final state hash: 0x%016llxULL\n", static_cast<unsigned long long>(hash));
  if (!recorded) GTEST_SKIP() << "no recorded hash for DRUM_ISA=" << DRUM_ENGINE_ISA;
  EXPECT_EQ(hash, expected)
      << "DRUM_ISA=" << DRUM_ENGINE_ISA
      << ": trajectories moved; see the comment at the top to update on purpose";
}

// Settling alone: a change that moves the settled bed moves every filled run and
// makes every cached bed of the previous build a different bed.
TEST(DeterminismTest, SettledBedHashesToTheRecordedValue) {
  uint64_t expected = 0;
  const bool recorded =
      RecordedFor(std::begin(kExpectedSettledHash), std::end(kExpectedSettledHash), &expected);
  StatusOr<Scene> scene = SceneFromJson(nlohmann::json::parse(kPaperLikeScene));
  ASSERT_TRUE(scene.ok()) << scene.status().ToString();
  RunOptions options;  // no bed cache: filled and settled in this call
  StatusOr<std::vector<ParticleState>> bed = SettledBed(*scene, options);
  ASSERT_TRUE(bed.ok()) << bed.status().ToString();
  ASSERT_EQ(bed->size(), 300u);
  const uint64_t hash = StateHash(*bed);
  std::printf("settled bed hash: 0x%016llxULL\n", static_cast<unsigned long long>(hash));
  if (!recorded) GTEST_SKIP() << "no recorded settled-bed hash for DRUM_ISA=" << DRUM_ENGINE_ISA;
  EXPECT_EQ(hash, expected)
      << "DRUM_ISA=" << DRUM_ENGINE_ISA
      << ": the settled bed moved; see the comment at the top to update on purpose";
}

}  // namespace
}  // namespace drum::engine
