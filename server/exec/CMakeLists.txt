# drum_server_exec: the executor interface (run_executor.h), run attempts, the run
# hub, the local pool of worker processes and the worker sessions they talk
# through; Slurm in slurm/. May use records, storage, convert, metrics.
add_library(drum_server_exec STATIC
  run_attempt.cc
  run_hub.cc
  worker_pool.cc
  worker_process.cc
  worker_service.cc
  worker_session.cc
)
target_link_libraries(drum_server_exec
  PUBLIC drum_base drum_server_records drum_storage drum_convert drum_server_metrics
         drum_engine gRPC::grpc++
  PRIVATE spdlog::spdlog Threads::Threads)
drum_warnings(drum_server_exec)

add_subdirectory(slurm)
