# The browser tests of `drumsim monitor` (docs/monitor.md): Debian's chromium
# driven by playwright-core from ${DRUM_WEB_DEPS} (deploy/install-deps.sh), one
# CTest test per case, label `browser`; skipped (exit 77) without them, which
# .ci/run refuses. Screenshots: <build>/browser-screenshots/.
find_program(DRUM_NODE node)
if(DRUM_NODE)
  foreach(case runs sweep reader tabs)
    add_test(NAME MonitorBrowserTest.${case}
             COMMAND ${DRUM_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/monitor_browser_test.mjs ${case})
    set_tests_properties(MonitorBrowserTest.${case} PROPERTIES
      LABELS browser TIMEOUT 1500 SKIP_RETURN_CODE 77
      ENVIRONMENT "DRUMSIM_PATH=$<TARGET_FILE:drumsim>;DRUMSIMD_PATH=$<TARGET_FILE:drumsimd>;DRUMSIM_WEB_DEPS=${DRUM_WEB_DEPS};DRUMSIM_BROWSER_OUT=${CMAKE_BINARY_DIR}/browser-screenshots")
  endforeach()
endif()
