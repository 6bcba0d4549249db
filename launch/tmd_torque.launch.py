"""Launch the tmd_torque node suite with its configuration (for systems with `ros2 launch`).

    ros2 launch tmd_torque tmd_torque.launch.py [use_sim_time:=true] [predictor:=optimizer] \\
        [grasp_file:=/path/to/grasps.json] [object:=ycb:006_mustard_bottle]

Arguments (defaults: the values in config/):
    use_sim_time   true: sim_bridge publishes /clock (publish_clock) and every other node runs on
                   it (use_sim_time); default false.
    predictor      torque_predictor's predictor (config/torque_predictor.yaml).
    grasp_file     sim_bridge's grasp file (JSON); empty: the built-in example.
    object         sim_bridge's object spec (tmd_torque.objects); empty: the grasp's own object.

Every node gets config/shared.yaml (k_p, k_d, camera pose, frame ids) and then its own file, as
`bringup` passes them. impedance_setpoint and torque_predictor are managed (lifecycle) nodes;
this file starts them with ``autostart`` true (their default and config: they configure and
activate themselves, no lifecycle manager is needed here); `ros2 lifecycle set <node>
deactivate` etc. drive them afterwards. `bringup` instead starts them with ``autostart:=false``
and drives the transitions itself.

Where robot_state_publisher is installed (apt ROS 2), it is started with the hand's URDF and
publishes robot_description and the finger links' tf from joint_states; state_publisher then
publishes only world -> palm and world -> object. Where it is not, state_publisher does all of
it.

Where launch/launch_ros are not installed (the PyPI-wheel path), `ros2 run tmd_torque bringup`
(or `scripts/tmd bringup`) starts the same nodes with the same configuration files.
"""

import os

import yaml
from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from tmd_torque.hand.urdf import hand_urdf
from tmd_torque.ros.suite import SHARED_CONFIG, SUITE

#: launch argument -> (node, its parameter, what it is); the defaults come from the node's file
ARGUMENTS = {
    "predictor": ("torque_predictor", "predictor", "torque_predictor's predictor"),
    "grasp_file": ("sim_bridge", "grasp_file",
                   "sim_bridge's grasp file (JSON); empty: the built-in example"),
    "object": ("sim_bridge", "object_spec",
               "sim_bridge's object spec, e.g. ycb:006_mustard_bottle; empty: the grasp's own"),
}


def _have_package(name: str) -> bool:
    try:
        get_package_prefix(name)
    except PackageNotFoundError:
        return False
    return True


def _config_value(config_dir: str, node: str, parameter: str) -> str:
    configs = dict(SUITE)
    with open(os.path.join(config_dir, configs[node])) as f:
        return str(yaml.safe_load(f)[node]["ros__parameters"][parameter])


def generate_launch_description() -> LaunchDescription:
    config_dir = os.path.join(get_package_share_directory("tmd_torque"), "config")
    use_sim_time = LaunchConfiguration("use_sim_time")
    entities = [DeclareLaunchArgument(
        "use_sim_time", default_value="false",
        description="true: sim_bridge publishes /clock and the other nodes use it")]
    overrides: dict[str, dict] = {"sim_bridge": {"publish_clock": use_sim_time}}
    for argument, (node, parameter, description) in ARGUMENTS.items():
        entities.append(DeclareLaunchArgument(
            argument, default_value=_config_value(config_dir, node, parameter),
            description=description))
        overrides.setdefault(node, {})[parameter] = ParameterValue(
            LaunchConfiguration(argument), value_type=str)

    robot_state_publisher = _have_package("robot_state_publisher")
    if robot_state_publisher:
        overrides["state_publisher"] = {"publish_robot_description": False,
                                        "publish_link_transforms": False}

    for exe, config in SUITE:
        params = dict(overrides.get(exe, {}))
        if exe != "sim_bridge":  # sim_bridge is the clock
            params["use_sim_time"] = use_sim_time
        entities.append(Node(
            package="tmd_torque", executable=exe, name=exe, output="screen",
            parameters=[os.path.join(config_dir, SHARED_CONFIG),
                        os.path.join(config_dir, config), params]))
    if robot_state_publisher:
        entities.append(Node(
            package="robot_state_publisher", executable="robot_state_publisher",
            name="robot_state_publisher", output="screen",
            parameters=[{"robot_description": ParameterValue(hand_urdf(), value_type=str),
                         "use_sim_time": use_sim_time}]))
    return LaunchDescription(entities)
