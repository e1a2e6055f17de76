// DrumWalls: the analytic drum, a cylinder's inner surface (radius R about the
// x axis) and two flat end caps at x = -L/2 and x = +L/2, all rotating at
// Omega about the x axis and all vibrating axially as x_w(t) = A sin(2 pi f t).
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

  static DrumWalls FromScene(const Scene& scene);

  double AxialOffset(double t) const { return amplitude * std::sin(angular_frequency * t); }
  double AxialVelocity(double t) const {
    return amplitude * angular_frequency * std::cos(angular_frequency * t);
  }
  // Velocity of the wall material at point c (m), at time t.
  Vec3 VelocityAt(Vec3 c, double axial_velocity) const {
    return {axial_velocity, -omega * c.z, omega * c.y};
  }

  // Indices of the particles (radius r) whose surface lies within `margin` of
  // each wall: the only ones the wall loop visits until the next rebuild.
  void ListCandidates(const std::vector<Vec3>& positions, double r, double margin, double t,
                      std::vector<int32_t> lists[kWallCount]) const;

  // True when p's centre is beyond a wall surface (the particle escaped).
  bool Escaped(Vec3 p, double t) const;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_DRUM_WALLS_H_
