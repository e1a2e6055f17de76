// Sample: one row of a run's time series, the mean of the observables over the
// steps of one sample interval (the 120-240 Hz vibration must not alias).
#ifndef DRUM_ENGINE_SAMPLE_H_
#define DRUM_ENGINE_SAMPLE_H_

#include <cstdint>

namespace drum::engine {

struct Sample {
  int64_t index = 0;                 // 0, 1, 2, ... within the rotating phase
  double time = 0;                   // s since the end of settling; end of the interval
  int64_t step = 0;                  // step count since the end of settling, end of interval
  double kinetic_translational = 0;  // J, sum 1/2 m v^2 (the study's K)
  double kinetic_rotational = 0;     // J, sum 1/2 I w^2
  double kinetic_rigid = 0;          // J, 1/2 Omega^2 sum m r_perp^2
  double potential = 0;              // J, -sum m g.x (zero at the drum axis)
  double com_x = 0, com_y = 0, com_z = 0;  // m, centre of mass
  // degrees: the tilt of the bed's free surface in the y-z plane, from the principal
  // axes of the particles' cross-section (instantaneous, at the interval's end).
  double surface_angle = 0;
};

}  // namespace drum::engine

#endif  // DRUM_ENGINE_SAMPLE_H_
