cmake_minimum_required(VERSION 3.16)
project(pifdi_msgs)

if(NOT CMAKE_C_STANDARD)
  set(CMAKE_C_STANDARD 99)
endif()
if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

# Fixes needed only when building against the ROS 2 wheels from PyPI inside a
# pip / scikit-build-core build environment. Each step is a no-op on a normal
# ROS 2 install (colcon), see cmake/pifdi_pip_build_env.cmake.
include("${CMAKE_CURRENT_SOURCE_DIR}/cmake/pifdi_pip_build_env.cmake")
pifdi_msgs_setup_ament_prefix_path()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/FaultStatus.msg"
  "msg/AirData.msg"
  "msg/FaultTruth.msg"
  "msg/MotorCommands.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

# Must stay last: rewrites stale include dirs of the imported
# *__rosidl_generator_py targets before CMake generates the build system.
pifdi_msgs_fix_generator_py_includes()
