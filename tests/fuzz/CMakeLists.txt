# libFuzzer targets (make fuzz): built only in the fuzz tree (I2P_FUZZ=ON, clang, -fsanitize=fuzzer-no-link
# plus ASan and UBSan on every library; each target links -fsanitize=fuzzer). tools/fuzz.sh runs them.
function(i2p_fuzz_target name)
  add_executable(${name} ${name}.cpp ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE i2p::api)  # fuzz_common.hpp: the limits
endfunction()

i2p_fuzz_target(fuzz_npy)
target_link_libraries(fuzz_npy PRIVATE i2p::data)
# The server's request preparation and prior resolution, compiled in with the API layer (not the whole
# service: no engines, no gRPC server, so the targets stay small and fast).
set(I2P_FUZZ_SERVER_INCLUDES ${CMAKE_SOURCE_DIR}/server/include ${CMAKE_SOURCE_DIR}/core/engines/include)
set(I2P_FUZZ_PRIOR_SOURCES ${CMAKE_SOURCE_DIR}/server/src/request_prep.cpp ${CMAKE_SOURCE_DIR}/server/src/prior_resolver.cpp
    ${CMAKE_SOURCE_DIR}/server/src/depth_cache.cpp)
foreach(target fuzz_register_request fuzz_put_prior)
  i2p_fuzz_target(${target} ${I2P_FUZZ_PRIOR_SOURCES})
  target_link_libraries(${target} PRIVATE i2p::api spdlog::spdlog)
  target_include_directories(${target} PRIVATE ${I2P_FUZZ_SERVER_INCLUDES})
endforeach()
i2p_fuzz_target(fuzz_image)
target_link_libraries(fuzz_image PRIVATE i2p::api)
i2p_fuzz_target(fuzz_kitti_calib)
target_link_libraries(fuzz_kitti_calib PRIVATE i2p::data)
i2p_fuzz_target(fuzz_velodyne)
target_link_libraries(fuzz_velodyne PRIVATE i2p::api)
i2p_fuzz_target(fuzz_server_config ${CMAKE_SOURCE_DIR}/server/src/command_line.cpp
                ${CMAKE_SOURCE_DIR}/server/src/server_options.cpp)
target_link_libraries(fuzz_server_config PRIVATE i2p::data i2p::model CLI11::CLI11 prometheus-cpp::core)
target_include_directories(fuzz_server_config PRIVATE ${I2P_FUZZ_SERVER_INCLUDES})
# The model's configuration text is plain C++ (no LibTorch): its source is compiled in directly.
i2p_fuzz_target(fuzz_model_config ${CMAKE_SOURCE_DIR}/core/model/src/config.cpp)
target_link_libraries(fuzz_model_config PRIVATE i2p::model)

# The seed corpus writer (an ordinary program, not a fuzzer).
add_executable(fuzz_make_seeds make_seeds.cpp ${CMAKE_SOURCE_DIR}/core/model/src/config.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE i2p::api i2p::model)
target_include_directories(fuzz_make_seeds PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
