# drum_engine: the DEM engine (Eigen only in analysis; no gRPC, SQLite or logging here).
add_subdirectory(analysis)

add_library(drum_engine STATIC
  scene.cc
  scene_keys.cc
  scene_json.cc
  scene_presets.cc
  scene_override.cc
  scene_validation.cc
  scene_overlaps.cc
  bounded_json.cc
  cost_limits.cc
  contact_params.cc
  contact_probe.cc
  checkpoint.cc
  neighbor_list.cc
  drum_walls.cc
  simulation.cc
  filling.cc
  run_scene.cc
  vibration_probe.cc
  vtk_writer.cc
  step_threads.cc
  team_governor.cc
  particle_csv.cc
)
target_include_directories(drum_engine PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_engine PUBLIC drum_base nlohmann_json::nlohmann_json drum_analysis
                      PRIVATE Threads::Threads)
# Only run_scene.cc includes the version header, so a new commit recompiles one file.
add_dependencies(drum_engine drum_version)
target_include_directories(drum_engine PRIVATE ${CMAKE_BINARY_DIR}/generated)
# -fno-math-errno lets GCC vectorise loops with sqrt (bench/peers/README.md).
target_compile_options(drum_engine PRIVATE -fno-math-errno)
# The level is fixed at build time (no runtime dispatch in our code), so one
# binary computes the same bits on every CPU that runs it; different levels
# (FMA contraction, vector widths) give different, equally valid trajectories.
target_compile_options(drum_engine PRIVATE -march=${DRUM_ISA})
drum_warnings(drum_engine)
