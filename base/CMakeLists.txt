# drum_base: the shared vocabulary of every module, header-only: Status / StatusOr
# (base/status.h), Mutex / MutexLock with abseil's thread annotations (base/mutex.h)
# and the "did you mean" edit distance (base/nearest_name.h).
add_library(drum_base INTERFACE)
target_include_directories(drum_base INTERFACE ${CMAKE_SOURCE_DIR})
