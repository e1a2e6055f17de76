#include "engine/contact_probe.h"

#include <algorithm>

#include "engine/simulation.h"

namespace drum::engine {

PairImpact MeasureHeadOnPairImpact(const Scene& base, double speed, double phase) {
  Scene s = base;
  s.gravity = {0, 0, 0};
  s.omega = 0;
  s.vibration_amplitude = 0;
  s.sliding_friction_particle = s.sliding_friction_wall = 0;
  s.rolling_friction_particle = s.rolling_friction_wall = 0;
  s.explicit_particles.clear();
  s.reorder_interval = 0;  // positions() below is read in SetState order
  const double d = s.particle_diameter;
  // The surfaces close at 2 * speed: they touch (3 + phase) steps in.
  const double gap = 2 * speed * s.dt * (3 + phase);
  Simulation sim(s);
  sim.SetState({{{0, 0.5 * (d + gap), 0}, {0, -speed, 0}, {}},
                {{0, -0.5 * (d + gap), 0}, {0, speed, 0}, {}}});
  PairImpact impact;
  bool touched = false;
  int64_t steps_in_contact = 0;
  // Generous budget: a contact lasts t_c / dt steps (<= a few thousand).
  for (int step = 0; step < 10000000; ++step) {
    if (!sim.Step().ok()) break;
    const std::vector<Vec3>& x = sim.positions();
    if (Norm(x[0] - x[1]) < d) {
      touched = true;
      ++steps_in_contact;
    } else if (touched) {
      std::vector<ParticleState> st = sim.State();
      impact.completed = true;
      impact.restitution = (st[0].velocity.y - st[1].velocity.y) / (2 * speed);
      impact.duration = steps_in_contact * s.dt;
      break;
    }
  }
  return impact;
}

PhaseAveragedRestitution MeasurePhaseAveragedRestitution(const Scene& scene, double speed,
                                                         int phases) {
  PhaseAveragedRestitution out;
  out.min = 1e300;
  out.max = -1e300;
  double sum = 0;
  for (int k = 0; k < phases; ++k) {
    PairImpact c = MeasureHeadOnPairImpact(scene, speed, (k + 0.5) / phases);
    if (!c.completed) continue;
    sum += c.restitution;
    out.min = std::min(out.min, c.restitution);
    out.max = std::max(out.max, c.restitution);
    ++out.phases;
  }
  out.mean = out.phases > 0 ? sum / out.phases : 0;
  return out;
}

}  // namespace drum::engine
