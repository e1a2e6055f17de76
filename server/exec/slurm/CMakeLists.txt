# drum_server_slurm: the Slurm executor (slurm_executor.h) and Slurm's tools as
# child processes (slurm_cli.h). May use exec and what exec may use.
add_library(drum_server_slurm STATIC
  slurm_cli.cc
  slurm_executor.cc
)
target_link_libraries(drum_server_slurm
  PUBLIC drum_server_exec
  PRIVATE spdlog::spdlog Threads::Threads)
drum_warnings(drum_server_slurm)
