cmake_minimum_required(VERSION 3.16)
project(adaptive_mvs VERSION 0.1.0 LANGUAGES CXX)

# BUILD_ROS=OFF builds the ROS-free core, the amvs tools and their tests without catkin or any
# ROS package: that is the build for GPU machines (point Torch_DIR at a CUDA LibTorch).
option(BUILD_ROS "Build the ROS adapter (needs catkin and the ROS packages of package.xml)" ON)
option(AMVS_BUILD_TESTS "Build the gtest suites" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

# catkin's Python helpers need a Python with catkin_pkg; Debian's is /usr/bin/python3.
# Some ROS packages' CMake files (pluginlib via ament) look for Python3::Interpreter instead:
# point both at the same interpreter so that a Python earlier on PATH is not picked up.
if(BUILD_ROS)
  if(NOT DEFINED PYTHON_EXECUTABLE AND EXISTS /usr/bin/python3)
    set(PYTHON_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python for catkin")
  endif()
  if(DEFINED PYTHON_EXECUTABLE AND NOT DEFINED Python3_EXECUTABLE)
    set(Python3_EXECUTABLE ${PYTHON_EXECUTABLE} CACHE FILEPATH "Python for ament helpers")
  endif()
endif()

find_package(Torch REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(Threads REQUIRED)
find_package(yaml-cpp REQUIRED)
# Point clouds for fusion, the map and evaluation: only the parts that do not pull in VTK.
find_package(PCL 1.10 REQUIRED COMPONENTS common kdtree search)

if(BUILD_ROS)
  set(AMVS_ROS_DEPS roscpp std_msgs std_srvs sensor_msgs geometry_msgs nav_msgs diagnostic_msgs
    cv_bridge image_transport tf2 tf2_msgs tf2_ros tf2_geometry_msgs rosbag nodelet pluginlib)
  find_package(catkin REQUIRED COMPONENTS ${AMVS_ROS_DEPS} message_generation)
  add_message_files(FILES AdaptationStatus.msg)
  generate_messages(DEPENDENCIES std_msgs)
  catkin_package(
    INCLUDE_DIRS include
    LIBRARIES adaptive_mvs_core adaptive_mvs_ros adaptive_mvs_nodelet
    CATKIN_DEPENDS ${AMVS_ROS_DEPS} message_runtime)
  set(AMVS_BIN_DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  set(AMVS_LIB_DESTINATION ${CATKIN_PACKAGE_LIB_DESTINATION})
  set(AMVS_INCLUDE_DESTINATION ${CATKIN_GLOBAL_INCLUDE_DESTINATION})
  set(AMVS_SHARE_DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
else()
  include(GNUInstallDirs)
  set(AMVS_BIN_DESTINATION ${CMAKE_INSTALL_BINDIR})
  set(AMVS_LIB_DESTINATION ${CMAKE_INSTALL_LIBDIR})
  set(AMVS_INCLUDE_DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  set(AMVS_SHARE_DESTINATION ${CMAKE_INSTALL_DATADIR}/adaptive_mvs)
endif()

# ---------------------------------------------------------------------------------------------
# The ROS-free core: every module under src/ except src/ros (the adapter) and src/tools.
file(GLOB_RECURSE AMVS_CORE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/*.cpp)
list(FILTER AMVS_CORE_SOURCES EXCLUDE REGEX "/src/(ros|tools)/")
add_library(adaptive_mvs_core ${AMVS_CORE_SOURCES})
# The modules are layers (docs/MAPPING_PIPELINE.md, "Where the code is"): a header or source of
# one may include only the modules below it. Checked before the core compiles, so that a
# wrong-way include fails the build with the file, line and the order to keep.
if(NOT PYTHON_EXECUTABLE)
  find_program(PYTHON_EXECUTABLE NAMES python3 REQUIRED)
endif()
add_custom_target(adaptive_mvs_layers
  COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_layers.py ${PROJECT_SOURCE_DIR}
  COMMENT "Checking that every module includes only the modules below it"
  VERBATIM)
add_dependencies(adaptive_mvs_core adaptive_mvs_layers)
target_include_directories(adaptive_mvs_core PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_include_directories(adaptive_mvs_core SYSTEM PUBLIC ${PCL_INCLUDE_DIRS})
target_compile_definitions(adaptive_mvs_core PUBLIC ${PCL_DEFINITIONS})
target_link_libraries(adaptive_mvs_core PUBLIC ${TORCH_LIBRARIES} ${OpenCV_LIBS} Eigen3::Eigen
  Threads::Threads ${PCL_LIBRARIES} yaml-cpp nlohmann_json::nlohmann_json)
target_compile_options(adaptive_mvs_core PRIVATE -Wall -Wextra)

# Distributed training (learn/distributed.h) through c10d's Gloo backend: LibTorch's headers
# include Gloo's, which Debian ships apart from LibTorch (libgloo-dev). AUTO builds it where
# the headers are found; ON requires them (scripts/build.sh asks for ON); OFF leaves it out.
set(AMVS_DISTRIBUTED AUTO CACHE STRING "Multi-process training through c10d Gloo: AUTO, ON, OFF")
set_property(CACHE AMVS_DISTRIBUTED PROPERTY STRINGS AUTO ON OFF)
if(NOT AMVS_DISTRIBUTED STREQUAL "OFF")
  find_path(AMVS_C10D_INCLUDE torch/csrc/distributed/c10d/ProcessGroupGloo.hpp
    HINTS ${TORCH_INCLUDE_DIRS})
  find_path(AMVS_GLOO_INCLUDE gloo/algorithm.h HINTS ${TORCH_INCLUDE_DIRS})
  if(AMVS_C10D_INCLUDE AND AMVS_GLOO_INCLUDE)
    set_source_files_properties(${PROJECT_SOURCE_DIR}/src/learn/distributed.cpp PROPERTIES
      COMPILE_DEFINITIONS "AMVS_HAVE_C10D_GLOO;USE_C10D_GLOO"
      INCLUDE_DIRECTORIES "${AMVS_GLOO_INCLUDE}")
    target_compile_definitions(adaptive_mvs_core PUBLIC AMVS_HAVE_DISTRIBUTED=1)
  elseif(AMVS_DISTRIBUTED STREQUAL "ON")
    message(FATAL_ERROR "Distributed training needs c10d's and Gloo's headers "
      "(c10d: ${AMVS_C10D_INCLUDE}, gloo: ${AMVS_GLOO_INCLUDE}). On Debian install "
      "libgloo-dev (scripts/setup.sh does), or configure with -DAMVS_DISTRIBUTED=OFF")
  else()
    message(WARNING "No c10d Gloo headers found: amvs train runs as one process only "
      "(install libgloo-dev, or point Torch_DIR at a LibTorch that ships them)")
  endif()
endif()
# LibTorch's headers dominate compile time on small machines: precompile the ones the model,
# loss and learning code share.
option(AMVS_PRECOMPILED_HEADERS "Precompile the LibTorch headers of the core" ON)
if(AMVS_PRECOMPILED_HEADERS)
  target_precompile_headers(adaptive_mvs_core PRIVATE <ATen/ATen.h> <torch/nn/module.h>
    <torch/nn/modules/conv.h> <torch/nn/modules/batchnorm.h>)
endif()

# ---------------------------------------------------------------------------------------------
# The command-line tools: one program, `amvs`, with subcommands. The rosbag subcommands live
# under src/ros/tools and are compiled in only with BUILD_ROS.
file(GLOB AMVS_TOOL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/tools/*.cpp)
add_executable(amvs ${AMVS_TOOL_SOURCES})
target_link_libraries(amvs PRIVATE adaptive_mvs_core CLI11::CLI11 nlohmann_json::nlohmann_json)
if(AMVS_PRECOMPILED_HEADERS)
  # Its own copy: the library is built -fPIC, executables -fPIE, and GCC refuses to mix them.
  target_precompile_headers(amvs PRIVATE <ATen/ATen.h> <torch/nn/module.h>
    <torch/nn/modules/conv.h> <torch/nn/modules/batchnorm.h>)
endif()
target_compile_options(amvs PRIVATE -Wall -Wextra)
if(BUILD_ROS)
  # The rosbag subcommands (make-bag, adapt-bag): ROS headers, so under src/ros/tools.
  file(GLOB AMVS_ROS_TOOL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/ros/tools/*.cpp)
  target_sources(amvs PRIVATE ${AMVS_ROS_TOOL_SOURCES})
  target_link_libraries(amvs PRIVATE adaptive_mvs_ros)
  target_include_directories(amvs PRIVATE ${PROJECT_SOURCE_DIR}/src/tools)
endif()
# Where `amvs infer` (and the other tools) find the default weights when no checkpoint is given.
# Where `amvs` finds the default weights and config: its own install prefix, ROS_PACKAGE_PATH,
# and the source tree only when it runs from this build tree (runtime_options.h).
target_compile_definitions(amvs PRIVATE AMVS_SOURCE_TREE="${PROJECT_SOURCE_DIR}"
  AMVS_BUILD_DIR="${CMAKE_BINARY_DIR}")
if(BUILD_ROS)
  # catkin puts executables under devel/lib/adaptive_mvs/; keep <build>/amvs working as well.
  add_custom_command(TARGET amvs POST_BUILD COMMAND ${CMAKE_COMMAND} -E create_symlink
    $<TARGET_FILE:amvs> ${CMAKE_BINARY_DIR}/amvs)
endif()

# ---------------------------------------------------------------------------------------------
if(BUILD_ROS)
  file(GLOB AMVS_ROS_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/ros/*.cpp)
  list(FILTER AMVS_ROS_SOURCES EXCLUDE REGEX "_(node|nodelet)\\.cpp$")
  add_library(adaptive_mvs_ros ${AMVS_ROS_SOURCES})
  target_include_directories(adaptive_mvs_ros PUBLIC ${catkin_INCLUDE_DIRS})
  target_link_libraries(adaptive_mvs_ros PUBLIC adaptive_mvs_core ${catkin_LIBRARIES})
  add_dependencies(adaptive_mvs_ros ${PROJECT_NAME}_generate_messages_cpp ${catkin_EXPORTED_TARGETS})
  target_compile_options(adaptive_mvs_ros PRIVATE -Wall -Wextra)
  set(AMVS_ROS_TARGETS adaptive_mvs_ros)
  # Nodelets: src/ros/*_nodelet.cpp in one plugin library (nodelet_plugins.xml).
  file(GLOB AMVS_NODELET_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/ros/*_nodelet.cpp)
  if(AMVS_NODELET_SOURCES)
    add_library(adaptive_mvs_nodelet ${AMVS_NODELET_SOURCES})
    target_link_libraries(adaptive_mvs_nodelet PUBLIC adaptive_mvs_ros)
    target_compile_options(adaptive_mvs_nodelet PRIVATE -Wall -Wextra)
    list(APPEND AMVS_ROS_TARGETS adaptive_mvs_nodelet)
  endif()
  # ROS nodes: src/ros/<name>_node.cpp -> executable <name>.
  file(GLOB AMVS_ROS_NODES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/src/ros/*_node.cpp)
  foreach(node_source ${AMVS_ROS_NODES})
    get_filename_component(node_name ${node_source} NAME_WE)
    string(REGEX REPLACE "_node$" "" node_name ${node_name})
    add_executable(${node_name} ${node_source})
    target_link_libraries(${node_name} PRIVATE adaptive_mvs_ros)
    target_compile_options(${node_name} PRIVATE -Wall -Wextra)
    list(APPEND AMVS_ROS_TARGETS ${node_name})
  endforeach()
endif()

# ---------------------------------------------------------------------------------------------
# Installed programs and libraries find the package's libraries by RUNPATH, relative to where
# they are installed (no LD_LIBRARY_PATH; the prefix can move); external libraries outside the
# system folders keep the paths they were linked from.
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH ON)
file(RELATIVE_PATH AMVS_BIN_TO_LIB "/${AMVS_BIN_DESTINATION}" "/${AMVS_LIB_DESTINATION}")
foreach(target adaptive_mvs_core amvs ${AMVS_ROS_TARGETS})
  get_target_property(target_type ${target} TYPE)
  if(target_type STREQUAL "EXECUTABLE")
    set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN/${AMVS_BIN_TO_LIB}")
  else()
    set_target_properties(${target} PROPERTIES INSTALL_RPATH "$ORIGIN")
  endif()
endforeach()
install(TARGETS adaptive_mvs_core amvs ${AMVS_ROS_TARGETS}
  ARCHIVE DESTINATION ${AMVS_LIB_DESTINATION}
  LIBRARY DESTINATION ${AMVS_LIB_DESTINATION}
  RUNTIME DESTINATION ${AMVS_BIN_DESTINATION})
# The Python tools the launch files and the docs name, beside the programs (rosrun finds them).
file(GLOB AMVS_PY_TOOLS CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/scripts/*.py)
list(REMOVE_ITEM AMVS_PY_TOOLS ${PROJECT_SOURCE_DIR}/scripts/pfm_io.py
  ${PROJECT_SOURCE_DIR}/scripts/check_layers.py)
if(BUILD_ROS)
  catkin_install_python(PROGRAMS ${AMVS_PY_TOOLS} DESTINATION ${AMVS_BIN_DESTINATION})
else()
  install(PROGRAMS ${AMVS_PY_TOOLS} DESTINATION ${AMVS_BIN_DESTINATION})
endif()
install(FILES scripts/pfm_io.py DESTINATION ${AMVS_BIN_DESTINATION})
install(DIRECTORY include/adaptive_mvs DESTINATION ${AMVS_INCLUDE_DESTINATION})
install(DIRECTORY launch config models DESTINATION ${AMVS_SHARE_DESTINATION} OPTIONAL)
install(FILES nodelet_plugins.xml package.xml DESTINATION ${AMVS_SHARE_DESTINATION} OPTIONAL)

# ---------------------------------------------------------------------------------------------
# Tests: one gtest executable per test/<module>/<name>_test.cpp, registered with ctest.
if(AMVS_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  file(GLOB_RECURSE AMVS_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/test/*_test.cpp)
  if(NOT BUILD_ROS)
    list(FILTER AMVS_TEST_SOURCES EXCLUDE REGEX "/test/ros/")
  endif()
  # The fixtures every test shares (test/test_support.h), compiled once.
  add_library(amvs_test_support STATIC ${PROJECT_SOURCE_DIR}/test/test_support.cpp)
  target_include_directories(amvs_test_support PUBLIC ${PROJECT_SOURCE_DIR}/test)
  target_compile_definitions(amvs_test_support PRIVATE AMVS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(amvs_test_support PUBLIC adaptive_mvs_core GTest::gtest)
  foreach(test_source ${AMVS_TEST_SOURCES})
    get_filename_component(test_name ${test_source} NAME_WE)
    add_executable(${test_name} ${test_source})
    target_include_directories(${test_name} PRIVATE ${PROJECT_SOURCE_DIR}/test)
    target_compile_definitions(${test_name} PRIVATE AMVS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    if(test_source MATCHES "/test/ros/")
      target_link_libraries(${test_name} PRIVATE adaptive_mvs_ros amvs_test_support GTest::gtest
        GTest::gtest_main)
    else()
      target_link_libraries(${test_name} PRIVATE adaptive_mvs_core amvs_test_support GTest::gtest
        GTest::gtest_main)
    endif()
    add_test(NAME ${test_name} COMMAND ${test_name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
    set_tests_properties(${test_name} PROPERTIES
      ENVIRONMENT "AMVS_SHARED_DATA=${PROJECT_SOURCE_DIR}/../shared/data;AMVS_BINARY=$<TARGET_FILE:amvs>")
  endforeach()
  # The core must not include ROS headers (docs/MAPPING_PIPELINE.md).
  add_test(NAME core_is_ros_free
    COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_core_ros_free.sh ${PROJECT_SOURCE_DIR})
  # Every include goes down the layers (scripts/check_layers.py; the build runs it too).
  add_test(NAME layers_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_layers.py ${PROJECT_SOURCE_DIR})
  # Every C++ file is formatted with the repository's .clang-format (scripts/check_format.sh).
  add_test(NAME format_test COMMAND ${PROJECT_SOURCE_DIR}/scripts/check_format.sh ${PROJECT_SOURCE_DIR})
  # No function over 80 lines except declarative tables (docs/MAPPING_PIPELINE.md).
  add_test(NAME function_length_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/check_function_lengths.py
      ${PROJECT_SOURCE_DIR})
  # scripts/error_breakdown.py scores a run folder as keyframes.csv does (exit 77: no numpy or
  # matplotlib in this Python, skipped).
  add_test(NAME error_breakdown_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/scripts/error_breakdown_test.py)
  set_tests_properties(error_breakdown_test PROPERTIES SKIP_RETURN_CODE 77)
  # scripts/plot_inner_rates.py reads a meta-learning run's inner_rates.csv (77: no matplotlib).
  add_test(NAME plot_inner_rates_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/scripts/plot_inner_rates_test.py)
  set_tests_properties(plot_inner_rates_test PROPERTIES SKIP_RETURN_CODE 77)
  # scripts/adaptation_table.py compares adapt-bag runs as docs/RESULTS.md section 3 does.
  add_test(NAME adaptation_table_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/scripts/adaptation_table_test.py)
  set_tests_properties(adaptation_table_test PROPERTIES SKIP_RETURN_CODE 77)
  # scripts/fixed_range_table.py: the table of scripts/results_fixed_range.sh (77: no numpy).
  add_test(NAME fixed_range_table_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/scripts/fixed_range_table_test.py)
  set_tests_properties(fixed_range_table_test PROPERTIES SKIP_RETURN_CODE 77)
  # package.xml declares what the code includes and the scripts import (77: no catkin_pkg).
  add_test(NAME package_deps_test
    COMMAND ${PYTHON_EXECUTABLE} ${PROJECT_SOURCE_DIR}/test/scripts/package_deps_test.py)
  set_tests_properties(package_deps_test PROPERTIES SKIP_RETURN_CODE 77)
  # Every bad input that once gave a silent wrong result or an opaque message fails clearly
  # (scripts/probe_cli.sh, docs/RELIABILITY.md "Probes").
  if(TARGET amvs)
    add_test(NAME probe_cli_test
      COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/probe_cli.sh $<TARGET_FILE:amvs>)
  endif()
endif()
