# drumsim: the one command-line tool (docs/cli.md). Subcommands are registered by
#   run_commands.cc       (local engine: run, scene, bench)      -- engine owners
#   response_commands.cc  (vibration-response)                   -- engine owners
#   model_commands.cc     (model simulate|critical|fit)          -- analysis owners
#   fit_commands.cc       (fit: the hinge fit of a CSV)          -- analysis owners
#   plot_commands.cc      (plot kt|hinge|critical|model|run|sweep) -- analysis owners
#   service_commands.cc   (submit, watch, get, list, cancel, wait, export) -- service owners
#   sweep_commands.cc     (sweep submit|get|list|watch|cancel|refit) -- service owners
#   analyze_commands.cc   (analyze: a run's samples again, decided stops replayed)
#   token_commands.cc     (token create)                         -- service owners
# and their shared pieces: cli_errors (the error format, exit codes), table_output
# (-o formats), run_view and sweep_view (how runs and sweeps are shown),
# analysis_cli (the analysis commands' helpers), csv_table (the CSV reader),
# kt_plot and fit_plots (the drawings, via gnuplot_plot), sample_csv, scene_input,
# service_cli.h.
# The gRPC client library drum_client is defined below by the service owners.
add_executable(drumsim main.cc cli_errors.cc table_output.cc run_commands.cc scene_input.cc
               analysis_cli.cc csv_table.cc model_commands.cc fit_commands.cc plot_commands.cc
               kt_plot.cc fit_plots.cc gnuplot_plot.cc sample_csv.cc length_units.cc live_view.cc run_view.cc
               service_commands.cc sweep_commands.cc sweep_view.cc token_commands.cc
               response_commands.cc bench_price.cc analyze_commands.cc
               bench_precision.cc)
target_include_directories(drumsim PRIVATE ${CMAKE_SOURCE_DIR})
target_link_libraries(drumsim PRIVATE drum_engine drum_analysis drum_client drum_convert CLI11::CLI11
                      nlohmann_json::nlohmann_json OpenSSL::Crypto)
drum_warnings(drumsim)

# drum_client: the blocking gRPC client of drumsimd (service owners); used by the
# service subcommands above and by tests/server. Needs only drum_proto (and the
# header-only base/status.h).
add_library(drum_client STATIC drum_client.cc)
target_include_directories(drum_client PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_client PUBLIC drum_base drum_proto gRPC::grpc++)
drum_warnings(drum_client)

# `drumsim monitor` (docs/monitor.md): cpp-httplib from Debian, and the page's
# assets built in: client/monitor_web/ plus uPlot from <build>/web-deps (npm,
# deploy/install-deps.sh). Without uPlot the page still loads and says so.
set(DRUM_WEB_DEPS "${CMAKE_BINARY_DIR}/web-deps" CACHE PATH
    "npm folder holding node_modules/uplot (deploy/install-deps.sh)")
set(_uplot_js "${DRUM_WEB_DEPS}/node_modules/uplot/dist/uPlot.iife.min.js")
set(_uplot_css "${DRUM_WEB_DEPS}/node_modules/uplot/dist/uPlot.min.css")
if(NOT EXISTS "${_uplot_js}")
  message(WARNING "uPlot not found in ${DRUM_WEB_DEPS} (run deploy/install-deps.sh): "
                  "drumsim monitor's page will have no charts")
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/uplot-missing.js"
       "window.uPlotMissing = 'uPlot was not installed when drumsim was built (deploy/install-deps.sh)';\n")
  file(WRITE "${CMAKE_CURRENT_BINARY_DIR}/uplot-missing.css" "\n")
  set(_uplot_js "${CMAKE_CURRENT_BINARY_DIR}/uplot-missing.js")
  set(_uplot_css "${CMAKE_CURRENT_BINARY_DIR}/uplot-missing.css")
endif()
set(_web "${CMAKE_CURRENT_SOURCE_DIR}/monitor_web")
set(_asset_files ${_web}/index.html ${_web}/app.js ${_web}/style.css ${_uplot_js} ${_uplot_css})
set(_asset_names index.html app.js style.css uPlot.iife.min.js uPlot.min.css)
string(REPLACE ";" "|" _asset_files_arg "${_asset_files}")
string(REPLACE ";" "|" _asset_names_arg "${_asset_names}")
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/monitor_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/monitor_assets.cc
          "-DFILES=${_asset_files_arg}" "-DNAMES=${_asset_names_arg}"
          -P ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${_asset_files} ${CMAKE_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the monitor web assets" VERBATIM)
target_sources(drumsim PRIVATE monitor_commands.cc monitor_server.cc monitor_feed.cc
               ${CMAKE_CURRENT_BINARY_DIR}/monitor_assets.cc)
target_link_libraries(drumsim PRIVATE PkgConfig::HTTPLIB)
