#include "engine/drum_walls.h"

#include <numbers>

namespace drum::engine {

DrumWalls DrumWalls::FromScene(const Scene& s) {
  DrumWalls w;
  w.radius = 0.5 * s.drum_diameter;
  w.half_length = 0.5 * s.drum_length;
  w.omega = s.omega;
  w.amplitude = s.vibration_amplitude;
  w.angular_frequency = 2.0 * std::numbers::pi * s.vibration_frequency;
  if (s.vibration_mode == VibrationMode::kBreathing) {
    w.cylinder_axial_sign = 0;
    w.right_cap_axial_sign = -1;
  }
  return w;
}

void DrumWalls::ListCandidates(const std::vector<Vec3>& pos, double r, double margin, double t,
                               std::vector<int32_t> lists[kWallCount]) const {
  for (int w = 0; w < kWallCount; ++w) lists[w].clear();
  AppendCandidates(pos, 0, static_cast<int64_t>(pos.size()), r, margin, t, lists);
}

void DrumWalls::AppendCandidates(const std::vector<Vec3>& pos, int64_t begin, int64_t end, double r,
                                 double margin, double t,
                                 std::vector<int32_t> lists[kWallCount]) const {
  const double xw = AxialOffset(t);
  // The caps move by at most 2A before the next rebuild; the cylinder's
  // geometry does not change under rotation or axial motion.
  const double cap_margin = margin + 2.0 * amplitude;
  const double shell = radius - r - margin;
  const double shell2 = shell > 0 ? shell * shell : 0;
  for (int64_t i = begin; i < end; ++i) {
    const Vec3 p = pos[i];
    if (p.y * p.y + p.z * p.z >= shell2) lists[kCylinder].push_back(static_cast<int32_t>(i));
    if (p.x - LeftCapX(xw) - r < cap_margin) lists[kLeftCap].push_back(static_cast<int32_t>(i));
    if (RightCapX(xw) - p.x - r < cap_margin) lists[kRightCap].push_back(static_cast<int32_t>(i));
  }
}

bool DrumWalls::Escaped(Vec3 p, double t) const {
  const double xw = AxialOffset(t);
  const double rho2 = p.y * p.y + p.z * p.z;
  // Written so that NaN counts as escaped.
  return !(rho2 < radius * radius) || !(p.x > LeftCapX(xw)) || !(p.x < RightCapX(xw));
}

}  // namespace drum::engine
