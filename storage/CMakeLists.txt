# drum_storage: the SQLite result store of drumsimd (runs/queue, samples, sweeps, fits).
add_library(drum_storage STATIC
  database.cc
  migrations.cc
  run_store.cc
  run_store_rows.cc
  sample_store.cc
  sweep_store.cc
  fit_store.cc
  store_lock.cc
  statement.cc
)
target_include_directories(drum_storage PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_storage
  PUBLIC drum_base SQLite::SQLite3 nlohmann_json::nlohmann_json Threads::Threads
)
drum_warnings(drum_storage)
