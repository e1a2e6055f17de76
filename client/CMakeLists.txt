# drumsim: the one command-line tool (local engine and analysis commands).
add_executable(drumsim main.cc run_commands.cc scene_input.cc analysis_commands.cc gnuplot_plot.cc service_commands.cc)
target_include_directories(drumsim PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(drumsim PRIVATE drum_engine drum_analysis CLI11::CLI11
                      nlohmann_json::nlohmann_json)
drum_warnings(drumsim)
