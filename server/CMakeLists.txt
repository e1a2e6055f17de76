# drum_server: the service library (everything of drumsimd but main), and drumsimd.
add_library(drum_server STATIC
  daemon.cc
  auth.cc
  daemon_config.cc
  daemon_limits.cc
  grpc_status.cc
  health_service.cc
  run_conversion.cc
  run_name.cc
  run_hub.cc
  simulation_service.cc
  stream_quota.cc
  sweep_conversion.cc
  sweep_coordinator.cc
  sweep_fits.cc
  sweep_spec.cc
  slurm_cli.cc
  slurm_executor.cc
  sweep_watch.cc
  watch_reactor.cc
  request_status_interceptor.cc
  request_log_interceptor.cc
  run_attempt.cc
  run_files.cc
  worker_main.cc
  worker_pool.cc
  worker_process.cc
  worker_service.cc
  worker_session.cc
  metrics.cc
)
target_include_directories(drum_server PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_server
  PUBLIC drum_base drum_proto drum_convert drum_storage drum_engine drum_analysis gRPC::grpc++ nlohmann_json::nlohmann_json
  PRIVATE gRPC::grpc++_reflection spdlog::spdlog CLI11::CLI11 Threads::Threads OpenSSL::Crypto
          PkgConfig::HTTPLIB)
drum_warnings(drum_server)

add_executable(drumsimd main.cc)
target_link_libraries(drumsimd PRIVATE drum_server)
drum_warnings(drumsimd)
install(TARGETS drumsimd RUNTIME DESTINATION bin)
