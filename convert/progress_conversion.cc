#include "convert/progress_conversion.h"

namespace drum {

drum::v1::RunProgress ProgressToProto(const engine::Progress& p) {
  drum::v1::RunProgress out;
  out.set_phase(p.phase != nullptr ? p.phase : "");
  out.set_sim_time(p.sim_time);
  out.set_end_time(p.end_time);
  out.set_step(p.step);
  out.set_steps_per_second(p.steps_per_second);
  out.set_eta_seconds(p.eta_seconds);
  return out;
}

engine::Progress ProgressFromProto(const drum::v1::RunProgress& m) {
  engine::Progress p;
  p.phase = m.phase() == "settling" ? "settling" : m.phase() == "running" ? "running" : "";
  p.sim_time = m.sim_time();
  p.end_time = m.end_time();
  p.step = m.step();
  p.steps_per_second = m.steps_per_second();
  p.eta_seconds = m.eta_seconds();
  return p;
}

}  // namespace drum
