#include "client/sweep_view.h"

#include <limits>

namespace drum::client {

std::string ForcingName(const drum::v1::Sweep& s, int index) {
  if (index >= 0 && index < s.forcings_size() && !s.forcings(index).label().empty()) {
    return s.forcings(index).label();
  }
  std::string name = "#";  // (not "#" + ...: GCC 12 warns a false -Wrestrict there)
  name += std::to_string(index);
  return name;
}

double AmplitudeUm(const drum::v1::Sweep& s, int index) {
  return index >= 0 && index < s.forcings_size() ? s.forcings(index).amplitude() * 1e6
                                                 : std::numeric_limits<double>::quiet_NaN();
}

analysis::HingeFit ToHingeFit(const drum::v1::OmegaCFit& f) {
  analysis::HingeFit h;
  switch (f.outcome()) {
    case drum::v1::HINGE_OUTCOME_TRANSITION:
      h.outcome = analysis::HingeOutcome::kTransition;
      break;
    case drum::v1::HINGE_OUTCOME_CONTINUOUS_EVERYWHERE:
      h.outcome = analysis::HingeOutcome::kContinuousEverywhere;
      break;
    case drum::v1::HINGE_OUTCOME_DISCRETE_EVERYWHERE:
      h.outcome = analysis::HingeOutcome::kDiscreteEverywhere;
      break;
    default:
      h.outcome = analysis::HingeOutcome::kInsufficientData;
  }
  h.n = f.n_points();
  h.omega_c = f.omega_c();
  h.c = f.c();
  h.a = f.a();
  h.sse = f.sse();
  h.omega_c_stderr = f.omega_c_stderr();
  h.interval_low = f.interval_low();
  h.interval_high = f.interval_high();
  h.interval_low_bounded = f.interval_low_bounded();
  h.interval_high_bounded = f.interval_high_bounded();
  h.x_min = f.omega_min();
  h.x_max = f.omega_max();
  return h;
}

}  // namespace drum::client
