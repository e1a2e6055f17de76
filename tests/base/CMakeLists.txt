# base_tests: the shared vocabulary (base/), in process.
add_executable(base_tests
  nearest_name_test.cc
)
target_include_directories(base_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(base_tests PRIVATE drum_base GTest::gtest_main)
drum_warnings(base_tests)
gtest_discover_tests(base_tests DISCOVERY_TIMEOUT 30)
