// DrumWalls: the analytic drum, a cylinder's inner surface (radius R about the
// x axis) and two flat end caps at x = -L/2 and x = +L/2, all rotating at
// Omega about the x axis and vibrating axially with x_w(t) = A sin(2 pi f t):
// vibration.mode "together" moves all three walls by +x_w; "breathing" moves the
// left cap by +x_w and the right cap by -x_w (L(t) = L - 2 x_w) and leaves the
// cylinder without axial motion.
// No meshes: distances are closed-form. Plain data; thread-compatible.
#ifndef DRUM_ENGINE_DRUM_WALLS_H_
#define DRUM_ENGINE_DRUM_WALLS_H_

#include <cmath>
#include <cstdint>
#include <vector>

#include "engine/scene.h"
#include "engine/vec3.h"

namespace drum::engine {

enum WallId : int { kCylinder = 0, kLeftCap = 1, kRightCap = 2, kWallCount = 3 };

struct DrumWalls {
  double radius = 0;             // m, R = D/2
  double half_length = 0;        // m, L/2
  double omega = 0;              // rad/s about +x
  double amplitude = 0;          // m
  double angular_frequency = 0;  // rad/s, 2 pi f
  // Each wall's axial displacement is sign * x_w(t) (the left cap's sign is 1):
  // together: 1, 1; breathing: cylinder 0, right cap -1.
  double cylinder_axial_sign = 1;
  double right_cap_axial_sign = 1;

  static DrumWalls FromScene(const Scene& scene);

  double AxialOffset(double t) const { return amplitude * std::sin(angular_frequency * t); }
  double AxialVelocity(double t) const {
    return amplitude * angular_frequency * std::cos(angular_frequency * t);
  }
  // Cap positions (m) for the axial offset x_w = AxialOffset(t).
  double LeftCapX(double offset) const { return offset - half_length; }
  double RightCapX(double offset) const { return right_cap_axial_sign * offset + half_length; }
  // Velocity of the wall material at point c (m), given that wall's axial velocity.
  Vec3 VelocityAt(Vec3 c, double axial_velocity) const {
    return {axial_velocity, -omega * c.z, omega * c.y};
  }

  // Indices of the particles (radius r) whose surface lies within `margin` of
  // each wall: the only ones the wall loop visits until the next rebuild.
  void ListCandidates(const std::vector<Vec3>& positions, double r, double margin, double t,
                      std::vector<int32_t> lists[kWallCount]) const;
  // The same test for particles [begin, end), appended to each list in order.
  void AppendCandidates(const std::vector<Vec3>& positions, int64_t begin, int64_t end, double r,
                        double margin, double t, std::vector<int32_t> lists[kWallCount]) const;

  // True when p's centre is beyond a wall surface (the particle escaped).
  bool Escaped(Vec3 p, double t) const;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_DRUM_WALLS_H_
