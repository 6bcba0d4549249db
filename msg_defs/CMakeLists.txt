cmake_minimum_required(VERSION 3.16)
project(tmd_torque_msgs)

# On the PyPI-wheel install the message wheels' exported targets name include directories of the
# machine that built them; this deferred pass rewrites them (a no-op with apt-installed ROS 2).
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/fix_wheel_include_dirs.cmake)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SdfGrid.msg"
  "msg/JointTorques.msg"
  "msg/GraspState.msg"
  "msg/GravityRamp.msg"
  "msg/HandEpoch.msg"
  "srv/PredictTorques.srv"
  "srv/LoadScenario.srv"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
