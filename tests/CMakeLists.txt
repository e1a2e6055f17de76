include(GoogleTest)
find_package(GTest REQUIRED)
# Each suite lives in its own folder and registers its own binary.
foreach(suite engine analysis storage server client)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/CMakeLists.txt)
    add_subdirectory(${suite})
  endif()
endforeach()

# `cmake --install` into a scratch prefix: both binaries run (--version), and the
# docs the systemd unit names, the unit and the example config are in place.
add_test(NAME InstallLayout.BinariesDocsUnitAndExampleConfig
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/install_layout_test.sh ${CMAKE_BINARY_DIR}
                 ${CMAKE_CURRENT_BINARY_DIR}/install-prefix)
