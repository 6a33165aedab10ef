# The service layer and the i2p-server program. Units without gRPC types: admission, auth, batcher (header),
# depth cache, prior resolver, request preparation, response, the pipeline (server.cpp); the gRPC front end
# (grpc_frontend.cpp) owns the ports, credentials and reactors.
add_library(i2p_service
  src/admission.cpp
  src/auth.cpp
  src/depth_cache.cpp
  src/grpc_frontend.cpp
  src/metrics.cpp
  src/prior_resolver.cpp
  src/redis_store.cpp
  src/request_prep.cpp
  src/response.cpp
  src/server.cpp
  src/server_options.cpp)
add_library(i2p::service ALIAS i2p_service)
target_include_directories(i2p_service PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(i2p_service
  PUBLIC i2p::api i2p::engines prometheus-cpp::core
  PRIVATE gRPC::grpc++_reflection spdlog::spdlog Threads::Threads PkgConfig::hiredis OpenSSL::Crypto)
target_compile_definitions(i2p_service PRIVATE I2P_VERSION="${I2P_VERSION_STRING}")
i2p_target_warnings(i2p_service)

# The command line and config file (also fuzzed: tests/fuzz).
add_library(i2p_server_cli src/command_line.cpp)
add_library(i2p::server_cli ALIAS i2p_server_cli)
target_link_libraries(i2p_server_cli PUBLIC i2p::service PRIVATE CLI11::CLI11)
i2p_target_warnings(i2p_server_cli)

add_executable(i2p-server main.cpp)
target_link_libraries(i2p-server PRIVATE i2p::server_cli prometheus-cpp::pull spdlog::spdlog)
i2p_target_warnings(i2p-server)
