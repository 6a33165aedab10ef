cmake_minimum_required(VERSION 3.25)
# C is enabled on purpose: PCL's CMake config (later layers) needs MPI::MPI_C (see environment notes).
project(i2p VERSION 0.1.0 DESCRIPTION "Image-to-point-cloud registration service (DPA-I2P)" LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

option(I2P_WERROR "Treat warnings as errors in the project's own targets" ON)
# OFF leaves out LibTorch: the DPA-I2P network, its engine ('dpa' answers UNIMPLEMENTED), i2p-train and their
# tests. The sanitizer trees (make test-asan / test-tsan) build this way.
option(I2P_WITH_MODEL "Build the DPA-I2P network (LibTorch)" ON)
# The libFuzzer targets (tests/fuzz; clang only, a tree of their own: make fuzz).
option(I2P_FUZZ "Build the libFuzzer targets" OFF)
# Warnings (as errors) for our own targets only; third-party headers come in as SYSTEM includes.
function(i2p_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor
                                           -Wconversion -Wno-sign-conversion)
  if(I2P_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs calib3d ximgproc)
find_package(CLI11 CONFIG REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(spdlog REQUIRED)
# PCL's config pulls in VTK, whose VTK::mpi target needs MPI::MPI_C: find MPI (C) first.
find_package(MPI COMPONENTS C)
find_package(PCL 1.13 REQUIRED COMPONENTS common io kdtree search filters features registration)
# The DPA-I2P network: Debian's LibTorch 1.13 (CPU). Its config also sets TORCH_CXX_FLAGS (the C++11 ABI).
if(I2P_WITH_MODEL)
  find_package(Torch REQUIRED)
endif()
# The service: gRPC (callback API, health, reflection), Protobuf, prometheus-cpp.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)
# OpenSSL (libcrypto): the bearer tokens' digests and constant-time comparison; gRPC's TLS is its own build.
find_package(OpenSSL REQUIRED)
# xxHash: content keys of inline depth priors (no CMake config in Debian; pkg-config has it).
find_package(PkgConfig REQUIRED)
pkg_check_modules(xxhash REQUIRED IMPORTED_TARGET libxxhash)
# hiredis: the shared (Redis) tier of the depth-prior cache.
pkg_check_modules(hiredis REQUIRED IMPORTED_TARGET hiredis)

# Version reported by the server (GetServerInfo, start-up log): project version + git description.
set(I2P_VERSION_STRING "${PROJECT_VERSION}")
find_package(Git QUIET)
if(GIT_FOUND AND EXISTS "${CMAKE_SOURCE_DIR}/.git")
  execute_process(COMMAND ${GIT_EXECUTABLE} describe --always --dirty
                  WORKING_DIRECTORY ${CMAKE_SOURCE_DIR} OUTPUT_VARIABLE I2P_GIT_DESCRIBE
                  OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
  if(I2P_GIT_DESCRIBE)
    set(I2P_VERSION_STRING "${PROJECT_VERSION}+${I2P_GIT_DESCRIBE}")
  endif()
endif()

# Where the tests and the demo look for the shared KITTI frames (overridable; tests skip when absent).
set(I2P_KITTI_ROOT "${CMAKE_SOURCE_DIR}/../shared/data/kitti" CACHE PATH "Folder holding KITTI's training/")

add_subdirectory(core)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
add_subdirectory(bench)
add_subdirectory(tools)

if(I2P_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
