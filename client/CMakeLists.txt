# drumsim: the one command-line tool. Subcommands are registered by
#   run_commands.cc       (local engine: run, scene, bench)      -- engine owners
#   analysis_commands.cc  (model, fit, plot)                     -- analysis owners
#   service_commands.cc   (submit, watch, get, list, cancel, export, sweep) -- service owners
# The gRPC client library drum_client is defined below by the service owners.
add_executable(drumsim main.cc run_commands.cc scene_input.cc analysis_commands.cc fit_plots.cc gnuplot_plot.cc
               sample_csv.cc service_commands.cc sweep_commands.cc token_commands.cc response_commands.cc
               bench_price.cc)
target_include_directories(drumsim PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(drumsim PRIVATE drum_engine drum_analysis drum_client drum_sample_conversion drum_summary_conversion CLI11::CLI11
                      nlohmann_json::nlohmann_json OpenSSL::Crypto)
drum_warnings(drumsim)

# drum_client: the blocking gRPC client of drumsimd (service owners); used by the
# service subcommands above and by tests/server. Needs only drum_proto (and the
# header-only engine/status.h).
add_library(drum_client STATIC drum_client.cc)
target_include_directories(drum_client PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_client PUBLIC drum_proto gRPC::grpc++)
drum_warnings(drum_client)
