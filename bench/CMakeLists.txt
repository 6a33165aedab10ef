# The serving-overhead baseline: a minimal server with the same API that answers at once.
add_executable(i2p-null-server null_server.cpp)
target_link_libraries(i2p-null-server PRIVATE i2p::api CLI11::CLI11)
i2p_target_warnings(i2p-null-server)

# Size, latency and peak memory of the DPA-I2P network (LibTorch + Eigen only).
if(I2P_WITH_MODEL)
  add_executable(i2p-model-bench model_bench.cpp)
  target_link_libraries(i2p-model-bench PRIVATE i2p::model)
  target_precompile_headers(i2p-model-bench PRIVATE <torch/torch.h>)
  i2p_target_warnings(i2p-model-bench)
endif()
