cmake_minimum_required(VERSION 3.25)
project(drumsim VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(DRUM_WARNINGS_AS_ERRORS "Treat compiler warnings as errors" OFF)
# The engine's instruction-set level. The same binary gives the same bits on
# every CPU that can run it (no runtime dispatch), so results, reused runs and
# checkpoints agree between machines running one build; -march=native would
# make them depend on the CPU of the machine that built it. The default is a
# fixed, named level: x86-64-v4 (AVX-512 F/BW/CD/DQ/VL) when the build machine
# has it, else x86-64-v3 (AVX2 + FMA). The pair kernel needs AVX-512's masked
# gathers to vectorise well, so v3 and the baseline run it markedly slower
# (docs/performance.md, "Instruction-set level"). For a cluster of mixed nodes build with
# -DDRUM_ISA=x86-64-v3 once and run that binary everywhere. The level is part
# of the build version that summaries record.
set(DRUM_ISA_DEFAULT x86-64-v3)
if(EXISTS /proc/cpuinfo)
  file(STRINGS /proc/cpuinfo DRUM_CPU_FLAGS REGEX "^flags" LIMIT_COUNT 1)
  set(DRUM_HAS_V4 TRUE)
  foreach(flag avx512f avx512bw avx512cd avx512dq avx512vl)
    if(NOT DRUM_CPU_FLAGS MATCHES " ${flag}( |$)")
      set(DRUM_HAS_V4 FALSE)
    endif()
  endforeach()
  if(DRUM_HAS_V4)
    set(DRUM_ISA_DEFAULT x86-64-v4)
  endif()
endif()
set(DRUM_ISA "${DRUM_ISA_DEFAULT}" CACHE STRING "engine -march level: x86-64, x86-64-v2, x86-64-v3, x86-64-v4 or native")
message(STATUS "drumsim engine instruction-set level: ${DRUM_ISA}")
set_property(CACHE DRUM_ISA PROPERTY STRINGS x86-64 x86-64-v2 x86-64-v3 x86-64-v4 native)
option(DRUM_BUILD_TESTS "Build the GoogleTest suites" ON)

find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(SQLite3 REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
# HTTP(S) for drumsim monitor and drumsimd --metrics-listen (Debian's libcpp-httplib-dev).
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)
find_package(OpenSSL REQUIRED)  # SHA-256 of bearer tokens (server/guard/auth.cc, drumsim token create)

# Warnings for our own targets (not for generated code).
function(drum_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -pedantic)
  if(DRUM_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# The build version stamped into run summaries: generated/drum_build_version.h,
# refreshed on every build (cmake/write_version.cmake), so an incremental build
# never carries a stale commit.
set(DRUM_VERSION_HEADER ${CMAKE_BINARY_DIR}/generated/drum_build_version.h)
set(DRUM_VERSION_ARGS -DSRC=${CMAKE_SOURCE_DIR} -DOUT=${DRUM_VERSION_HEADER}
    -DPROJECT_VERSION=${PROJECT_VERSION} -DISA=${DRUM_ISA} -P ${CMAKE_SOURCE_DIR}/cmake/write_version.cmake)
execute_process(COMMAND ${CMAKE_COMMAND} ${DRUM_VERSION_ARGS})
add_custom_target(drum_version COMMAND ${CMAKE_COMMAND} ${DRUM_VERSION_ARGS}
                  BYPRODUCTS ${DRUM_VERSION_HEADER}
                  COMMENT "build version" VERBATIM)

# Dependencies point one way: engine <- storage <- server; client needs proto.
foreach(module base engine proto convert storage server client bench)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${module}/CMakeLists.txt)
    add_subdirectory(${module})
  endif()
endforeach()
if(DRUM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# `cmake --install BUILD [--prefix /usr/local]`: both binaries, the docs that
# deploy/drumsimd.service names (and the rest of docs/), the unit and the example
# config. The unit expects /usr/local/bin/drumsimd and reads
# /etc/drumsim/drumsimd.toml (copy the example there; the install never writes /etc).
install(TARGETS drumsim RUNTIME DESTINATION bin)
file(GLOB DRUM_DOCS ${CMAKE_SOURCE_DIR}/docs/*.md)
install(FILES ${DRUM_DOCS} ${CMAKE_SOURCE_DIR}/README.md ${CMAKE_SOURCE_DIR}/ARCHITECTURE.md
        DESTINATION share/doc/drumsim)
install(FILES ${CMAKE_SOURCE_DIR}/deploy/drumsimd.example.toml ${CMAKE_SOURCE_DIR}/deploy/drumsimd.service
        DESTINATION share/doc/drumsim/examples)
