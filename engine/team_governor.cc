#include "engine/team_governor.h"

#include <algorithm>

namespace drum::engine {

void TeamGovernor::StepTook(double seconds) {
  sum_ += seconds;
  if (++steps_ < kEpochSteps) return;
  const double mean = sum_ / steps_;
  steps_ = 0;
  sum_ = 0;
  EndEpoch(mean);
}

void TeamGovernor::EndEpoch(double mean) {
  last_[alone_ ? 1 : 0] = mean;
  ++(alone_ ? alone_epochs_ : team_epochs_);
  if (exploring_) {
    // Both ways measured within two epochs: keep the faster.
    exploring_ = false;
    const bool was_alone = prefer_alone_;
    prefer_alone_ = !(last_[0] < kTeamMargin * last_[1]);
    const double ratio = std::min(last_[0], last_[1]) / std::max(last_[0], last_[1]);
    if (prefer_alone_ == was_alone && ratio < kWideMargin) {
      explore_every_ = std::min(2 * explore_every_, kMaxExploreEvery);
    } else {
      explore_every_ = kMinExploreEvery;
    }
    epochs_to_explore_ = explore_every_;
    alone_ = prefer_alone_;
    return;
  }
  if (--epochs_to_explore_ > 0) return;
  exploring_ = true;
  alone_ = !prefer_alone_;
}

}  // namespace drum::engine
