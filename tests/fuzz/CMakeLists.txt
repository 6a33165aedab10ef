# libFuzzer targets (make fuzz): built only in the fuzz tree (I2P_FUZZ=ON, clang, -fsanitize=fuzzer-no-link
# plus ASan and UBSan on every library; each target links -fsanitize=fuzzer). tools/fuzz.sh runs them.
function(i2p_fuzz_target name)
  add_executable(${name} ${name}.cpp ${ARGN})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
endfunction()

i2p_fuzz_target(fuzz_npy)
target_link_libraries(fuzz_npy PRIVATE i2p::data)
i2p_fuzz_target(fuzz_register_request)
target_link_libraries(fuzz_register_request PRIVATE i2p::service)
i2p_fuzz_target(fuzz_put_prior)
target_link_libraries(fuzz_put_prior PRIVATE i2p::service)
i2p_fuzz_target(fuzz_image)
target_link_libraries(fuzz_image PRIVATE i2p::api)
i2p_fuzz_target(fuzz_kitti_calib)
target_link_libraries(fuzz_kitti_calib PRIVATE i2p::data)
i2p_fuzz_target(fuzz_velodyne)
target_link_libraries(fuzz_velodyne PRIVATE i2p::api)
i2p_fuzz_target(fuzz_server_config)
target_link_libraries(fuzz_server_config PRIVATE i2p::server_cli)
# The model's configuration text is plain C++ (no LibTorch): its source is compiled in directly.
i2p_fuzz_target(fuzz_model_config ${CMAKE_SOURCE_DIR}/core/model/src/config.cpp)
target_link_libraries(fuzz_model_config PRIVATE i2p::model)

# The seed corpus writer (an ordinary program, not a fuzzer).
add_executable(fuzz_make_seeds make_seeds.cpp ${CMAKE_SOURCE_DIR}/core/model/src/config.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE i2p::api i2p::model)
target_include_directories(fuzz_make_seeds PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
