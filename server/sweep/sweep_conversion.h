// The proto Sweep (drum.v1.Sweep and its points and fits) built from the store:
// the sweep record, its spec, its point runs and its stored fits.
//
// Thread-safety: LoadSweep only reads the store (safe from any thread); the
// conversions are pure.
#ifndef DRUM_SERVER_SWEEP_SWEEP_CONVERSION_H_
#define DRUM_SERVER_SWEEP_SWEEP_CONVERSION_H_

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "base/status.h"
#include "drum/v1/drum_service.pb.h"
#include "server/sweep/sweep_spec.h"
#include "storage/run_store.h"

namespace drum::server {

// The sweep with its points (from its runs, in point order) and fits. NOT_FOUND
// for an unknown id; DATA_LOSS if the stored spec is malformed.
StatusOr<drum::v1::Sweep> LoadSweep(storage::RunStore* store, const std::string& sweep_id);

// The same from records already read.
drum::v1::Sweep SweepToProto(const storage::SweepRecord& record, const SweepSpec& spec,
                             const std::vector<storage::RunRecord>& runs,
                             const std::vector<storage::FitRecord>& fits);

drum::v1::SweepPoint SweepPointToProto(const SweepSpec& spec, const storage::RunRecord& run);
// From the fits' result_json (sweep_fits.h); `updated_at` unix s.
drum::v1::OmegaCFit OmegaCFitToProto(const nlohmann::json& result, double updated_at);
drum::v1::ModelFit ModelFitToProto(const nlohmann::json& result, double updated_at);
drum::v1::OnsetFit OnsetFitToProto(const nlohmann::json& result, double updated_at);

}  // namespace drum::server

#endif  // DRUM_SERVER_SWEEP_SWEEP_CONVERSION_H_
