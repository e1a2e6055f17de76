# client_tests: the drumsim binary's analysis commands end to end (DRUMSIM_PATH).
add_executable(client_tests analysis_cli_test.cc)
target_link_libraries(client_tests PRIVATE GTest::gtest_main)
target_compile_definitions(client_tests PRIVATE DRUMSIM_PATH="$<TARGET_FILE:drumsim>")
add_dependencies(client_tests drumsim)
drum_warnings(client_tests)
gtest_discover_tests(client_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 120)
