// Reading a drum.v1.Sweep for display and plots (client/sweep_commands.cc,
// `plot sweep` in client/plot_commands.cc): a forcing's name and amplitude, and a
// stored Omega_c fit as the analysis struct the fit text and plots take.
#ifndef DRUM_CLIENT_SWEEP_VIEW_H_
#define DRUM_CLIENT_SWEEP_VIEW_H_

#include <string>

#include "drum/v1/drum_service.pb.h"
#include "engine/analysis/hinge_fit.h"

namespace drum::client {

// The forcing's label, else "#INDEX".
std::string ForcingName(const drum::v1::Sweep& s, int index);

// The forcing's amplitude in um (the API stores m); NaN for an index out of range.
double AmplitudeUm(const drum::v1::Sweep& s, int index);

// The stored fit as the analysis struct (for HingeText and the plots).
analysis::HingeFit ToHingeFit(const drum::v1::OmegaCFit& f);

}  // namespace drum::client

#endif  // DRUM_CLIENT_SWEEP_VIEW_H_
