# i2p-client: health, info, register (with overlays), bench (load tests).
add_library(i2p_client src/client.cpp src/request_files.cpp)
add_library(i2p::client ALIAS i2p_client)
target_include_directories(i2p_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(i2p_client PUBLIC i2p::api PRIVATE i2p::eval ${OpenCV_LIBS} ${PCL_LIBRARIES}
                                  nlohmann_json::nlohmann_json Threads::Threads)
target_include_directories(i2p_client SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(i2p_client PRIVATE ${PCL_DEFINITIONS})
i2p_target_warnings(i2p_client)

add_executable(i2p-client main.cpp)
target_link_libraries(i2p-client PRIVATE i2p::client i2p::eval CLI11::CLI11 nlohmann_json::nlohmann_json)
i2p_target_warnings(i2p-client)
