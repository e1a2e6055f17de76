add_executable(analysis_tests
  run_analysis_test.cc
  hinge_fit_test.cc
  selkov_model_test.cc
  model_fit_test.cc
  gap_minima_test.cc
  flow_onset_test.cc
  onset_refinement_test.cc
  stop_rule_test.cc
)
target_link_libraries(analysis_tests PRIVATE drum_analysis GTest::gtest_main)
drum_warnings(analysis_tests)
# The prefix lets `ctest -R analysis` select this suite.
gtest_discover_tests(analysis_tests TEST_PREFIX "analysis.")
