"""impedance_setpoint over real DDS against physically absurd input and a restarted hand
(issue 12): joint angles far outside the range, torques that only a bug produces, a new hand
epoch, a service handler that fails."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_ros_impedance_node import K_P, NAMES, Harness  # noqa: E402

from tmd_torque import bounds  # noqa: E402
from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.qos import LATCHED  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, HandEpoch  # noqa: E402

Q_MID = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)


@pytest.fixture
def harness(ros):
    h = Harness(ros)
    yield h
    h.close()


def _call(harness, service):
    client = harness.tester.create_client(Trigger, f"impedance_setpoint/{service}")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert harness.spin_until(future.done)
    return future.result()


@pytest.mark.parametrize("q_bad", [100.0, 1e11, -1e11])
def test_joint_angle_far_outside_the_range_is_rejected(harness, q_bad):
    harness.send_joint_state(Q_MID)
    q = Q_MID.copy()
    q[4] = q_bad
    before = harness.node.rejections["joint_state"]
    harness.send_joint_state(q)
    assert harness.node.rejections["joint_state"] == before + 1
    np.testing.assert_array_equal(harness.node.q_m, Q_MID)  # the valid one is kept
    harness.send_torques(np.zeros(12))
    q_d = harness.expect_command()
    np.testing.assert_allclose(q_d, Q_MID)  # nothing of 1e11 reaches a set-point


def test_joint_angle_within_the_margin_is_accepted(harness):
    q = hand.Q_MAX_RAD + 0.9 * bounds.JOINT_RANGE_MARGIN_RAD
    harness.send_joint_state(q)
    np.testing.assert_array_equal(harness.node.q_m, q)
    q[0] = hand.Q_MAX_RAD[0] + 1.1 * bounds.JOINT_RANGE_MARGIN_RAD
    before = harness.node.rejections["joint_state"]
    harness.send_joint_state(q)
    assert harness.node.rejections["joint_state"] == before + 1


@pytest.mark.parametrize("tau_bad", [1e30, -1e30, 10.5])
def test_absurd_torques_are_rejected_not_clamped(harness, tau_bad):
    harness.send_joint_state(Q_MID)
    tau = np.full(12, 0.2)
    tau[0] = tau_bad  # f1_j0, limit 1.0 N m: 10.5 N m is above 10 x the limit
    harness.send_torques(tau)
    harness.expect_no_command()
    assert harness.node.rejections["absurd_torques"] == 1
    assert harness.node.clamped_count == 0


def test_plausible_overshoot_is_still_clamped(harness):
    harness.send_joint_state(Q_MID)
    tau = np.full(12, 0.2)
    tau[0] = 5.0  # 5 x the limit: clamped and warned, as documented
    harness.send_torques(tau)
    q_d = harness.expect_command()
    assert q_d[0] == pytest.approx(hand.TAU_MAX_NM[0] / K_P[0] + Q_MID[0])
    assert harness.node.clamped_count == 1
    assert harness.node.rejections["absurd_torques"] == 0


def test_reject_factor_is_a_parameter(ros):
    h = Harness(ros, torque_reject_factor=2.0)
    try:
        h.send_joint_state(Q_MID)
        tau = np.full(12, 0.2)
        tau[0] = 2.5  # above 2 x 1.0 N m
        h.send_torques(tau)
        h.expect_no_command()
        assert h.node.rejections["absurd_torques"] == 1
        tau[0] = 1.9
        h.send_joint_state(Q_MID)  # fresh (the first may have aged past 0.5 s under load)
        h.send_torques(tau)
        h.expect_command()
    finally:
        h.close()


def _send_epoch_state(h, q, epoch):
    """The hand's epoch on hand_epoch (as sim_bridge publishes it), then a joint state."""
    if not hasattr(h, "epoch_pub"):
        h.epoch_pub = h.tester.create_publisher(HandEpoch, "hand_epoch", LATCHED)
    h.epoch_pub.publish(conv.make_hand_epoch(epoch, stamp=h.now()))
    assert h.spin_until(lambda: h.node.hand_epoch == epoch)
    h.send_joint_state(q)
    np.testing.assert_array_equal(h.node.q_m, np.asarray(q, dtype=float))


def test_hand_restart_drops_latch_and_ramp(harness):
    q_old, q_new = Q_MID, Q_MID + 0.1
    _send_epoch_state(harness, q_old, "aaaa.0")
    assert _call(harness, "start_ramp").success
    harness.send_torques(np.full(12, 0.2))
    harness.expect_command()
    np.testing.assert_array_equal(harness.node.q_m_latched, q_old)
    assert harness.spin_until(lambda: harness.ramps
                              and harness.ramps[-1].state == GravityRamp.STATE_RAMPING)
    _send_epoch_state(harness, q_new, "bbbb.0")  # sim_bridge restarted
    assert harness.node.hand_restarts == 1
    assert harness.node.q_m_latched is None
    assert harness.spin_until(lambda: harness.ramps[-1].state == GravityRamp.STATE_IDLE)
    assert "hand restarted" in harness.ramps[-1].reason
    assert "aaaa.0 -> bbbb.0" in harness.ramps[-1].reason
    harness.spin_for(0.2)  # stays IDLE: nobody restarted the ramp
    assert harness.ramps[-1].state == GravityRamp.STATE_IDLE
    harness.send_torques(np.zeros(12))  # torques now act about the new hand state
    np.testing.assert_allclose(harness.expect_command(), q_new)
    _send_epoch_state(harness, q_new, "bbbb.0")  # same epoch again: nothing happens
    assert harness.node.hand_restarts == 1


def test_joint_states_never_count_as_restarts(harness):
    """The restart id has its own topic: an epoch-like frame_id in a joint state (the old
    convention, which a forger could use) changes nothing."""
    _send_epoch_state(harness, Q_MID, "aaaa.0")
    msg = JointState()
    msg.header.stamp = harness.now()
    msg.header.frame_id = "epoch:rogue.0"
    msg.name = list(NAMES)
    msg.position = [float(v) for v in Q_MID + 0.05]
    harness.js_pub.publish(msg)
    assert harness.spin_until(lambda: np.allclose(harness.node.q_m, Q_MID + 0.05))
    assert harness.node.hand_restarts == 0 and harness.node.hand_epoch == "aaaa.0"


def test_a_malformed_hand_epoch_is_rejected(harness):
    _send_epoch_state(harness, Q_MID, "aaaa.0")
    msg = HandEpoch()
    msg.header.stamp = harness.now()
    msg.epoch = "x" * 1000
    harness.epoch_pub.publish(msg)
    assert harness.spin_until(lambda: harness.node.rejections["hand_epoch"] == 1)
    assert harness.node.hand_restarts == 0 and harness.node.hand_epoch == "aaaa.0"


def test_a_failing_service_handler_answers_and_the_node_keeps_serving(harness):
    ramp = harness.node.ramp
    harness.node.ramp = None  # the handler now raises AttributeError inside
    res = _call(harness, "start_ramp")
    assert not res.success and "AttributeError" in res.message
    assert harness.node.rejections["internal_error"] >= 1
    harness.node.ramp = ramp
    assert _call(harness, "start_ramp").success
