// The study's forcings: docs/science.md section 1, Table 2 (set, f, A). The
// paper preset's sweep (server/sweep/sweep_spec.cc) and the model fit to onsets
// (`drumsim plot critical --sweep ... --fit`, which reports its rms at these
// forcings only) read this one table.
#ifndef DRUM_ENGINE_ANALYSIS_STUDY_FORCINGS_H_
#define DRUM_ENGINE_ANALYSIS_STUDY_FORCINGS_H_

#include <array>
#include <cmath>

namespace drum::analysis {

struct StudyForcing {
  const char* label;
  double frequency_hz;
  double amplitude_um;
};

inline constexpr std::array<StudyForcing, 11> kStudyForcings = {{{"a", 120, 0},
                                                                 {"b", 240, 0.208},
                                                                 {"c", 120, 0.277},
                                                                 {"d", 120, 0.333},
                                                                 {"e", 240, 0.416},
                                                                 {"f", 120, 0.555},
                                                                 {"g", 120, 0.714},
                                                                 {"h", 120, 0.833},
                                                                 {"i", 120, 1.166},
                                                                 {"j", 120, 1.416},
                                                                 {"k", 120, 1.666}}};

// The study's forcing at (A, f), or nullptr (h+ = 1.0 um at 120 Hz is none of
// them). A matches within 1e-3 um, f within 1e-6 Hz; at A = 0 any f matches a.
inline const StudyForcing* FindStudyForcing(double amplitude_um, double frequency_hz) {
  for (const StudyForcing& s : kStudyForcings) {
    if (std::abs(s.amplitude_um - amplitude_um) > 1e-3) continue;
    if (s.amplitude_um == 0 || std::abs(s.frequency_hz - frequency_hz) <= 1e-6) return &s;
  }
  return nullptr;
}

}  // namespace drum::analysis

#endif  // DRUM_ENGINE_ANALYSIS_STUDY_FORCINGS_H_
