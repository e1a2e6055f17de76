# drum_server_sweep: sweep specs (sweep_spec.h), the coordinator and its fits
# (sweep_coordinator.h, sweep_fits.h), sweeps as messages (sweep_conversion.h) and
# sweep watches (sweep_watch_hub.h). May use exec, records, engine/analysis, and guard
# for the stream quota a watch holds.
add_library(drum_server_sweep STATIC
  sweep_spec.cc
  sweep_coordinator.cc
  sweep_fits.cc
  sweep_conversion.cc
  sweep_watch_hub.cc
)
target_link_libraries(drum_server_sweep
  PUBLIC drum_base drum_server_records drum_server_guard drum_convert drum_storage
         drum_engine drum_analysis gRPC::grpc++ nlohmann_json::nlohmann_json
  PRIVATE spdlog::spdlog Threads::Threads)
drum_warnings(drum_server_sweep)
