#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "engine/contact_params.h"
#include "engine/scene.h"
#include "engine/scene_keys.h"

namespace drum::engine {

using scene_keys::kMaxFillFraction;
using scene_keys::kMaxOmegaRpm;
using scene_keys::NumberKeys;
using scene_keys::RangeError;
using scene_keys::RangeText;

namespace {

// Every numeric key within its table range.
Status CheckNumberRanges(const Scene& s) {
  Scene copy = s;
  for (const auto& key : NumberKeys()) {
    double v = key.ref(copy);
    bool below = key.min_exclusive ? !(v > key.min) : !(v >= key.min);
    if (below || !(v <= key.max)) {
      return RangeError(key.path, FormatNumber(v),
                        RangeText(key.min, key.max, key.min_exclusive, key.unit));
    }
  }
  return Status::Ok();
}

// The drum against the particle size, the motion, and the run's time span.
Status CheckGeometryAndTime(const Scene& s) {
  const double d = s.particle_diameter;
  if (!(s.drum_diameter > 2 * d)) {
    return RangeError("drum.diameter", FormatNumber(s.drum_diameter),
                      "> 2 particles.diameter = " + FormatNumber(2 * d) + " m");
  }
  if (!(s.drum_length > d)) {
    return RangeError("drum.length", FormatNumber(s.drum_length),
                      "> particles.diameter = " + FormatNumber(d) + " m");
  }
  if (!(s.vibration_amplitude <= 0.5 * d)) {
    return RangeError("vibration.amplitude", FormatNumber(s.vibration_amplitude),
                      "[0, particles.diameter/2 = " + FormatNumber(0.5 * d) + "] m");
  }
  if (!(s.omega >= 0 && s.OmegaRpm() <= kMaxOmegaRpm + 1e-9)) {
    return RangeError("drum.omega_rpm", FormatNumber(s.OmegaRpm()), "[0, 120] rpm");
  }
  for (double g : {s.gravity.x, s.gravity.y, s.gravity.z}) {
    if (!(std::abs(g) <= 1000)) {
      return RangeError("gravity",
                        "[" + FormatNumber(s.gravity.x) + ", " + FormatNumber(s.gravity.y) + ", " +
                            FormatNumber(s.gravity.z) + "]",
                        "components in [-1000, 1000] m/s^2");
    }
  }
  if (!(s.duration > 0) && !(s.omega > 0)) {
    return Status::InvalidArgument(
        "time.duration: value 0 is not allowed when drum.omega_rpm is 0 (time.turns needs "
        "rotation); allowed (0, 1e6] s");
  }
  // The rotating phase derived from time.turns must be as bounded as time.duration
  // (a tiny Omega would otherwise give a run of thousands of years).
  constexpr double kMaxRunDuration = 1e6;  // s, the top of time.duration's range
  if (!(s.duration > 0) && !(s.RunDuration() <= kMaxRunDuration)) {
    return RangeError(
        "drum.omega_rpm", FormatNumber(s.OmegaRpm()),
        "0 or [60 time.turns / 1e6 s = " + FormatNumber(s.turns * 60.0 / kMaxRunDuration) +
            ", 120] rpm for time.turns = " + FormatNumber(s.turns) +
            ": the rotating phase would last " + FormatNumber(s.RunDuration()) +
            " s, allowed at most 1e6 s (or set time.duration)");
  }
  if (!(s.sample_interval >= s.dt)) {
    return RangeError("time.sample_interval", FormatNumber(s.sample_interval),
                      "[time.dt = " + FormatNumber(s.dt) + ", 1e4] s");
  }
  if (!(s.steady_window_end > s.steady_window_start)) {
    return RangeError(
        "analysis.steady_window_end", FormatNumber(s.steady_window_end),
        "(analysis.steady_window_start = " + FormatNumber(s.steady_window_start) + ", 1]");
  }
  return Status::Ok();
}

Status CheckStability(const Scene& s, const ContactParams& cp) {
  // Stability of the explicit integrator (docs/science.md section 3). The coefficients are
  // derived quantities: a tiny t_c overflows k_n = m_eff (pi^2 + ln^2 e)/t_c^2, and
  // an infinite k_n would make dt_critical NaN, which must not pass.
  for (const ContactCoefficients* c : {&cp.pair, &cp.wall}) {
    const char* kind = c == &cp.pair ? "particle-particle" : "particle-wall";
    for (double v : {c->k_n, c->eta_n, c->k_t, c->eta_t, c->k_r, c->eta_r}) {
      if (!std::isfinite(v)) {
        return RangeError("contact.collision_time", FormatNumber(s.collision_time),
                          "(0, 1] s with finite contact coefficients; it gives the " +
                              std::string(kind) + " k_n = " + FormatNumber(c->k_n) +
                              " N/m, eta_n = " + FormatNumber(c->eta_n) +
                              " N s/m (k_n = m_eff (pi^2 + ln^2 e)/t_c^2)");
      }
    }
  }
  if (!(cp.dt_critical > 0 && std::isfinite(cp.dt_critical))) {
    return RangeError("contact.collision_time", FormatNumber(s.collision_time),
                      "(0, 1] s with a finite positive stability limit; it gives dt_critical = " +
                          FormatNumber(cp.dt_critical) + " s");
  }
  if (!(s.dt <= cp.dt_critical)) {
    return RangeError("time.dt", FormatNumber(s.dt),
                      "(0, " + FormatNumber(cp.dt_critical) +
                          "] s: the stability limit of a dense bed, set by the " +
                          cp.limiting_mode +
                          " contact (dt/t_c = " + FormatNumber(s.dt / s.collision_time) +
                          ", limit " + FormatNumber(cp.dt_critical / s.collision_time) + " t_c)");
  }
  return Status::Ok();
}

Status CheckStepCounts(const Scene& s, const ContactParams& cp) {
  // Step counts: each interval / dt must be a finite count the engine can hold
  // (a denormal dt makes duration/dt infinite, and llround of that is 1 step).
  const double run_steps = s.RunDuration() / s.dt;
  if (!(run_steps <= kMaxStepCount)) {
    return RangeError("time.dt", FormatNumber(s.dt),
                      "[rotating phase / 1e15 = " + FormatNumber(s.RunDuration() / kMaxStepCount) +
                          ", " + FormatNumber(std::min(cp.dt_critical, 1e-2)) +
                          "] s: the rotating phase of " + FormatNumber(s.RunDuration()) +
                          " s would take " + FormatNumber(run_steps) + " steps (at most 1e15)");
  }
  if (!(s.sample_interval / s.dt <= kMaxStepCount)) {
    return RangeError("time.sample_interval", FormatNumber(s.sample_interval),
                      "[time.dt = " + FormatNumber(s.dt) + ", min(1e4, 1e15 time.dt = " +
                          FormatNumber(kMaxStepCount * s.dt) + ")] s");
  }
  if (s.snapshot_interval != 0 &&
      !(s.snapshot_interval >= s.dt && s.snapshot_interval / s.dt <= kMaxStepCount)) {
    return RangeError("output.snapshot_interval", FormatNumber(s.snapshot_interval),
                      "0 or [time.dt = " + FormatNumber(s.dt) + ", min(1e6, 1e15 time.dt = " +
                          FormatNumber(kMaxStepCount * s.dt) + ")] s");
  }
  if (s.explicit_particles.empty()) {
    // Settling steps, its energy checks every 0.01 s and from 0.05 s (engine/filling.cc).
    const double settle_steps = std::max(s.settle_max_time, 0.05) / s.dt;
    if (!(settle_steps <= kMaxStepCount)) {
      return RangeError("time.dt", FormatNumber(s.dt),
                        "[max(filling.settle_max_time, 0.05 s) / 1e15 = " +
                            FormatNumber(std::max(s.settle_max_time, 0.05) / kMaxStepCount) +
                            ", 0.01] s for a filled bed: settling would take " +
                            FormatNumber(settle_steps) + " steps (at most 1e15)");
    }
  }
  if (!((s.vibration_floor_transient + s.vibration_floor_time) / s.dt <= kMaxStepCount)) {
    return RangeError(
        "analysis.vibration_floor_time", FormatNumber(s.vibration_floor_time),
        "[0, 1e15 time.dt - analysis.vibration_floor_transient] s: the vibration floor probe would "
        "take " +
            FormatNumber((s.vibration_floor_transient + s.vibration_floor_time) / s.dt) + " steps");
  }
  if (s.vibration_amplitude > 0 && !(s.vibration_frequency * s.dt <= 0.05)) {
    return RangeError("vibration.frequency", FormatNumber(s.vibration_frequency),
                      "[0, 0.05/time.dt = " + FormatNumber(0.05 / s.dt) +
                          "] Hz (at least 20 steps per vibration period)");
  }
  return Status::Ok();
}

// A random fill the insertion can make; explicit particles inside the drum.
Status CheckFilling(const Scene& s) {
  const double d = s.particle_diameter;
  const double drum_volume =
      std::numbers::pi * 0.25 * s.drum_diameter * s.drum_diameter * s.drum_length;
  const double particle_volume = std::numbers::pi * d * d * d / 6.0;
  if (s.explicit_particles.empty()) {
    const double fill = s.particle_count * particle_volume / drum_volume;
    if (!(fill <= kMaxFillFraction)) {
      return RangeError("particles.count", std::to_string(s.particle_count),
                        "[1, " +
                            std::to_string(static_cast<int64_t>(kMaxFillFraction * drum_volume /
                                                                particle_volume)) +
                            "] for this drum (fill fraction " + FormatNumber(fill) + " > " +
                            FormatNumber(kMaxFillFraction) + ")");
    }
  }
  // Explicit particles: inside the drum and not overlapping (refused, pair named).
  const double r = s.ParticleRadius();
  const double R = 0.5 * s.drum_diameter, half_l = 0.5 * s.drum_length;
  const auto& ps = s.explicit_particles;
  // Overlaps up to 5% of d are accepted as pre-loaded contacts (a settled or
  // flowing bed from particles.csv has up to about 2%); larger are refused.
  const double tolerance = kMaxExplicitOverlapFraction * d;
  for (size_t i = 0; i < ps.size(); ++i) {
    const Vec3 p = ps[i].position;
    const double rho = std::sqrt(p.y * p.y + p.z * p.z);
    if (!(rho + r <= R + tolerance && std::abs(p.x) + r <= half_l + tolerance)) {
      return Status::InvalidArgument(
          "particles.explicit[" + std::to_string(i) + "].position: [" + FormatNumber(p.x) + ", " +
          FormatNumber(p.y) + ", " + FormatNumber(p.z) +
          "] m puts the particle outside the drum; allowed "
          "sqrt(y^2+z^2) <= drum.diameter/2 - r and |x| <= drum.length/2 - r (to within 5% of d)");
    }
  }
  return Status::Ok();
}

}  // namespace

Status ValidateScene(const Scene& s) {
  DRUM_RETURN_IF_ERROR(CheckNumberRanges(s));
  DRUM_RETURN_IF_ERROR(CheckGeometryAndTime(s));
  const ContactParams cp = DeriveContactParams(s);
  DRUM_RETURN_IF_ERROR(CheckStability(s, cp));
  DRUM_RETURN_IF_ERROR(CheckStepCounts(s, cp));
  DRUM_RETURN_IF_ERROR(CheckFilling(s));
  return CheckExplicitOverlaps(s);
}

}  // namespace drum::engine
