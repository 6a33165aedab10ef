# The serving-overhead baseline: a minimal server with the same API that answers at once.
add_executable(i2p-null-server null_server.cpp)
target_link_libraries(i2p-null-server PRIVATE i2p::api CLI11::CLI11)
i2p_target_warnings(i2p-null-server)
