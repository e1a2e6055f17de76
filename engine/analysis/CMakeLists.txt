# drum_analysis: per-run analysis, the hinge fit, the self-oscillation model and its
# fit. Depends only on Eigen and the header-only base/status.h and engine/sample.h;
# drum_engine links it (never the other way round).
add_library(drum_analysis STATIC
  run_analysis.cc
  hinge_fit.cc
  selkov_model.cc
  model_fit.cc
  flow_onset.cc
  onset_refinement.cc
  stop_rule.cc
)
target_include_directories(drum_analysis PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_analysis PUBLIC drum_base Eigen3::Eigen)
drum_warnings(drum_analysis)
