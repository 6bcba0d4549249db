"""The recorder as a process: it records the suite's topics over DDS and writes the rosbag2 bag
on stop, with the QoS each topic's publishers offer (latched topics stay latched on replay)."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
from ament_index_python.packages import get_package_prefix  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from tmd_torque.ros import bag  # noqa: E402
from tmd_torque.ros.recorder_node import (  # noqa: E402
    QOS_BY_ROLE,
    offered_qos_and_hash,
    suite_offered_qos,
)
from tmd_torque.ros.suite import EPISODE_TOPICS  # noqa: E402
from tmd_torque_msgs.msg import JointTorques  # noqa: E402


def test_recorder_process_writes_the_episode(ros, tmp_path):
    out = tmp_path / "episode"
    exe = os.path.join(get_package_prefix("tmd_torque"), "lib", "tmd_torque", "recorder")
    proc = subprocess.Popen([exe, "--ros-args", "-p", f"output:={out}",
                             "-p", "topics:=[joint_states, torques, sim_bridge/scenario]",
                             "-p", "scenario.object_spec:=box:0.05,0.05,0.1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = ros.create_node("recorder_feeder")
    try:
        # the writer keeps 100 samples: a recorder process stalled by a busy machine still gets
        # every one (with a shallow writer history a stalled reader loses the oldest)
        tau_pub = node.create_publisher(JointTorques, "torques", QOS_BY_ROLE["reliable"])
        js_pub = node.create_publisher(JointState, "joint_states", QOS_BY_ROLE["sensor"])
        # latched, published before the recorder subscribes: transient local delivers it late
        sc_pub = node.create_publisher(String, "sim_bridge/scenario", QOS_BY_ROLE["latched"])
        sc_pub.publish(String(data='{"object": "box"}'))
        deadline = time.monotonic() + 30
        while (tau_pub.get_subscription_count() == 0 or js_pub.get_subscription_count() == 0) \
                and time.monotonic() < deadline:
            time.sleep(0.05)
        assert tau_pub.get_subscription_count() > 0, "recorder did not subscribe"
        # Discovery is asymmetric: the writer sees the reader before the reader knows the writer,
        # and a best-effort reader drops samples of writers it does not know yet. Give the
        # recorder's side time to finish discovery (CI machines are busy).
        time.sleep(1.0)
        for i in range(20):
            msg = JointTorques()
            msg.effort_nm = [float(i)]
            msg.joint_names = ["f1_j1"]
            tau_pub.publish(msg)
            js = JointState()
            js.name, js.position = ["f1_j1"], [0.01 * i]
            js_pub.publish(js)
            time.sleep(0.02)
        time.sleep(0.3)
        # written atomically at the end only: until then a .part directory
        assert not out.exists() and (tmp_path / "episode.part").is_dir()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, proc.stdout.read()
    finally:
        node.destroy_node()
        if proc.poll() is None:
            proc.kill()
    assert not (tmp_path / "episode.part").exists()
    messages = list(bag.read_bag(out))
    efforts = [m.msg.effort_nm[0] for m in messages if m.topic == "/torques"]
    assert efforts == [float(i) for i in range(20)]  # reliable: all, in order
    positions = [m.msg.position[0] for m in messages if m.topic == "/joint_states"]
    # best effort: losses are allowed, order and the late samples are not
    assert len(positions) >= 5 and np.all(np.diff(positions) > 0)
    assert positions[-1] == pytest.approx(0.19)
    assert [m.msg.data for m in messages if m.topic == "/sim_bridge/scenario"] == \
        ['{"object": "box"}']
    assert bag.read_custom_data(out)["scenario.object_spec"] == "box:0.05,0.05,0.1"
    # what the feeder's publishers offered (from the graph, as rosbag2 records it)
    topics = {e["topic_metadata"]["name"]: e["topic_metadata"]
              for e in bag.bag_info(out)["topics_with_message_count"]}
    (sc_qos,) = topics["/sim_bridge/scenario"]["offered_qos_profiles"]
    assert (sc_qos["reliability"], sc_qos["durability"]) == ("reliable", "transient_local")
    (js_qos,) = topics["/joint_states"]["offered_qos_profiles"]
    assert js_qos["reliability"] == "best_effort"
    assert topics["/torques"]["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert topics["/torques"]["type_description_hash"] == bag.type_description_hash(
        "tmd_torque_msgs/msg/JointTorques")  # the publisher's hash is rosidl's


def test_recorder_refuses_unknown_topics_and_missing_output(tmp_path):
    exe = os.path.join(get_package_prefix("tmd_torque"), "lib", "tmd_torque", "recorder")
    for args in (["-p", "topics:=[nope]", "-p", f"output:={tmp_path / 'x'}"], []):
        out = subprocess.run([exe, "--ros-args", *args], capture_output=True, text=True,
                             timeout=30)
        assert out.returncode != 0
        assert "topics: 'nope' is not one of" in out.stderr + out.stdout or \
            "'output'" in out.stderr + out.stdout


def test_suite_offered_qos_is_the_nodes():
    """The QoS recorded for a topic whose publishers are not in the graph: the publishing nodes'
    own constants."""
    from tmd_torque.ros import (
        impedance_node,
        sim_bridge_node,
        state_publisher_node,
        torque_predictor_node,
        voxelizer_node,
    )

    expected = {
        "joint_states": sim_bridge_node.JOINT_STATES_QOS,
        "object_pose": qos_profile_sensor_data,
        "hand_pose": qos_profile_sensor_data,
        "hand_pose_world": qos_profile_sensor_data,
        "lift_pose": qos_profile_sensor_data,
        "contact_markers": sim_bridge_node.RELIABLE_1,
        "sim_bridge/scenario": sim_bridge_node.LATCHED,
        "torques": torque_predictor_node.RELIABLE_1,
        "hand_position_controller/commands": impedance_node.COMMANDS_QOS,
        "gravity_ramp": impedance_node.COMMANDS_QOS,
        "sdf_grid": voxelizer_node.GRID_QOS,
        "/tf": state_publisher_node.TF_QOS,
        "/tf_static": state_publisher_node.LATCHED_QOS,
        "robot_description": state_publisher_node.LATCHED_QOS,
    }
    for topic, qos in expected.items():
        assert suite_offered_qos(topic) == qos, topic
    for topic in EPISODE_TOPICS:  # every episode topic has one
        assert suite_offered_qos(topic).reliability is not None
    profiles, type_hash = offered_qos_and_hash("sdf_grid", "tmd_torque_msgs/msg/SdfGrid", [])
    assert profiles == [voxelizer_node.GRID_QOS]
    assert type_hash == bag.type_description_hash("tmd_torque_msgs/msg/SdfGrid")
