"""Floods of invalid messages over real DDS (issue 12): a valid message is never lost behind
invalid ones from another writer on the same topic (the inputs keep 50 samples, rejection is
cheap), and every rejection is counted. The nodes run with pinning off (pin_publishers false):
these are the checks behind the pin, what the messages of a pinned but faulty sender meet (with
pinning on, a second writer puts the node in its safe state: test_ros_pinning.py). No
wall-clock assertions: the benchmark
(bench/bench_flood.py) measures latency; here each valid cycle must produce its set-point."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from test_ros_impedance_node import K_P, NAMES  # noqa: E402
from test_ros_impedance_node import Harness as ImpedanceHarness  # noqa: E402
from test_ros_sim_bridge import Harness as BridgeHarness  # noqa: E402

from tmd_torque import bounds  # noqa: E402
from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.node_main import ThrottledLog  # noqa: E402
from tmd_torque_msgs.msg import JointTorques  # noqa: E402

Q_MID = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)
BURST = 20  # invalid messages right behind each valid one, before the node can take any
CYCLES = 30


def test_valid_torques_and_joint_states_survive_a_burst_of_invalid_ones(ros):
    h = ImpedanceHarness(ros, pin_publishers=False)  # the checks behind the pin
    try:
        # a second writer on the same topics, as a rogue or broken node would be
        rogue = ros.create_node("rogue")
        bad_tau = rogue.create_publisher(JointTorques, "torques",
                                         QoSProfile(depth=BURST,
                                                    reliability=ReliabilityPolicy.RELIABLE))
        bad_js = rogue.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        h.executor.add_node(rogue)
        assert h.spin_until(lambda: bad_tau.get_subscription_count() > 0)
        h.send_joint_state(Q_MID)
        rng = np.random.default_rng(4)
        for _ in range(CYCLES):
            q = Q_MID + rng.uniform(-0.05, 0.05, 12)
            tau = rng.uniform(-0.5, 0.5, 12)
            js = JointState(name=NAMES, position=[float(v) for v in q])
            js.header.stamp = h.now()
            h.js_pub.publish(js)
            for _ in range(BURST):  # the valid joint state must not be pushed out
                bad = JointState(name=NAMES, position=[1e11] * 12)
                bad.header.stamp = h.now()
                bad_js.publish(bad)
            assert h.spin_until(lambda q=q: np.array_equal(h.node.q_m, q)), \
                "valid joint state lost"
            n = len(h.commands)
            h.node.q_m_latched = None  # Eq. 8 about this cycle's q (the test's reference)
            h.send_torques(tau)
            for _ in range(BURST):  # nor the valid torques
                msg = JointTorques(joint_names=NAMES, effort_nm=[float("nan")] * 12,
                                   f_g_n=1.0)
                msg.header.stamp = h.now()
                bad_tau.publish(msg)
            assert h.spin_until(lambda n=n: len(h.commands) > n), "valid cycle lost"
            h.spin_for(0.02)  # take the rest of the burst
            expect = np.clip(tau, hand.TAU_MIN_NM, hand.TAU_MAX_NM) / np.array(K_P) + q
            np.testing.assert_allclose(h.commands[n], expect, atol=1e-12)
        assert h.spin_until(lambda: h.node.rejections["torques"] >= CYCLES * BURST * 0.9)
        assert h.node.rejections["joint_state"] > 0
        rogue.destroy_node()
    finally:
        h.close()


def test_valid_setpoint_survives_a_burst_of_invalid_commands(ros):
    h = BridgeHarness(ros, pin_publishers=False)  # the checks behind the pin
    try:
        rogue = ros.create_node("rogue_cmd")
        bad = rogue.create_publisher(Float64MultiArray, "hand_position_controller/commands",
                                     QoSProfile(depth=BURST,
                                                reliability=ReliabilityPolicy.RELIABLE))
        h.executor.add_node(rogue)
        assert h.spin_until(lambda: bad.get_subscription_count() > 0)
        b = h.node.bridge
        for k in range(5):
            q_d = b.q_hold_rad + 0.002 * (k + 1)
            h.cmd_pub.publish(Float64MultiArray(data=[float(v) for v in q_d]))
            for _ in range(BURST):
                bad.publish(Float64MultiArray(data=[1e11] * 12))
            assert h.spin_until(lambda q_d=q_d: np.array_equal(b.q_setpoint_rad, q_d)), \
                "valid set-point lost"
        assert h.spin_until(lambda: h.node.rejections["command"] >= 5 * BURST * 0.9)
        rogue.destroy_node()
    finally:
        h.close()


def test_throttled_log_is_cheap_and_counts_what_it_suppresses():
    lines = []

    class Logger:
        def warning(self, text):
            lines.append(text)

    log = ThrottledLog(Logger(), period_s=3600.0)
    calls = []
    for i in range(1000):
        log.warning("k", lambda i=i: calls.append(i) or f"bad {i}")
    log.warning("other", "another reason")
    assert lines == ["bad 0", "another reason"] and calls == [0]  # formatted once
    log._next_s["k"] = 0.0
    log.warning("k", "bad again")
    assert lines[-1] == "bad again (999 more like it suppressed)"


def test_point_cloud_over_the_size_bound_is_rejected_before_reading():
    msg = PointCloud2(width=bounds.POINT_CLOUD_POINTS_MAX + 1, height=1, point_step=12)
    msg.fields = conv.make_point_cloud2(np.zeros((1, 3)), frame_id="w",
                                        stamp=conv.s_to_stamp(1.0)).fields
    with pytest.raises(conv.ConversionError, match="points >"):
        conv.point_cloud2_xyz(msg)
