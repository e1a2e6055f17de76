# drum_proto: the generated messages and gRPC stubs of drum.v1 (plus the standard
# grpc.health.v1 messages for the client's health probe). Static, no warnings
# (generated code); the server, the client and convert/ link it.
set(DRUM_PROTO_SRC_DIR ${CMAKE_CURRENT_SOURCE_DIR})
set(DRUM_PROTO_GEN_DIR ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${DRUM_PROTO_GEN_DIR})

set(DRUM_PROTO_FILES
  drum/v1/drum_service.proto
  drum/v1/worker_service.proto
  grpc/health/v1/health.proto
)

get_target_property(DRUM_GRPC_CPP_PLUGIN gRPC::grpc_cpp_plugin LOCATION)

set(DRUM_PROTO_GENERATED)
foreach(proto ${DRUM_PROTO_FILES})
  string(REGEX REPLACE "\\.proto$" "" stem ${proto})
  set(outputs
    ${DRUM_PROTO_GEN_DIR}/${stem}.pb.cc
    ${DRUM_PROTO_GEN_DIR}/${stem}.pb.h
    ${DRUM_PROTO_GEN_DIR}/${stem}.grpc.pb.cc
    ${DRUM_PROTO_GEN_DIR}/${stem}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND protobuf::protoc
      --proto_path=${DRUM_PROTO_SRC_DIR}
      --cpp_out=${DRUM_PROTO_GEN_DIR}
      --grpc_out=${DRUM_PROTO_GEN_DIR}
      --plugin=protoc-gen-grpc=${DRUM_GRPC_CPP_PLUGIN}
      ${DRUM_PROTO_SRC_DIR}/${proto}
    DEPENDS ${DRUM_PROTO_SRC_DIR}/${proto} protobuf::protoc
    COMMENT "protoc ${proto}"
    VERBATIM)
  list(APPEND DRUM_PROTO_GENERATED ${outputs})
endforeach()

add_library(drum_proto STATIC ${DRUM_PROTO_GENERATED})
target_include_directories(drum_proto PUBLIC ${DRUM_PROTO_GEN_DIR})
target_link_libraries(drum_proto PUBLIC gRPC::grpc++ protobuf::libprotobuf)
set_target_properties(drum_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
