"""Launch the tmd_torque node suite with its configuration (for systems with `ros2 launch`).

    ros2 launch tmd_torque tmd_torque.launch.py [use_sim_time:=true] [predictor:=optimizer] \\
        [grasp_file:=/path/to/grasps.json] [object:=ycb:006_mustard_bottle] \\
        [namespace:=left frame_prefix:=left/]

Arguments (defaults: the values in config/):
    use_sim_time   true: sim_bridge publishes /clock (publish_clock) and every other node runs on
                   it (use_sim_time); default false.
    predictor      torque_predictor's predictor (config/torque_predictor.yaml).
    grasp_file     sim_bridge's grasp file (JSON); empty: the built-in example.
    object         sim_bridge's object spec (tmd_torque.objects); empty: the grasp's own object.
    namespace      every node in this namespace (topics /<namespace>/...; /tf, /tf_static and
                   /diagnostics stay global); default empty. The configuration files' sections
                   are ``/**/<node>``, so they apply in any namespace.
    frame_prefix   prefix of the hand's frames, REP 105 style (``left/``: ``left/palm``...): the
                   URDF's links (robot_description and the link transforms) and every node's
                   hand_frame and object_frame; world_frame stays the common fixed frame.
                   Two hands in one graph: two launches with namespace:=left frame_prefix:=left/
                   and namespace:=right frame_prefix:=right/.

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
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from tmd_torque.hand.urdf import check_frame_prefix, hand_urdf
from tmd_torque.ros.suite import PREFIXED_FRAMES, SHARED_CONFIG, SUITE, node_section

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
        return str(yaml.safe_load(f)[node_section(node)]["ros__parameters"][parameter])


def _robot_state_publisher(context, use_sim_time, namespace):
    """robot_state_publisher with the URDF of the launch's frame_prefix (the links named with
    it: no rsp frame_prefix on top), in the launch's namespace."""
    prefix = check_frame_prefix(context.perform_substitution(LaunchConfiguration("frame_prefix")))
    return [Node(
        package="robot_state_publisher", executable="robot_state_publisher",
        name="robot_state_publisher", namespace=namespace, output="screen",
        parameters=[{"robot_description": ParameterValue(hand_urdf(frame_prefix=prefix),
                                                         value_type=str),
                     "use_sim_time": use_sim_time}])]


def generate_launch_description() -> LaunchDescription:
    config_dir = os.path.join(get_package_share_directory("tmd_torque"), "config")
    use_sim_time = LaunchConfiguration("use_sim_time")
    namespace = LaunchConfiguration("namespace")
    frame_prefix = LaunchConfiguration("frame_prefix")
    entities = [
        DeclareLaunchArgument(
            "use_sim_time", default_value="false",
            description="true: sim_bridge publishes /clock and the other nodes use it"),
        DeclareLaunchArgument(
            "namespace", default_value="",
            description="namespace of every node (topics /<namespace>/...; tf stays global)"),
        DeclareLaunchArgument(
            "frame_prefix", default_value="",
            description="prefix of the hand's tf frames and URDF links, e.g. left/"),
    ]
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

    with open(os.path.join(config_dir, SHARED_CONFIG)) as f:
        shared = yaml.safe_load(f)["/**"]["ros__parameters"]
    overrides.setdefault("state_publisher", {})["frame_prefix"] = ParameterValue(
        frame_prefix, value_type=str)
    for exe, config in SUITE:
        params = dict(overrides.get(exe, {}))
        if exe != "sim_bridge":  # sim_bridge is the clock
            params["use_sim_time"] = use_sim_time
        # the frames of this hand (config/shared.yaml's names after the prefix); a launch
        # dictionary is the node's own section, so it wins over shared.yaml's /**
        for frame in PREFIXED_FRAMES:
            params[frame] = ParameterValue([frame_prefix, shared[frame]], value_type=str)
        entities.append(Node(
            package="tmd_torque", executable=exe, name=exe, namespace=namespace,
            output="screen",
            parameters=[os.path.join(config_dir, SHARED_CONFIG),
                        os.path.join(config_dir, config), params]))
    if robot_state_publisher:
        entities.append(OpaqueFunction(function=_robot_state_publisher,
                                       args=[use_sim_time, namespace]))
    return LaunchDescription(entities)
