# drum_convert: engine values <-> drum.v1 messages. engine::Sample <-> drum.v1.Sample
# by field name (sample_conversion.h), engine::Progress <-> drum.v1.RunProgress
# (progress_conversion.h), the worker's assignment and its cost limits
# (work_assignment.h), engine::RunSummary -> drum.v1.RunSummary and its one JSON
# form (summary_conversion.h), the scene JSON <-> drum.v1.Scene (scene_conversion.h).
# For the worker, the daemon and the CLI; the engine needs no protobuf.
add_library(drum_convert STATIC
  sample_conversion.cc
  progress_conversion.cc
  summary_conversion.cc
  scene_conversion.cc
  work_assignment.cc
)
target_include_directories(drum_convert PUBLIC ${CMAKE_SOURCE_DIR})
target_link_libraries(drum_convert PUBLIC drum_base drum_engine drum_proto)
drum_warnings(drum_convert)
