# client_tests: the drumsim binary's analysis commands end to end (DRUMSIM_PATH).
add_executable(client_tests analysis_cli_test.cc)
target_include_directories(client_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(client_tests PRIVATE nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(client_tests PRIVATE DRUMSIM_PATH="$<TARGET_FILE:drumsim>")
add_dependencies(client_tests drumsim)
drum_warnings(client_tests)
gtest_discover_tests(client_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 120)

# cli_tests: the drumsim binary against a real drumsimd (DRUMSIMD_PATH): the
# behaviours docs/cli.md promises. Shares the daemon child process of
# tests/server/test_util.h.
add_executable(cli_tests cli_test.cc ${CMAKE_SOURCE_DIR}/tests/server/test_util.cc)
target_include_directories(cli_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(cli_tests PRIVATE drum_client nlohmann_json::nlohmann_json GTest::gtest_main)
target_compile_definitions(cli_tests PRIVATE
  DRUMSIMD_PATH="$<TARGET_FILE:drumsimd>"
  DRUMSIM_PATH="$<TARGET_FILE:drumsim>")
add_dependencies(cli_tests drumsimd drumsim)
drum_warnings(cli_tests)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 120)

# InstallTest: cmake --install into a temp prefix, then the installed binaries.
add_test(NAME InstallTest.InstallsBinariesDocsAndExampleConfig
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${CMAKE_BINARY_DIR})
set_tests_properties(InstallTest.InstallsBinariesDocsAndExampleConfig PROPERTIES TIMEOUT 120)
