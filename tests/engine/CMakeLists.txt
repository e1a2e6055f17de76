add_executable(engine_tests
  test_scenes.cc
  contact_test.cc
  friction_test.cc
  wall_motion_test.cc
  bed_test.cc
  scene_test.cc
  neighbor_list_test.cc
  checkpoint_test.cc
  observables_test.cc
  determinism_test.cc
  scene_limits_test.cc
  vibration_probe_test.cc
  options_test.cc
  vtk_writer_test.cc
  team_governor_test.cc
  threads_test.cc
  precision_test.cc
  reorder_test.cc
)
target_include_directories(engine_tests PRIVATE ${CMAKE_SOURCE_DIR})
# drum_convert: two tests read the summary in its stored JSON form.
target_link_libraries(engine_tests PRIVATE drum_engine drum_convert GTest::gtest_main)
# The determinism hash is recorded per instruction-set level.
target_compile_definitions(engine_tests PRIVATE DRUM_ENGINE_ISA="${DRUM_ISA}")
drum_warnings(engine_tests)
gtest_discover_tests(engine_tests DISCOVERY_TIMEOUT 60)
