# drum_server_daemon: flags and the option table (daemon_config.h), the request
# limits (daemon_limits.h), recovery, wiring and drain (daemon.h). May use every
# server room.
add_library(drum_server_daemon STATIC
  daemon.cc
  daemon_config.cc
  daemon_setup.cc
  daemon_limits.cc
)
target_link_libraries(drum_server_daemon
  PUBLIC drum_server_api drum_server_exec drum_server_slurm drum_server_sweep drum_server_guard
         drum_server_records drum_server_metrics drum_server_worker
  PRIVATE gRPC::grpc++_reflection spdlog::spdlog CLI11::CLI11 Threads::Threads)
drum_warnings(drum_server_daemon)
