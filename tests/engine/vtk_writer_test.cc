// The ParaView snapshots (engine/vtk_writer.h), read back byte by byte: the
// particle ids and arrays in ASCII and in binary appended data (the block
// headers and the raw doubles equal the state's bits), and the drum part at the
// snapshot's phase and wall positions (closed form: a ring point at angle
// Omega t + 2 pi k / S on radius R, the caps at x = -L/2 + x_w and L/2 + x_w).
#include "engine/vtk_writer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>

namespace drum::engine {
namespace {

std::string Slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class VtkWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           ("drumsim-vtk-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
            "-" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    particles_.resize(3);
    for (int i = 0; i < 3; ++i) {
      particles_[i].position = {0.001 * i, 0.1 + i, -0.2 / 3.0};
      particles_[i].velocity = {1.0 / 3.0, 2, 3.0 + i};
      particles_[i].angular_velocity = {-1, 0, 1e-300};
    }
    drum_.radius = 0.02;
    drum_.half_length = 0.005;
    drum_.omega = 0.5;  // rad/s
    drum_.amplitude = 1e-6;
    drum_.angular_frequency = 2 * std::numbers::pi * 120;
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::filesystem::path dir_;
  std::vector<ParticleState> particles_;
  DrumWalls drum_;
};

TEST_F(VtkWriterTest, AsciiCarriesIdsAndTheIndexListsBothParts) {
  VtkSeriesWriter w(dir_.string(), {VtkFormat::kAscii, drum_});
  ASSERT_TRUE(w.Write(0.0, 5e-4, particles_).ok());
  ASSERT_TRUE(w.Write(0.25, 5e-4, particles_).ok());
  const std::string vtp = Slurp(dir_ / "snapshot_000001.vtp");
  EXPECT_NE(vtp.find("Name=\"id\" format=\"ascii\">\n0\n1\n2\n</DataArray>"), std::string::npos)
      << vtp;
  EXPECT_NE(vtp.find("NumberOfPoints=\"3\""), std::string::npos);
  const std::string pvd = Slurp(dir_ / "snapshots.pvd");
  EXPECT_NE(pvd.find("timestep=\"0.25\" part=\"0\" file=\"snapshot_000001.vtp\""),
            std::string::npos)
      << pvd;
  EXPECT_NE(pvd.find("timestep=\"0.25\" part=\"1\" file=\"drum_000001.vtp\""), std::string::npos)
      << pvd;
  EXPECT_TRUE(std::filesystem::exists(dir_ / "drum_000001.vtp"));
}

TEST_F(VtkWriterTest, NoDrumPartWithoutTheDrum) {
  VtkSeriesWriter w(dir_.string());
  ASSERT_TRUE(w.Write(0.0, 5e-4, particles_).ok());
  EXPECT_FALSE(std::filesystem::exists(dir_ / "drum_000000.vtp"));
  EXPECT_EQ(Slurp(dir_ / "snapshots.pvd").find("part=\"1\""), std::string::npos);
}

// Reads the binary appended blocks: after '_', each block is a UInt64 byte count
// and the raw little-endian values, in the order the arrays are declared.
std::vector<std::string> AppendedBlocks(const std::string& file) {
  const size_t start = file.find("<AppendedData encoding=\"raw\">\n_");
  EXPECT_NE(start, std::string::npos);
  size_t at = file.find('_', start) + 1;
  std::vector<std::string> blocks;
  while (at + 8 <= file.size() && file.compare(at, 16, "\n</AppendedData>") != 0) {
    uint64_t n = 0;
    std::memcpy(&n, file.data() + at, 8);
    blocks.push_back(file.substr(at + 8, n));
    at += 8 + n;
  }
  return blocks;
}

TEST_F(VtkWriterTest, BinaryAppendedDataHoldsTheExactBits) {
  VtkSeriesWriter w(dir_.string(), {VtkFormat::kBinary, std::nullopt});
  ASSERT_TRUE(w.Write(0.0, 5e-4, particles_).ok());
  const std::string vtp = Slurp(dir_ / "snapshot_000000.vtp");
  EXPECT_NE(vtp.find("header_type=\"UInt64\""), std::string::npos);
  EXPECT_NE(vtp.find("Name=\"id\" format=\"appended\" offset=\"80\""), std::string::npos)
      << "points block: 8 + 3 x 3 x 8 bytes";
  const std::vector<std::string> blocks = AppendedBlocks(vtp);
  // points, id, radius, velocity, angular_velocity, connectivity, offsets
  ASSERT_EQ(blocks.size(), 7u);
  ASSERT_EQ(blocks[0].size(), 72u);
  double y2 = 0, wz0 = 0;
  std::memcpy(&y2, blocks[0].data() + (2 * 3 + 1) * 8, 8);
  EXPECT_EQ(y2, particles_[2].position.y);
  std::memcpy(&wz0, blocks[4].data() + 2 * 8, 8);
  EXPECT_EQ(wz0, 1e-300);
  int64_t id2 = -1;
  std::memcpy(&id2, blocks[1].data() + 2 * 8, 8);
  EXPECT_EQ(id2, 2);
}

TEST_F(VtkWriterTest, DrumPartAtTheSnapshotsPhaseAndWallPositions) {
  VtkSeriesWriter w(dir_.string(), {VtkFormat::kBinary, drum_});
  const double t = 0.75 / 120.0;  // x_w = A sin(2 pi 0.75) = -A
  ASSERT_TRUE(w.Write(t, 5e-4, particles_).ok());
  const std::vector<std::string> blocks = AppendedBlocks(Slurp(dir_ / "drum_000000.vtp"));
  ASSERT_EQ(blocks.size(), 5u);  // points, segment, wall, connectivity, offsets
  const int s = VtkSeriesWriter::kSegments;
  ASSERT_EQ(blocks[0].size(), static_cast<size_t>(2 * s * 3 * 8));
  auto point = [&](int k) {
    double p[3];
    std::memcpy(p, blocks[0].data() + k * 24, 24);
    return Vec3{p[0], p[1], p[2]};
  };
  const double phase = drum_.omega * t;
  const Vec3 left0 = point(0), right5 = point(s + 5);
  EXPECT_NEAR(left0.x, -drum_.half_length - drum_.amplitude, 1e-15);
  EXPECT_NEAR(right5.x, drum_.half_length - drum_.amplitude, 1e-15);
  EXPECT_NEAR(left0.y, drum_.radius * std::cos(phase), 1e-15);
  EXPECT_NEAR(left0.z, drum_.radius * std::sin(phase), 1e-15);
  const double theta5 = phase + 2 * std::numbers::pi * 5 / s;
  EXPECT_NEAR(right5.y, drum_.radius * std::cos(theta5), 1e-15);
  EXPECT_NEAR(right5.z, drum_.radius * std::sin(theta5), 1e-15);
  // s quads (4 points each), then two caps of s points.
  ASSERT_EQ(blocks[4].size(), static_cast<size_t>((s + 2) * 8));
  int64_t last_offset = 0;
  std::memcpy(&last_offset, blocks[4].data() + (s + 1) * 8, 8);
  EXPECT_EQ(last_offset, 4 * s + 2 * s);
}

TEST_F(VtkWriterTest, BreathingCapsMoveApart) {
  drum_.cylinder_axial_sign = 0;
  drum_.right_cap_axial_sign = -1;
  VtkSeriesWriter w(dir_.string(), {VtkFormat::kBinary, drum_});
  ASSERT_TRUE(w.Write(0.25 / 120.0, 5e-4, particles_).ok());  // x_w = +A
  const std::vector<std::string> blocks = AppendedBlocks(Slurp(dir_ / "drum_000000.vtp"));
  ASSERT_FALSE(blocks.empty());
  double left_x = 0, right_x = 0;
  std::memcpy(&left_x, blocks[0].data(), 8);
  std::memcpy(&right_x, blocks[0].data() + VtkSeriesWriter::kSegments * 24, 8);
  EXPECT_NEAR(left_x, -drum_.half_length + drum_.amplitude, 1e-15);
  EXPECT_NEAR(right_x, drum_.half_length - drum_.amplitude, 1e-15);
}

TEST(VtkFormatTest, ParseNamesTheFieldAndTheAllowedValues) {
  EXPECT_EQ(*ParseVtkFormat("binary", "--snapshot-format"), VtkFormat::kBinary);
  StatusOr<VtkFormat> bad = ParseVtkFormat("xml", "--snapshot-format");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("--snapshot-format"), std::string::npos);
  EXPECT_NE(bad.status().message().find("ascii, binary"), std::string::npos);
}

}  // namespace
}  // namespace drum::engine
