find_package(GTest REQUIRED)
include(GoogleTest)

add_library(i2p_test_support INTERFACE)
target_include_directories(i2p_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(i2p_test_support INTERFACE
  I2P_KITTI_ROOT="${I2P_KITTI_ROOT}"
  I2P_EVAL_BINARY="$<TARGET_FILE:i2p-eval>")

function(i2p_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE GTest::gtest_main GTest::gmock i2p_test_support)
  i2p_target_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS ${name})
endfunction()

i2p_test(test_geometry geometry_test.cpp)
target_link_libraries(test_geometry PRIVATE i2p::geometry)

i2p_test(test_data npy_test.cpp depth_prior_test.cpp point_cloud_test.cpp protocol_test.cpp)
target_link_libraries(test_data PRIVATE i2p::data ${OpenCV_LIBS})

i2p_test(test_kitti kitti_test.cpp)
target_link_libraries(test_kitti PRIVATE i2p::data ${OpenCV_LIBS})

i2p_test(test_prior_statistics simulated_prior_test.cpp)
target_link_libraries(test_prior_statistics PRIVATE i2p::engines i2p::synth)

i2p_test(test_eval eval_test.cpp)
target_link_libraries(test_eval PRIVATE i2p::eval nlohmann_json::nlohmann_json)
add_dependencies(test_eval i2p-eval)

i2p_test(test_nuscenes nuscenes_test.cpp)
target_link_libraries(test_nuscenes PRIVATE i2p::synth i2p::eval nlohmann_json::nlohmann_json)

i2p_test(test_synth synth_test.cpp scene_families_test.cpp named_enum_test.cpp hash_test.cpp)
target_link_libraries(test_synth PRIVATE i2p::synth i2p::eval)

i2p_test(test_geometric_engine geometric_engine_test.cpp stage_rescue_test.cpp axis_ambiguity_test.cpp
         facing_agreement_test.cpp engine_contract_test.cpp scanner_reach_test.cpp
         agreement_grid_test.cpp prior_coverage_test.cpp)
target_link_libraries(test_geometric_engine PRIVATE i2p::engines i2p::solvers i2p::synth i2p::eval)
# scanner_reach_test.cpp, facing_agreement_test.cpp and prior_coverage_test.cpp also test the engine's private
# units.
target_include_directories(test_geometric_engine PRIVATE ${CMAKE_SOURCE_DIR}/core/engines/src)

i2p_test(test_surface_lifting surface_lifting_test.cpp)
target_link_libraries(test_surface_lifting PRIVATE i2p::engines)

i2p_test(test_solvers solvers_test.cpp)
target_link_libraries(test_solvers PRIVATE i2p::solvers)

# The service's units without gRPC (batcher, admission gates, response, prior resolver).
i2p_test(test_service_units batcher_test.cpp service_units_test.cpp)
target_link_libraries(test_service_units PRIVATE i2p::service)

i2p_test(test_service service_test.cpp service_cache_test.cpp service_security_test.cpp service_protocol_test.cpp admission_test.cpp client_bench_test.cpp
                       client_request_test.cpp)
target_link_libraries(test_service PRIVATE i2p::service i2p::server_cli i2p::client i2p::eval i2p::synth)
target_compile_definitions(test_service PRIVATE I2P_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
# GCC 12 reports a false -Wrestrict inside std::string's operator+ at -O3 (GCC bug 105329).
target_compile_options(test_service PRIVATE -Wno-restrict)

# i2p-server as a process, driven by i2p-client.
add_test(NAME e2e_server COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/e2e_server.sh $<TARGET_FILE:i2p-server>
                                 $<TARGET_FILE:i2p-client>)
set_tests_properties(e2e_server PROPERTIES TIMEOUT 300 LABELS service_e2e)

# Two i2p-server processes sharing depth priors through Debian's redis-server, then Redis killed mid-run.
add_test(NAME shared_depth_cache COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/shared_cache.sh
                                         $<TARGET_FILE:i2p-server> $<TARGET_FILE:i2p-client>)
set_tests_properties(shared_depth_cache PROPERTIES TIMEOUT 300 LABELS service_e2e)

# The deployment files against the server: dashboard JSON, compose, Kubernetes, Dockerfile, and a real
# Prometheus (Debian's) evaluating every dashboard expression while it scrapes a loaded server.
find_package(yaml-cpp REQUIRED)
i2p_test(test_deploy deploy_test.cpp)
target_link_libraries(test_deploy PRIVATE i2p::service i2p_tools_http nlohmann_json::nlohmann_json yaml-cpp)
target_compile_definitions(test_deploy PRIVATE
  I2P_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
  I2P_SERVER_BINARY="$<TARGET_FILE:i2p-server>"
  I2P_CLIENT_BINARY="$<TARGET_FILE:i2p-client>"
  I2P_NULL_SERVER_BINARY="$<TARGET_FILE:i2p-null-server>"
  I2P_SYNTH_BINARY="$<TARGET_FILE:i2p-synth>"
  I2P_TRAIN_BINARY="$<$<BOOL:${I2P_WITH_MODEL}>:$<TARGET_FILE_DIR:i2p-eval>/i2p-train>")
target_compile_options(test_deploy PRIVATE -Wno-restrict)
add_dependencies(test_deploy i2p-server i2p-client i2p-null-server i2p-synth i2p-eval)
if(I2P_WITH_MODEL)
  add_dependencies(test_deploy i2p-train)
endif()

# The DPA-I2P network (LibTorch): RMDE, PVL, CQP, pose solver, whole-model shapes, gradients, checkpoints and a
# short training run.
if(I2P_WITH_MODEL)
  # engine_contract_dpa_test.cpp: the engine contract suite for dpa (a small untrained checkpoint).
  i2p_test(test_model model_test.cpp model_engine_test.cpp engine_contract_dpa_test.cpp)
  target_link_libraries(test_model PRIVATE i2p::model i2p::engines i2p::eval i2p::synth)
  target_precompile_headers(test_model PRIVATE <torch/torch.h>)
endif()

# tools/fit_flag.py reproduces the geometric engine's confident flag from i2p-eval's flag features.
add_test(NAME fit_flag COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fit_flag_test.sh $<TARGET_FILE:i2p-eval>
         ${CMAKE_SOURCE_DIR}/tools/fit_flag.py)
set_tests_properties(fit_flag PROPERTIES TIMEOUT 300)

# Every relative Markdown link of the README, the benchmark page and docs/ names a file and a heading there.
add_test(NAME doc_links COMMAND python3 ${CMAKE_SOURCE_DIR}/tools/check_doc_links.py ${CMAKE_SOURCE_DIR})

# i2p-train as a process: a tiny run, --resume, the checkpoint through i2p-eval --engine dpa, refusals.
if(I2P_WITH_MODEL)
  add_test(NAME train_e2e COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/train_e2e.sh $<TARGET_FILE:i2p-train> $<TARGET_FILE:i2p-eval>
           $<TARGET_FILE:i2p-synth>)
  set_tests_properties(train_e2e PROPERTIES TIMEOUT 600)
endif()
