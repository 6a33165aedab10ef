# The DPA-I2P network and i2p-model-bench alone, for a machine that has a CUDA LibTorch (e.g. PyTorch's wheel)
# and Eigen's headers but none of the project's other packages. Used by bench/gpu/run.sh.
cmake_minimum_required(VERSION 3.25)
project(i2p_gpu_bench LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
find_package(Torch REQUIRED)
set(EIGEN_INCLUDE_DIR "" CACHE PATH "Folder holding Eigen/Core")
set(root ${CMAKE_CURRENT_SOURCE_DIR}/../..)
add_executable(i2p-model-bench
  ${root}/bench/model_bench.cpp
  ${root}/core/geometry/src/pose.cpp
  ${root}/core/geometry/src/camera.cpp
  ${root}/core/model/src/config.cpp
  ${root}/core/model/src/point_ops.cpp
  ${root}/core/model/src/modules.cpp
  ${root}/core/model/src/backbones.cpp
  ${root}/core/model/src/network.cpp)
target_include_directories(i2p-model-bench PRIVATE ${root}/core/common/include ${root}/core/geometry/include
                                                   ${root}/core/model/include)
target_include_directories(i2p-model-bench SYSTEM PRIVATE ${EIGEN_INCLUDE_DIR})
option(I2P_WITH_CUDA "Concurrent CUDA streams and the allocator's peak (needs a CUDA LibTorch)" ON)
if(I2P_WITH_CUDA)
  target_compile_definitions(i2p-model-bench PRIVATE I2P_WITH_CUDA)
endif()
target_precompile_headers(i2p-model-bench PRIVATE <torch/torch.h>)
set_source_files_properties(${root}/core/geometry/src/pose.cpp ${root}/core/geometry/src/camera.cpp
                            ${root}/core/model/src/config.cpp ${root}/core/model/src/point_ops.cpp
                            PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
target_link_libraries(i2p-model-bench PRIVATE ${TORCH_LIBRARIES})
