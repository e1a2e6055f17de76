# server_tests: unit tests of the service pieces (in-process) and integration
# tests against the real drumsimd binary (DRUMSIMD_PATH) and drumsim (DRUMSIM_PATH).
add_executable(server_tests
  guard/auth_test.cc
  daemon/bed_cache_determinism_test.cc
  daemon/daemon_config_test.cc
  daemon/daemon_integration_test.cc
  daemon/full_disk_test.cc
  records/grpc_status_test.cc
  api/malformed_request_test.cc
  exec/run_hub_test.cc
  exec/worker_pool_test.cc
  records/summary_conversion_test.cc
  exec/slurm/slurm_executor_test.cc
  sweep/sweep_coordinator_test.cc
  guard/stream_limits_test.cc
  sweep/sweep_integration_test.cc
  guard/limits_integration_test.cc
  guard/security_test.cc
  test_util.cc
  exec/worker_isolation_test.cc
)
target_include_directories(server_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(server_tests PRIVATE drum_server drum_client GTest::gtest_main Threads::Threads)
target_compile_definitions(server_tests PRIVATE
  DRUM_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  DRUMSIMD_PATH="$<TARGET_FILE:drumsimd>"
  DRUMSIM_PATH="$<TARGET_FILE:drumsim>")
add_dependencies(server_tests drumsimd drumsim)
drum_warnings(server_tests)
# Generous per test: on a loaded 2-core machine a sweep test takes minutes; only
# a hang should reach it.
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 600)

# slurm_tests: drumsimd --executor slurm against a real Slurm (the tools on
# PATH; ci/slurm-single-node.sh up). They skip without sbatch. Label: slurm.
add_executable(slurm_tests exec/slurm/slurm_integration_test.cc test_util.cc)
target_include_directories(slurm_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(slurm_tests PRIVATE drum_server drum_client GTest::gtest_main Threads::Threads)
target_compile_definitions(slurm_tests PRIVATE
  DRUMSIMD_PATH="$<TARGET_FILE:drumsimd>"
  DRUMSIM_PATH="$<TARGET_FILE:drumsim>")
add_dependencies(slurm_tests drumsimd drumsim)
drum_warnings(slurm_tests)
gtest_discover_tests(slurm_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 300 LABELS slurm)

# docs/service.md names every flag of drumsimd --help (ci/check-docs-cli.sh).
add_test(NAME DocsListEveryDaemonFlag
         COMMAND sh ${CMAKE_SOURCE_DIR}/ci/check-docs-cli.sh $<TARGET_FILE:drumsimd>)
# The checker of the sweep demo's record in docs/reproduction.md, on outputs made
# from that record (seconds; running the demo itself is ci/check-demo-docs.sh).
add_test(NAME DemoDocsCheckerSelfTest
         COMMAND bash ${CMAKE_SOURCE_DIR}/ci/check-demo-docs.sh --self-test
                 ${CMAKE_SOURCE_DIR}/docs/reproduction.md)
# The systemd unit's confinement score (docs/security.md); skips (77) only
# where systemd cannot exist.
add_test(NAME systemd_unit_security
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/daemon/systemd_unit_test.sh
          ${CMAKE_SOURCE_DIR}/deploy/drumsimd.service 2.5)
set_tests_properties(systemd_unit_security PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60)
# metrics_tests: drumsimd --metrics-listen against the real binary, promtool and a
# real Prometheus (Debian's prometheus package, deploy/install-deps.sh). Label: metrics.
add_executable(metrics_tests metrics/metrics_test.cc test_util.cc)
target_include_directories(metrics_tests PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(metrics_tests PRIVATE drum_server drum_client PkgConfig::HTTPLIB
                      nlohmann_json::nlohmann_json GTest::gtest_main Threads::Threads)
target_compile_definitions(metrics_tests PRIVATE DRUMSIMD_PATH="$<TARGET_FILE:drumsimd>")
add_dependencies(metrics_tests drumsimd)
drum_warnings(metrics_tests)
gtest_discover_tests(metrics_tests DISCOVERY_TIMEOUT 30 PROPERTIES TIMEOUT 300 LABELS metrics)
