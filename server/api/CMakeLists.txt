# drum_server_api: the gRPC reactors of drum.v1.DrumService (drum_service_impl.h,
# watch_reactor.h) and the health service (health_service.h). May use records,
# guard, exec, sweep.
add_library(drum_server_api STATIC
  drum_service_impl.cc
  watch_reactor.cc
  health_service.cc
)
target_link_libraries(drum_server_api
  PUBLIC drum_server_records drum_server_guard drum_server_exec drum_server_sweep
  PRIVATE spdlog::spdlog Threads::Threads)
drum_warnings(drum_server_api)
