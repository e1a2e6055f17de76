# convert_tests: engine values <-> drum.v1 messages (convert/), in process.
add_executable(convert_tests
  sample_conversion_test.cc
  scene_conversion_test.cc
)
target_include_directories(convert_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(convert_tests PRIVATE drum_convert GTest::gtest_main)
drum_warnings(convert_tests)
gtest_discover_tests(convert_tests DISCOVERY_TIMEOUT 30)
