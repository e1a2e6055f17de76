# storage_tests: the run store against real temporary SQLite files.
add_executable(storage_tests
  crash_test.cc
  database_test.cc
  migrations_test.cc
  run_store_test.cc
  samples_test.cc
)
target_link_libraries(storage_tests PRIVATE drum_storage GTest::gtest_main)
drum_warnings(storage_tests)
gtest_discover_tests(storage_tests DISCOVERY_TIMEOUT 30)
