#include "convert/work_assignment.h"

namespace drum::server {

drum::v1::WorkAssignment MakeWorkAssignment(const std::string& scene_json,
                                            const std::string& bed_cache_dir,
                                            const std::string& snapshot_dir,
                                            const std::string& particles_path,
                                            const std::string& checkpoint_path,
                                            double checkpoint_interval, double progress_interval,
                                            const std::optional<engine::CostLimits>& cost_limits) {
  drum::v1::WorkAssignment a;
  a.set_scene_json(scene_json);
  a.set_bed_cache_dir(bed_cache_dir);
  a.set_snapshot_dir(snapshot_dir);
  a.set_particles_path(particles_path);
  a.set_checkpoint_path(checkpoint_path);
  a.set_checkpoint_interval(checkpoint_interval);
  a.set_progress_interval(progress_interval);
  a.set_batch_samples(1);  // live: each sample reaches the watchers at once
  if (cost_limits) {
    drum::v1::CostLimits* m = a.mutable_cost_limits();
    m->set_max_particle_steps(cost_limits->max_particle_steps);
    m->set_max_samples(cost_limits->max_samples);
    m->set_max_snapshots(cost_limits->max_snapshots);
    m->set_max_grid_bytes(cost_limits->max_grid_bytes);
    m->set_max_explicit_particles(cost_limits->max_explicit_particles);
    m->set_max_json_depth(cost_limits->max_json_depth);
  }
  return a;
}

std::optional<engine::CostLimits> CostLimitsOf(const drum::v1::WorkAssignment& assignment) {
  if (!assignment.has_cost_limits()) return std::nullopt;
  const drum::v1::CostLimits& m = assignment.cost_limits();
  engine::CostLimits c;
  c.max_particle_steps = m.max_particle_steps();
  c.max_samples = m.max_samples();
  c.max_snapshots = m.max_snapshots();
  c.max_grid_bytes = m.max_grid_bytes();
  c.max_explicit_particles = m.max_explicit_particles();
  c.max_json_depth = m.max_json_depth();
  return c;
}

}  // namespace drum::server
