// Sample: one row of a run's time series, and its field table: the one list
// of a sample's fields (name, unit, member, how the engine computes it, CSV
// precision) that every writer and reader of samples walks: the run driver's
// interval means and its checkpoint, the store's columns, binds and reads
// (storage/run_store.cc), the proto conversion by field name
// (convert/sample_conversion.cc), the daemon's replay check
// (server/exec/run_attempt.cc), the CSV writer and the piped watch printer
// (client/sample_csv.cc). Adding an observable is one member and one row
// here, one proto field of the same name in drum.v1.Sample and one storage
// migration adding the column.
//
// NaN means "absent": a field a record from before it existed does not have
// (NULL in the store, unset `optional` in the proto, an empty CSV cell).
#ifndef DRUM_ENGINE_SAMPLE_H_
#define DRUM_ENGINE_SAMPLE_H_

#include <array>
#include <cstdint>
#include <limits>
#include <string_view>

namespace drum::engine {

inline constexpr double kAbsent = std::numeric_limits<double>::quiet_NaN();

struct Sample {
  int64_t index = 0;                       // 0, 1, 2, ... within the rotating phase
  double time = 0;                         // s since the end of settling; end of the interval
  int64_t step = 0;                        // step count since the end of settling, end of interval
  double kinetic_translational = 0;        // J, sum 1/2 m v^2 (the study's K)
  double kinetic_rotational = 0;           // J, sum 1/2 I w^2
  double kinetic_rigid = 0;                // J, 1/2 Omega^2 sum m r_perp^2
  double potential = 0;                    // J, -sum m g.x (zero at the drum axis)
  double com_x = 0, com_y = 0, com_z = 0;  // m, centre of mass
  // degrees: the tilt of the bed's free surface in the y-z plane, from the principal
  // axes of the particles' cross-section (instantaneous, at the interval's end).
  double surface_angle = 0;
  // J: energy stored in every spring at the interval's end (instantaneous): normal
  // 1/2 k_n delta^2, sliding 1/2 k_t |xi|^2 and rolling 1/2 k_r |xi_r|^2, over pair
  // and wall contacts (MercuryDPM's .ene "elastic" column). Absent before schema 5.
  double elastic_energy = kAbsent;
  // 1: mean coordination number at the interval's end, 2 (pair contacts) / N (each
  // pair contact counted for both grains). Absent before schema 5.
  double contacts_per_particle = kAbsent;
  // 1: wall contacts (cylinder and both caps) / N at the interval's end. Absent
  // before schema 5.
  double wall_contacts_per_particle = kAbsent;
};

// How the run driver fills a field.
enum class SampleKind {
  kKey,    // the sample's index (the store's key column `idx`)
  kClock,  // time or step at the interval's end
  kMean,   // the mean over the steps of the interval (the vibration must not alias)
  kEnd,    // instantaneous, at the interval's end (computed only at sampling time)
};

// One field of Sample. Exactly one of int_member / double_member is set.
struct SampleField {
  std::string_view name;  // CSV header, store column (but `idx` for kKey), proto field name
  std::string_view unit;  // SI unit; "1" for counts and ratios
  SampleKind kind;
  int64_t Sample::*int_member;
  double Sample::*double_member;
  int csv_digits;  // significant digits in CSV and watch lines (0: an integer)

  bool is_integer() const { return int_member != nullptr; }
  // The value as a double (integers are exact below 2^53).
  double Get(const Sample& s) const {
    return is_integer() ? static_cast<double>(s.*int_member) : s.*double_member;
  }
};

// 17 significant digits: every double prints and parses back bit for bit.
inline constexpr int kSampleDigits = 17;

// The field table, in column order (CSV, store, watch lines).
inline constexpr std::array<SampleField, 14> kSampleFields = {{
    {"index", "1", SampleKind::kKey, &Sample::index, nullptr, 0},
    {"time", "s", SampleKind::kClock, nullptr, &Sample::time, kSampleDigits},
    {"step", "1", SampleKind::kClock, &Sample::step, nullptr, 0},
    {"kinetic_translational", "J", SampleKind::kMean, nullptr, &Sample::kinetic_translational,
     kSampleDigits},
    {"kinetic_rotational", "J", SampleKind::kMean, nullptr, &Sample::kinetic_rotational,
     kSampleDigits},
    {"kinetic_rigid", "J", SampleKind::kMean, nullptr, &Sample::kinetic_rigid, kSampleDigits},
    {"potential", "J", SampleKind::kMean, nullptr, &Sample::potential, kSampleDigits},
    {"com_x", "m", SampleKind::kMean, nullptr, &Sample::com_x, kSampleDigits},
    {"com_y", "m", SampleKind::kMean, nullptr, &Sample::com_y, kSampleDigits},
    {"com_z", "m", SampleKind::kMean, nullptr, &Sample::com_z, kSampleDigits},
    {"surface_angle", "deg", SampleKind::kEnd, nullptr, &Sample::surface_angle, kSampleDigits},
    {"elastic_energy", "J", SampleKind::kEnd, nullptr, &Sample::elastic_energy, kSampleDigits},
    {"contacts_per_particle", "1", SampleKind::kEnd, nullptr, &Sample::contacts_per_particle,
     kSampleDigits},
    {"wall_contacts_per_particle", "1", SampleKind::kEnd, nullptr,
     &Sample::wall_contacts_per_particle, kSampleDigits},
}};

// Every field equal, NaN equal to NaN (absent equals absent); bit patterns of
// other values compare as doubles (so 0 == -0).
inline bool SameSample(const Sample& a, const Sample& b) {
  for (const SampleField& f : kSampleFields) {
    if (f.is_integer()) {
      if (a.*f.int_member != b.*f.int_member) return false;
    } else {
      const double x = a.*f.double_member, y = b.*f.double_member;
      if (!(x == y || (x != x && y != y))) return false;
    }
  }
  return true;
}

}  // namespace drum::engine

#endif  // DRUM_ENGINE_SAMPLE_H_
