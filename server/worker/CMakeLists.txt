# drum_server_worker: the `drumsimd worker` process (worker_main.h): fetch the
# scene over drum.v1.WorkerService, run the engine, stream back. May use engine,
# convert, proto; never storage.
add_library(drum_server_worker STATIC worker_main.cc)
target_link_libraries(drum_server_worker
  PUBLIC drum_base drum_convert drum_engine drum_proto gRPC::grpc++
  PRIVATE CLI11::CLI11 Threads::Threads)
drum_warnings(drum_server_worker)
