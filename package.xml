<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tmd_torque</name>
  <version>0.1.0</version>
  <description>Real-time grasp torque control for a DLR-Hand-II-class multi-fingered hand: elastic contact model and torque optimizer, learned torque prediction, MuJoCo evaluation of the grasp protocol, and ROS 2 nodes (impedance set-points, torque prediction, SDF voxelizer, sim bridge).</description>
  <maintainer email="maintainers@tmd-torque.dev">tmd_torque maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>tmd_torque_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- Not in rosdep's base keys on every platform; installed from PyPI (requirements/): -->
  <!-- pin (Pinocchio), mujoco, trimesh, torch (CPU), cma, mcap, mcap-ros2-support. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
