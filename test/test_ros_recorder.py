"""The recorder as a process: it records the suite's topics over DDS and writes the bag on stop."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
from ament_index_python.packages import get_package_prefix  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from tmd_torque.ros import bag  # noqa: E402
from tmd_torque.ros.recorder_node import QOS_BY_ROLE  # noqa: E402
from tmd_torque_msgs.msg import JointTorques  # noqa: E402


def test_recorder_process_writes_the_episode(ros, tmp_path):
    out = tmp_path / "episode.mcap"
    exe = os.path.join(get_package_prefix("tmd_torque"), "lib", "tmd_torque", "recorder")
    proc = subprocess.Popen([exe, "--ros-args", "-p", f"output:={out}",
                             "-p", "topics:=[joint_states, torques]",
                             "-p", "scenario.object_spec:=box:0.05,0.05,0.1"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = ros.create_node("recorder_feeder")
    try:
        # the writer keeps 100 samples: a recorder process stalled by a busy machine still gets
        # every one (with a shallow writer history a stalled reader loses the oldest)
        tau_pub = node.create_publisher(JointTorques, "torques", QOS_BY_ROLE["reliable"])
        js_pub = node.create_publisher(JointState, "joint_states", QOS_BY_ROLE["sensor"])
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
        assert not out.exists()  # written atomically at the end only
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0, proc.stdout.read()
    finally:
        node.destroy_node()
        if proc.poll() is None:
            proc.kill()
    messages = list(bag.read_bag(out))
    efforts = [m.msg.effort_nm[0] for m in messages if m.topic == "/torques"]
    assert efforts == [float(i) for i in range(20)]  # reliable: all, in order
    positions = [m.msg.position[0] for m in messages if m.topic == "/joint_states"]
    # best effort: losses are allowed, order and the late samples are not
    assert len(positions) >= 5 and np.all(np.diff(positions) > 0)
    assert positions[-1] == pytest.approx(0.19)
    assert bag.read_metadata(out)["scenario"]["object_spec"] == "box:0.05,0.05,0.1"


def test_recorder_refuses_unknown_topics_and_missing_output(tmp_path):
    exe = os.path.join(get_package_prefix("tmd_torque"), "lib", "tmd_torque", "recorder")
    for args in (["-p", "topics:=[nope]", "-p", f"output:={tmp_path / 'x.mcap'}"], []):
        out = subprocess.run([exe, "--ros-args", *args], capture_output=True, text=True,
                             timeout=30)
        assert out.returncode != 0
        assert "unknown episode topics" in out.stderr + out.stdout or \
            "'output'" in out.stderr + out.stdout
