"""QoS by role, tested on the connections the suite actually makes (mismatched QoS fails
silently): every suite node is started in-process with its configuration, and for each topic
that one node publishes and another subscribes, every publisher/subscription pair must be
compatible. joint_states is published reliable (as ros2_control's joint_state_broadcaster does),
so reliable subscribers (RViz, robot_state_publisher) get it too; the suite's own subscribers are
best effort (only the latest sample matters)."""

import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("tmd_torque_msgs.msg")
pytest.importorskip("tf2_msgs.msg")
from rclpy.qos import (  # noqa: E402
    QoSCompatibility,
    QoSProfile,
    ReliabilityPolicy,
    qos_check_compatible,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import JointState  # noqa: E402

from tmd_torque.ros.suite import SHARED_CONFIG, SUITE  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "config"
#: topics one suite node publishes and another subscribes (relative names, no namespace)
CONNECTIONS = {"/joint_states", "/hand_pose_world", "/object_pose", "/hand_pose", "/lift_pose",
               "/points", "/torques", "/gravity_ramp", "/hand_position_controller/commands",
               "/sdf_grid"}


@pytest.fixture
def suite():
    from test_shared_parameters import _node_classes

    args = ["--ros-args", "--params-file", str(CONFIG / SHARED_CONFIG)]
    for _, config in SUITE:
        args += ["--params-file", str(CONFIG / config)]
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    nodes = []
    try:
        nodes = [cls(context=context) for cls in _node_classes().values()]
        yield nodes
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _endpoints(node, topic):
    return node.get_publishers_info_by_topic(topic), node.get_subscriptions_info_by_topic(topic)


def test_every_connection_of_the_suite_is_qos_compatible(suite):
    probe = suite[0]
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline:
        if all(all(_endpoints(probe, t)) for t in CONNECTIONS):
            break
        time.sleep(0.1)
    problems = []
    for topic in sorted(CONNECTIONS):
        pubs, subs = _endpoints(probe, topic)
        assert pubs and subs, f"{topic}: {len(pubs)} publishers, {len(subs)} subscriptions"
        for pub in pubs:
            for sub in subs:
                result = qos_check_compatible(pub.qos_profile, sub.qos_profile)
                if result[0] == QoSCompatibility.ERROR:
                    problems.append(f"{topic}: {pub.node_name} -> {sub.node_name}: {result[1]}")
    assert not problems, problems


def test_joint_states_are_reliable_and_reach_both_kinds_of_subscriber(suite):
    probe = suite[0]
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and not probe.get_publishers_info_by_topic("/joint_states"):
        time.sleep(0.1)
    (pub,) = probe.get_publishers_info_by_topic("/joint_states")
    assert pub.node_name == "sim_bridge"
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    subs = {s.node_name: s.qos_profile.reliability
            for s in probe.get_subscriptions_info_by_topic("/joint_states")}
    assert subs and all(r == ReliabilityPolicy.BEST_EFFORT for r in subs.values()), subs
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    for sub_qos in (reliable, qos_profile_sensor_data):
        # (WARNING: the graph reports some policies as unknown; ERROR would be a mismatch)
        assert qos_check_compatible(pub.qos_profile, sub_qos)[0] != QoSCompatibility.ERROR
    # and a reliable subscriber (RViz, robot_state_publisher) really gets them over DDS
    got = []
    listener = rclpy.create_node("qos_listener", context=suite[0].context)
    try:
        listener.create_subscription(JointState, "joint_states", got.append, reliable)
        from rclpy.executors import SingleThreadedExecutor

        executor = SingleThreadedExecutor(context=suite[0].context)
        executor.add_node(listener)
        executor.add_node(suite[0])  # sim_bridge: steps and publishes
        deadline = time.monotonic() + 20.0
        while not got and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        assert got and len(got[0].name) == 16
    finally:
        listener.destroy_node()
