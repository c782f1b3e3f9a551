# libFuzzer harnesses for every parser of adaptive_mvs, built with Debian's clang under
# AddressSanitizer and UndefinedBehaviorSanitizer. A project of its own (the core's own build
# stays on GCC): scripts/fuzz.sh configures, builds and runs it.
#   CC=clang CXX=clang++ cmake -S fuzz -B build-fuzz && cmake --build build-fuzz
cmake_minimum_required(VERSION 3.16)
project(adaptive_mvs_fuzz LANGUAGES CXX)

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "libFuzzer needs clang: configure with CXX=clang++ (Debian package clang, "
                      "and libclang-rt-14-dev for the fuzzer and sanitizer runtimes)")
endif()
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()
option(AMVS_FUZZ_CHECKPOINT "Build the checkpoint harness (compiles the model against LibTorch)" ON)
option(AMVS_FUZZ_ROS "Build the ROS message conversion harness (needs the ROS message headers)" ON)

set(SANITIZE -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(AMVS_ROOT ${PROJECT_SOURCE_DIR}/..)

find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(Threads REQUIRED)

# The torch-free parsers and what they call, instrumented for coverage and the sanitizers.
file(GLOB PARSER_SOURCES CONFIGURE_DEPENDS
  ${AMVS_ROOT}/src/common/atomic_file.cpp ${AMVS_ROOT}/src/common/text_values.cpp
  ${AMVS_ROOT}/src/data/*.cpp
  ${AMVS_ROOT}/src/geometry/depth_hypotheses.cpp ${AMVS_ROOT}/src/geometry/pinhole_camera.cpp
  ${AMVS_ROOT}/src/geometry/pose.cpp ${AMVS_ROOT}/src/geometry/view_selection.cpp
  ${AMVS_ROOT}/src/fusion/ply_io.cpp ${AMVS_ROOT}/src/fusion/point_cloud.cpp
  ${AMVS_ROOT}/src/learn/train_config.cpp)
add_library(amvs_fuzz_parsers STATIC ${PARSER_SOURCES})
target_include_directories(amvs_fuzz_parsers PUBLIC ${AMVS_ROOT}/include)
target_compile_options(amvs_fuzz_parsers PUBLIC ${SANITIZE} PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(amvs_fuzz_parsers PUBLIC ${SANITIZE})
target_link_libraries(amvs_fuzz_parsers PUBLIC ${OpenCV_LIBS} Eigen3::Eigen yaml-cpp
  Threads::Threads)

set(AMVS_FUZZERS)
function(add_fuzzer name)
  add_executable(${name} ${name}.cpp)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${name} PRIVATE ${ARGN})
  set(AMVS_FUZZERS ${AMVS_FUZZERS} ${name} PARENT_SCOPE)
endfunction()

add_fuzzer(fuzz_pfm amvs_fuzz_parsers)
add_fuzzer(fuzz_mvsnet_cam amvs_fuzz_parsers)
add_fuzzer(fuzz_mvsnet_pair amvs_fuzz_parsers)
add_fuzzer(fuzz_middlebury_par amvs_fuzz_parsers)
add_fuzzer(fuzz_colmap_text amvs_fuzz_parsers)
add_fuzzer(fuzz_tum_text amvs_fuzz_parsers)
add_fuzzer(fuzz_ply amvs_fuzz_parsers)

# The pipeline's field table reads the config types of the map, range and adapter modules.
find_package(PCL 1.10 QUIET COMPONENTS common)
# The adapter's rehearsal_domain is checked against the rendered domains' names: the registry
# and every recipe (one file per domain under src/synthetic/domains).
file(GLOB AMVS_FUZZ_DOMAIN_SOURCES CONFIGURE_DEPENDS ${AMVS_ROOT}/src/synthetic/domains/*.cpp)
add_library(amvs_fuzz_config STATIC ${AMVS_ROOT}/src/pipeline/pipeline_config.cpp
  ${AMVS_ROOT}/src/pipeline/depth_range.cpp ${AMVS_ROOT}/src/pipeline/keyframe_selector.cpp
  ${AMVS_ROOT}/src/learn/online_adapter_config.cpp ${AMVS_ROOT}/src/fusion/incremental_map.cpp
  ${AMVS_ROOT}/src/fusion/depth_consistency.cpp ${AMVS_ROOT}/src/fusion/depth_fusion.cpp
  ${AMVS_ROOT}/src/synthetic/synthetic_domains.cpp ${AMVS_FUZZ_DOMAIN_SOURCES}
  ${AMVS_ROOT}/src/synthetic/camera_paths.cpp ${AMVS_ROOT}/src/synthetic/scene.cpp
  ${AMVS_ROOT}/src/synthetic/photo_textures.cpp ${AMVS_ROOT}/src/synthetic/scene_renderer.cpp)
target_compile_options(amvs_fuzz_config PRIVATE -fsanitize=fuzzer-no-link)
target_include_directories(amvs_fuzz_config SYSTEM PUBLIC ${PCL_INCLUDE_DIRS})
target_link_libraries(amvs_fuzz_config PUBLIC amvs_fuzz_parsers)
add_fuzzer(fuzz_config_yaml amvs_fuzz_config)

if(AMVS_FUZZ_CHECKPOINT)
  find_package(Torch REQUIRED)
  file(GLOB MODEL_SOURCES CONFIGURE_DEPENDS ${AMVS_ROOT}/src/model/*.cpp
    ${AMVS_ROOT}/src/geometry/warping.cpp)
  add_library(amvs_fuzz_model STATIC ${MODEL_SOURCES})
  target_compile_options(amvs_fuzz_model PRIVATE -fsanitize=fuzzer-no-link)
  target_link_libraries(amvs_fuzz_model PUBLIC amvs_fuzz_parsers ${TORCH_LIBRARIES})
  add_fuzzer(fuzz_checkpoint amvs_fuzz_model)
endif()

if(AMVS_FUZZ_ROS)
  find_path(ROS_MSG_INCLUDE sensor_msgs/Image.h)
  find_library(ROSTIME_LIB rostime)
  find_library(ROS_CPP_COMMON_LIB cpp_common)
  find_library(ROS_SERIALIZATION_LIB roscpp_serialization)
  find_library(ROS_XMLRPC_LIB xmlrpcpp)
  find_library(ROS_CV_BRIDGE_LIB cv_bridge)  # the image conversions go through cv_bridge
  if(NOT ROS_MSG_INCLUDE OR NOT ROSTIME_LIB OR NOT ROS_CV_BRIDGE_LIB)
    message(FATAL_ERROR "ROS message headers or cv_bridge not found: install "
                        "libsensor-msgs-dev and libcv-bridge-dev (or configure with "
                        "-DAMVS_FUZZ_ROS=OFF)")
  endif()
  add_library(amvs_fuzz_ros STATIC ${AMVS_ROOT}/src/ros/conversions.cpp)
  target_compile_options(amvs_fuzz_ros PRIVATE -fsanitize=fuzzer-no-link)
  target_include_directories(amvs_fuzz_ros SYSTEM PUBLIC ${ROS_MSG_INCLUDE})
  target_link_libraries(amvs_fuzz_ros PUBLIC amvs_fuzz_parsers ${ROS_CV_BRIDGE_LIB} ${ROSTIME_LIB}
    ${ROS_CPP_COMMON_LIB} ${ROS_SERIALIZATION_LIB} ${ROS_XMLRPC_LIB})
  add_fuzzer(fuzz_ros_conversions amvs_fuzz_ros)
endif()

# The list scripts/fuzz.sh runs.
file(GENERATE OUTPUT ${CMAKE_BINARY_DIR}/fuzzers.txt CONTENT "$<JOIN:${AMVS_FUZZERS},\n>\n")
