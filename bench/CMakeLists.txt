# Benchmarks print figures and never pass or fail on time.
#   bench/run-bench.sh          engine vs LIGGGHTS, second vCPU, O(N)
#   bench/run-service-bench.sh  daemon vs standalone engine, WatchRun fan-out
add_executable(drumsim-service-bench service_bench.cc)
target_include_directories(drumsim-service-bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(drumsim-service-bench PRIVATE drum_client CLI11::CLI11 Threads::Threads)
drum_warnings(drumsim-service-bench)
#   bench/run-slurm-bench.sh    one sweep through the local pool and through Slurm
add_executable(drumsim-sweep-bench sweep_bench.cc)
target_include_directories(drumsim-sweep-bench PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(drumsim-sweep-bench PRIVATE drum_client CLI11::CLI11 nlohmann_json::nlohmann_json Threads::Threads)
drum_warnings(drumsim-sweep-bench)
