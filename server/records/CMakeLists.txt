# drum_server_records: store rows -> drum.v1 messages (run_conversion.h), Status ->
# gRPC codes (grpc_status.h), run names (run_name.h) and run folders (run_files.h).
# May use base, storage, convert.
add_library(drum_server_records STATIC
  grpc_status.cc
  run_conversion.cc
  run_name.cc
  run_files.cc
)
target_link_libraries(drum_server_records
  PUBLIC drum_base drum_storage drum_convert gRPC::grpc++ nlohmann_json::nlohmann_json)
drum_warnings(drum_server_records)
