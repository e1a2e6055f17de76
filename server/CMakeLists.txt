# The service, one static library per room (ARCHITECTURE.md "Rooms"); each links
# only the rooms it may use, and ci/check-rooms.sh checks the includes against
# the same table. drumsimd is main.cc over the daemon room.
foreach(room metrics records guard exec sweep api worker daemon)
  add_subdirectory(${room})
endforeach()

# drum_server: every room, for the tests.
add_library(drum_server INTERFACE)
target_link_libraries(drum_server INTERFACE drum_server_daemon)

add_executable(drumsimd main.cc)
target_link_libraries(drumsimd PRIVATE drum_server_daemon)
drum_warnings(drumsimd)
install(TARGETS drumsimd RUNTIME DESTINATION bin)
