add_library(i2p_tools_common INTERFACE)  # header-only helpers of the tools (tools/common/include)
target_include_directories(i2p_tools_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/common/include)

add_executable(i2p-eval eval/main.cpp)
target_link_libraries(i2p-eval PRIVATE i2p::eval i2p_tools_common CLI11::CLI11 spdlog::spdlog)
i2p_target_warnings(i2p-eval)

add_executable(i2p-synth synth/main.cpp)
target_link_libraries(i2p-synth PRIVATE i2p::synth CLI11::CLI11 Threads::Threads)
i2p_target_warnings(i2p-synth)

# The dashboard's panels drawn from a real Prometheus (the README's picture; no Grafana needed).
add_library(i2p_tools_http INTERFACE)  # header-only HTTP GET for talking to Prometheus (tools and tests)
target_include_directories(i2p_tools_http INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/common/include)
add_executable(i2p-promplot promplot/main.cpp)
target_link_libraries(i2p-promplot PRIVATE i2p_tools_http CLI11::CLI11 nlohmann_json::nlohmann_json ${OpenCV_LIBS})
i2p_target_warnings(i2p-promplot)

# Training of the DPA-I2P network (checkpoints for engine `dpa`).
if(I2P_WITH_MODEL)
  add_executable(i2p-train train/main.cpp)
  target_link_libraries(i2p-train PRIVATE i2p_tools_common i2p::eval i2p::model i2p::engines CLI11::CLI11 spdlog::spdlog ${OpenCV_LIBS})
  target_precompile_headers(i2p-train PRIVATE <torch/torch.h>)
  i2p_target_warnings(i2p-train)
endif()
