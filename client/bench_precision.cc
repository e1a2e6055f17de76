// The mixed-precision rows (client/bench_precision.h). Four tables, each
// double against mixed in the same invocation:
//   1. restitution of a head-on pair by contact phase (t_c/50), with the closed form;
//   2. a settled bed in a resting drum for drift_time seconds: the kinetic energy
//      left, its largest value after the first second (creep) and the drift of the
//      potential energy, per grain in m g d;
//   3. Delta K_min of `seeds` independently filled beds, each run in both
//      precisions from the same settled bed: the mixed-double difference per
//      seed against the spread between seeds and against the chaos floor (the
//      double run again with one grain moved by 1e-9 d: single runs are chaotic);
//   4. the stability hard cases: a dense bed at 0.95, 3 and 4 times the dt bound
//      (the largest K over 0.5 s against K_rigid), the fastest drum (120 rpm),
//      and a grain fired through the wall (the run must fail with a reason).
#include "client/bench_precision.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <vector>

#include "engine/contact_params.h"
#include "engine/contact_probe.h"
#include "engine/run_scene.h"
#include "engine/simulation.h"

namespace drum::client {

namespace {

using engine::Precision;

constexpr Precision kBoth[] = {Precision::kDouble, Precision::kMixed};

const char* Name(Precision p) { return p == Precision::kDouble ? "double" : "mixed"; }

engine::Scene With(engine::Scene s, Precision p) {
  s.precision = p;
  return s;
}

double Mgd(const engine::Scene& s) {
  return s.ParticleMass() * engine::Norm(s.gravity) * s.particle_diameter;
}

// Seconds of CPU time of this thread since `start`.
double CpuSince(std::clock_t start) {
  return static_cast<double>(std::clock() - start) / CLOCKS_PER_SEC;
}

void RestitutionRows(const engine::Scene& drum) {
  engine::Scene s;  // the paper's contact law, two free grains (contact_probe.h)
  s.collision_time = drum.collision_time;
  s.restitution = drum.restitution;
  s.dt = drum.collision_time / 50;
  std::printf(
      "\n1. Restitution of a head-on pair at dt = t_c/50, 0.1 m/s each, by contact phase "
      "(exact %.4f)\n\n",
      s.restitution);
  std::printf("| contact phase | double | mixed | mixed - double |\n|---|---|---|---|\n");
  double worst = 0, sum_d = 0, sum_m = 0;
  const int phases = 16;
  for (int k = 0; k < phases; ++k) {
    const double phase = (k + 0.5) / phases;
    const engine::PairImpact a = engine::MeasureHeadOnPairImpact(s, 0.1, phase);
    const engine::PairImpact b =
        engine::MeasureHeadOnPairImpact(With(s, Precision::kMixed), 0.1, phase);
    sum_d += a.restitution;
    sum_m += b.restitution;
    worst = std::max(worst, std::fabs(b.restitution - a.restitution));
    if (k % 2 == 0) {
      std::printf("| %.4f | %.7f | %.7f | %+.2e |\n", phase, a.restitution, b.restitution,
                  b.restitution - a.restitution);
    }
  }
  std::printf("| mean of %d phases | %.7f | %.7f | %+.2e (largest %.2e) |\n", phases,
              sum_d / phases, sum_m / phases, (sum_m - sum_d) / phases, worst);
}

int DriftRows(const engine::Scene& drum, const PrecisionStudyArgs& args) {
  std::printf(
      "\n2. A settled bed of %lld grains in a resting drum for %.3g s (per grain, m g d)\n\n",
      static_cast<long long>(drum.ParticleCount()), args.drift_time);
  std::printf(
      "| precision | K at the end | largest K after 1 s | K at 1 s | potential drift | "
      "CPU s |\n|---|---|---|---|---|---|\n");
  for (Precision p : kBoth) {
    engine::Scene s = With(drum, p);
    s.omega = 0;
    s.vibration_amplitude = 0;
    s.duration = args.drift_time;
    s.sample_interval = 0.05;
    engine::RunOptions opts;
    opts.bed_cache_dir = args.bed_cache;
    const std::clock_t c0 = std::clock();
    const engine::RunOutcome out = engine::RunScene(s, opts, {});
    if (!out.status.ok()) {
      std::printf("| %s | run failed: %s | | | | |\n", Name(p), out.status.ToString().c_str());
      continue;
    }
    const double per = Mgd(s) * static_cast<double>(s.ParticleCount());
    double k_one = 0, k_max = 0;
    for (const engine::Sample& smp : out.samples) {
      const double k = smp.kinetic_translational + smp.kinetic_rotational;
      if (smp.time < 1.0) continue;
      if (k_one == 0) k_one = k;
      k_max = std::max(k_max, k);
    }
    const engine::Sample& last = out.samples.back();
    std::printf("| %s | %.3g | %.3g | %.3g | %+.3g | %.1f |\n", Name(p),
                (last.kinetic_translational + last.kinetic_rotational) / per, k_max / per,
                k_one / per, (last.potential - out.samples.front().potential) / per, CpuSince(c0));
    std::fflush(stdout);
  }
  return 0;
}

int SeedRows(const engine::Scene& drum, const PrecisionStudyArgs& args) {
  std::printf(
      "\n3. Delta K_min (%s) of %d independently filled beds, each run in both precisions "
      "from its settled bed, and in double with one grain moved by 1e-9 d (the chaos "
      "floor: a flowing bed amplifies any perturbation; m g d)\n\n",
      drum.delta_k_min_definition.c_str(), args.seeds);
  std::printf(
      "| seed | double | mixed | mixed - double | double, one grain moved 1e-9 d | "
      "moved - double | CPU s double | CPU s mixed |\n|---|---|---|---|---|---|---|---|\n");
  std::vector<double> dbl, diff, chaos;
  const double mgd = Mgd(drum);
  for (int k = 0; k < args.seeds; ++k) {
    engine::Scene s = drum;
    s.seed = drum.seed + static_cast<uint64_t>(k);
    engine::RunOptions opts;
    opts.bed_cache_dir = args.bed_cache;
    StatusOr<std::vector<engine::ParticleState>> bed = engine::SettledBed(s, opts);
    if (!bed.ok()) {
      std::printf("| %llu | settling failed | | | | | | |\n",
                  static_cast<unsigned long long>(s.seed));
      continue;
    }
    double value[3] = {0, 0, 0}, cpu[3] = {0, 0, 0};
    bool ok = true;
    for (int m = 0; m < 3; ++m) {
      engine::Scene run = With(s, m == 1 ? Precision::kMixed : Precision::kDouble);
      if (m == 2) {  // the same bed, one grain moved: explicit particles
        for (const engine::ParticleState& p : *bed)
          run.explicit_particles.push_back({p.position, p.velocity, p.angular_velocity});
        run.explicit_particles[0].position.x += 1e-9 * run.particle_diameter;
      }
      const std::clock_t c0 = std::clock();
      const engine::RunOutcome out = engine::RunScene(run, opts, {});
      cpu[m] = CpuSince(c0);
      ok &= out.status.ok() && out.summary.delta_k_min_valid;
      value[m] = out.summary.delta_k_min / mgd;
    }
    if (!ok) {
      std::printf("| %llu | a run failed | | | | | | |\n", static_cast<unsigned long long>(s.seed));
      continue;
    }
    dbl.push_back(value[0]);
    diff.push_back(value[1] - value[0]);
    chaos.push_back(value[2] - value[0]);
    std::printf("| %llu | %.3f | %.3f | %+.3f | %.3f | %+.3f | %.1f | %.1f |\n",
                static_cast<unsigned long long>(s.seed), value[0], value[1], value[1] - value[0],
                value[2], value[2] - value[0], cpu[0], cpu[1]);
    std::fflush(stdout);
  }
  if (dbl.size() >= 2) {
    double mean = 0, abs_diff = 0, abs_chaos = 0;
    for (double v : dbl) mean += v / dbl.size();
    double var = 0;
    for (double v : dbl) var += (v - mean) * (v - mean) / (dbl.size() - 1);
    for (double d : diff) abs_diff += std::fabs(d) / diff.size();
    for (double d : chaos) abs_chaos += std::fabs(d) / chaos.size();
    std::printf(
        "\nspread between seeds (sample std of double): %.3f m g d; mean |mixed - double|: "
        "%.3f m g d (%.2f of the spread); mean |moved - double| (chaos floor): %.3f m g d\n",
        std::sqrt(var), abs_diff, abs_diff / std::max(std::sqrt(var), 1e-300), abs_chaos);
  }
  return 0;
}

// The largest translational K over 0.5 s of `bed` stepped unvalidated at
// factor x the dense-bed dt bound; +inf when the step reports divergence.
double MaxKinetic(const engine::Scene& base, const std::vector<engine::ParticleState>& bed,
                  double factor) {
  engine::Scene q = base;
  q.dt = factor * engine::DeriveContactParams(base).dt_critical;
  engine::Simulation sim(q);
  sim.SetState(bed);
  double k_max = 0;
  for (int i = 0; i < static_cast<int>(0.5 / q.dt); ++i) {
    if (!sim.Step().ok()) return std::numeric_limits<double>::infinity();
    if (i % 50 == 0) k_max = std::max(k_max, sim.ComputeEnergies().kinetic_translational);
  }
  return k_max;
}

void HardCaseRows() {
  // bed_test.cc's SmallDrum: 300 paper grains in a 20 x 5 mm drum at 2 rpm.
  engine::Scene s;
  s.particle_count = 300;
  s.drum_diameter = 20e-3;
  s.drum_length = 5e-3;
  s.omega = 2 * std::numbers::pi * 2.0 / 60.0;
  s.vibration_amplitude = 0;
  s.duration = 0.2;
  s.sample_interval = 0.01;
  s.settle_kinetic_per_particle = 1e-5;
  const engine::RunOutcome settled = engine::RunScene(s, {}, {});
  std::printf("\n4. Stability hard cases (300-grain bed at 2 rpm; dt bound %.3g s)\n\n",
              engine::DeriveContactParams(s).dt_critical);
  if (!settled.status.ok()) {
    std::printf("settling failed: %s\n", settled.status.ToString().c_str());
    return;
  }
  const double k_rigid = settled.samples.back().kinetic_rigid;
  std::printf("| case | double | mixed |\n|---|---|---|\n");
  for (double factor : {0.95, 3.0, 4.0}) {
    double v[2];
    for (int m = 0; m < 2; ++m) v[m] = MaxKinetic(With(s, kBoth[m]), settled.final_state, factor);
    std::printf("| dt = %.2f x bound, largest K / K_rigid over 0.5 s | %.3g | %.3g |\n", factor,
                v[0] / k_rigid, v[1] / k_rigid);
    std::fflush(stdout);
  }
  {
    std::string out[2];
    for (int m = 0; m < 2; ++m) {
      engine::Scene f = With(s, kBoth[m]);
      f.omega = 2 * std::numbers::pi * 120.0 / 60.0;
      f.vibration_amplitude = 1.7e-6;
      f.duration = 0.3;
      const engine::RunOutcome r = engine::RunScene(f, {}, {});
      bool inside = r.status.ok();
      for (const auto& p : r.final_state) {
        inside &= std::hypot(p.position.y, p.position.z) < 0.5 * f.drum_diameter;
      }
      out[m] = inside ? "stays inside" : "FAILED: " + r.status.ToString();
    }
    std::printf("| 120 rpm, A = 1.7 um, 0.3 s | %s | %s |\n", out[0].c_str(), out[1].c_str());
  }
  {
    std::string out[2];
    for (int m = 0; m < 2; ++m) {
      // Two grains at 1000 m/s head-on with a soft contact: they pass through
      // each other and one leaves the drum.
      engine::Scene f;
      f.precision = kBoth[m];
      f.gravity = {0, 0, 0};
      f.omega = 0;
      f.vibration_amplitude = 0;
      f.collision_time = 5e-3;
      f.dt = 1e-4;
      f.duration = 0.01;
      f.sample_interval = 1e-3;
      f.explicit_particles = {{{0, 0.0, 0}, {0, 1000, 0}, {}}, {{0, 0.0011, 0}, {0, -1000, 0}, {}}};
      const engine::RunOutcome r = engine::RunScene(f, {}, {});
      out[m] = r.status.ok() ? "ran on (no failure)"
                             : std::string(r.status.code() == StatusCode::kDiverged ? "DIVERGED, "
                                                                                    : "failed, ") +
                                   std::to_string(r.samples.size()) + " samples";
    }
    std::printf("| two grains at 1000 m/s through each other | %s | %s |\n", out[0].c_str(),
                out[1].c_str());
  }
}

}  // namespace

int RunPrecisionStudy(const engine::Scene& scene, const PrecisionStudyArgs& args) {
  std::printf("numerics.precision: mixed against double (the reference), dt = %g s\n", scene.dt);
  std::fflush(stdout);
  RestitutionRows(scene);
  DriftRows(scene, args);
  SeedRows(scene, args);
  HardCaseRows();
  return 0;
}

}  // namespace drum::client
