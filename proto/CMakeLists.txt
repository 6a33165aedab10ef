# The gRPC API (package i2p.v1) and its conversions to the core types, shared by the server, the client and
# the benchmark's minimal server. Generated code lands in the build tree.
add_library(i2p_api
  i2p/v1/registration.proto
  grpc/health/v1/health.proto
  src/convert.cpp
  src/limits.cpp)
add_library(i2p::api ALIAS i2p_api)
protobuf_generate(TARGET i2p_api LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
protobuf_generate(TARGET i2p_api LANGUAGE grpc
  GENERATE_EXTENSIONS .grpc.pb.h .grpc.pb.cc
  PLUGIN "protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin>"
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR} PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(i2p_api SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(i2p_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(i2p_api PUBLIC protobuf::libprotobuf gRPC::grpc++ i2p::data PRIVATE PkgConfig::xxhash)
# Generated sources are not held to the project's warnings; convert.cpp is.
set_source_files_properties(src/convert.cpp src/limits.cpp PROPERTIES COMPILE_OPTIONS
  "-Wall;-Wextra;-Wpedantic;-Wshadow;-Wconversion;-Wno-sign-conversion;$<$<BOOL:${I2P_WERROR}>:-Werror>")
