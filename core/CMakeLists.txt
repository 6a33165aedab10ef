# One library per layer; each depends only on the layers above it (see README "Layout").
#   common    Result/Error (header-only)
#   geometry  poses, pinhole camera, projection, rays, metrics        -> Eigen only
#   data      KITTI, nuScenes, depth priors, simulated priors, protocol -> geometry (+ OpenCV, nlohmann_json inside .cpp files)
#   synth     procedural street scenes, camera renderer, LiDAR simulator -> data (no OpenCV)
#   solvers   nearest neighbours (nanoflann), bird's-eye-view search  -> geometry (+ OpenCV)
#   engines   the registration engine interface and implementations  -> data, solvers (+ OpenCV, PCL inside)
#   eval      the evaluation harness behind i2p-eval                  -> engines, synth
#   model     the DPA-I2P network, losses, checkpoints                -> geometry, LibTorch (no other package)

add_library(i2p_common INTERFACE)
add_library(i2p::common ALIAS i2p_common)
target_include_directories(i2p_common INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/common/include)

add_library(i2p_geometry
  geometry/src/pose.cpp
  geometry/src/camera.cpp
  geometry/src/metrics.cpp)
add_library(i2p::geometry ALIAS i2p_geometry)
target_include_directories(i2p_geometry PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/geometry/include)
target_link_libraries(i2p_geometry PUBLIC Eigen3::Eigen i2p::common)
i2p_target_warnings(i2p_geometry)

add_library(i2p_data
  data/src/image.cpp
  data/src/point_cloud.cpp
  data/src/npy.cpp
  data/src/depth_prior.cpp
  data/src/simulated_prior.cpp
  data/src/prior_models.cpp
  data/src/kitti.cpp
  data/src/json_table.cpp
  data/src/nuscenes.cpp
  data/src/protocol.cpp)
add_library(i2p::data ALIAS i2p_data)
target_include_directories(i2p_data PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/data/include)
target_link_libraries(i2p_data PUBLIC i2p::geometry PRIVATE ${OpenCV_LIBS} nlohmann_json::nlohmann_json)
i2p_target_warnings(i2p_data)

add_library(i2p_solvers
  solvers/src/bev_search.cpp
  solvers/src/point_index.cpp)
add_library(i2p::solvers ALIAS i2p_solvers)
target_include_directories(i2p_solvers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/solvers/include)
target_link_libraries(i2p_solvers PUBLIC i2p::geometry ${OpenCV_LIBS})
i2p_target_warnings(i2p_solvers)

# The DPA-I2P network (LibTorch + Eigen only). <torch/torch.h> costs ~30 s per translation unit on 2 cores: it
# is precompiled once for the library.
if(I2P_WITH_MODEL)
  add_library(i2p_model
    model/src/config.cpp
    model/src/point_ops.cpp
    model/src/modules.cpp
    model/src/backbones.cpp
    model/src/network.cpp)
  target_link_libraries(i2p_model PUBLIC i2p::geometry ${TORCH_LIBRARIES})
  target_include_directories(i2p_model PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/model/include)
  target_precompile_headers(i2p_model PRIVATE <torch/torch.h>)
  i2p_target_warnings(i2p_model)
  set_source_files_properties(model/src/config.cpp model/src/point_ops.cpp PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
else()
  # The network's torch-free headers (SampleView) only.
  add_library(i2p_model INTERFACE)
  target_link_libraries(i2p_model INTERFACE i2p::geometry)
  target_include_directories(i2p_model INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/model/include)
endif()
add_library(i2p::model ALIAS i2p_model)

add_library(i2p_engines
  engines/src/reference_engines.cpp
  engines/src/surface_lifting.cpp
  engines/src/geometric_engine.cpp
  engines/src/geometric_settings.cpp
  engines/src/geometric/confidence.cpp
  engines/src/geometric/facing_agreement.cpp
  engines/src/geometric/prior_coverage.cpp
  engines/src/geometric/image_check.cpp
  engines/src/geometric/projective_terms.cpp
  engines/src/geometric/scaled_icp.cpp
  engines/src/geometric/self_similarity.cpp
  engines/src/geometric/start_screening.cpp
  engines/src/geometric/surface.cpp
  engines/src/pcl_fpfh_engine.cpp
  engines/src/verification.cpp
  $<$<BOOL:${I2P_WITH_MODEL}>:engines/src/dpa_engine.cpp>)
add_library(i2p::engines ALIAS i2p_engines)
target_compile_definitions(i2p_engines PRIVATE I2P_WITH_MODEL=$<BOOL:${I2P_WITH_MODEL}>)
target_include_directories(i2p_engines PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/engines/include)
target_link_libraries(i2p_engines PUBLIC i2p::data i2p::model PRIVATE i2p::solvers ${OpenCV_LIBS} ${PCL_LIBRARIES})
target_include_directories(i2p_engines SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(i2p_engines PRIVATE ${PCL_DEFINITIONS})
i2p_target_warnings(i2p_engines)

# Synthetic driving scenes (no OpenCV): scene, camera renderer, LiDAR simulator, KITTI-like frames.
add_library(i2p_synth
  synth/src/scene.cpp
  synth/src/generator.cpp
  synth/src/street_urban.cpp
  synth/src/street_highway.cpp
  synth/src/street_families.cpp
  synth/src/render.cpp
  synth/src/synthetic_frame.cpp
  synth/src/dataset_writer.cpp
  synth/src/nuscenes_writer.cpp)
add_library(i2p::synth ALIAS i2p_synth)
target_include_directories(i2p_synth PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/synth/include)
target_link_libraries(i2p_synth PUBLIC i2p::data PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
i2p_target_warnings(i2p_synth)

add_library(i2p_eval
  eval/src/sample_sources.cpp
  eval/src/harness.cpp)
add_library(i2p::eval ALIAS i2p_eval)
target_include_directories(i2p_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/eval/include)
target_link_libraries(i2p_eval PUBLIC i2p::engines i2p::synth PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
i2p_target_warnings(i2p_eval)
# GCC 12 reports false -Warray-bounds positives inside Eigen's SSE loads as PCL instantiates them.
set_source_files_properties(engines/src/pcl_fpfh_engine.cpp PROPERTIES COMPILE_OPTIONS "-Wno-array-bounds")
if(I2P_WITH_MODEL)
  target_precompile_headers(i2p_engines PRIVATE <torch/torch.h>)
  set_source_files_properties(engines/src/reference_engines.cpp engines/src/surface_lifting.cpp
                              engines/src/geometric_engine.cpp engines/src/geometric_settings.cpp
                              engines/src/geometric/confidence.cpp engines/src/geometric/facing_agreement.cpp
                              engines/src/geometric/projective_terms.cpp
                              engines/src/geometric/scaled_icp.cpp engines/src/geometric/self_similarity.cpp
                              engines/src/geometric/start_screening.cpp
                              engines/src/geometric/surface.cpp engines/src/geometric/image_check.cpp
                              engines/src/pcl_fpfh_engine.cpp engines/src/verification.cpp
                              PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
endif()
