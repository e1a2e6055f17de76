# storage_tests: the run store against real temporary SQLite files.
add_executable(storage_tests
  crash_test.cc
  database_test.cc
  migrations_test.cc
  run_store_test.cc
  hardening_test.cc
  samples_test.cc
)
target_link_libraries(storage_tests PRIVATE drum_storage GTest::gtest_main)
# The store fixture of each past schema version (fixtures/make_fixtures.py).
target_compile_definitions(storage_tests PRIVATE DRUM_STORAGE_FIXTURES="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")
drum_warnings(storage_tests)
gtest_discover_tests(storage_tests DISCOVERY_TIMEOUT 30)
