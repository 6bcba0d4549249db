"""The impedance_setpoint node over real DDS: Eq. (8) set-points, bad input, the gravity ramp.

The node under test and a tester node run in one executor; messages travel through the rmw
(Fast DDS), not through Python calls.
"""


import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros.impedance_node import COMMANDS_QOS, ImpedanceSetpointNode  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques  # noqa: E402

NAMES = list(hand.ACTUATED_JOINT_NAMES)
K_P = [2.0 + 0.5 * i for i in range(12)]  # distinct per joint: catches ordering mistakes


class Harness(NodeHarness):
    def __init__(self, ros, **overrides):
        params = [Parameter("k_p_nm_per_rad", value=K_P),
                  Parameter("ramp.rate_n_per_s", value=4.0),
                  Parameter("ramp.f_g_max_n", value=6.0),
                  Parameter("max_joint_state_age_s", value=0.5),
                  # the ramp's own tests run it without torques (the default waits for them:
                  # test_ramp_waits_for_torques)
                  Parameter("ramp.wait_for_torques", value=False)]
        params += [Parameter(k, value=v) for k, v in overrides.items()]
        self.node = ImpedanceSetpointNode(parameter_overrides=params)
        self._start(self.node, ros.create_node("impedance_tester"))
        self.commands, self.ramps = [], []
        self.tester.create_subscription(Float64MultiArray, "hand_position_controller/commands",
                                        lambda m: self.commands.append(np.array(m.data)),
                                        COMMANDS_QOS)
        self.tester.create_subscription(GravityRamp, "gravity_ramp", self.ramps.append,
                                        COMMANDS_QOS)
        self.js_pub = self.tester.create_publisher(JointState, "joint_states",
                                                   qos_profile_sensor_data)
        self.tau_pub = self.tester.create_publisher(JointTorques, "torques", COMMANDS_QOS)
        self.pose_pub = self.tester.create_publisher(PoseStamped, "lift_pose",
                                                     qos_profile_sensor_data)
        self.spin_until(lambda: self.tau_pub.get_subscription_count() > 0
                        and self.js_pub.get_subscription_count() > 0
                        and self.node.cmd_pub.get_subscription_count() > 0)

    def now(self, offset_s=0.0):
        return (self.tester.get_clock().now() + Duration(seconds=offset_s)).to_msg() \
            if offset_s >= 0 else (self.tester.get_clock().now()
                                   - Duration(seconds=-offset_s)).to_msg()

    def send_joint_state(self, q, names=NAMES, stamp=None):
        msg = JointState()
        msg.header.stamp = stamp or self.now()
        msg.name = list(names)
        msg.position = [float(v) for v in q]
        before = self.node.rejections["joint_state"]
        self.js_pub.publish(msg)
        sent_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        # wait until the node has taken it (or rejected it)
        assert self.spin_until(lambda: self.node.q_m_stamp_s == sent_s
                               or self.node.rejections["joint_state"] > before)

    def send_torques(self, tau, names=NAMES, stamp=None, f_g_n=1.0):
        msg = JointTorques()
        msg.header.stamp = stamp or self.now()
        msg.joint_names = list(names)
        msg.effort_nm = [float(v) for v in tau]
        msg.f_g_n = f_g_n
        msg.predictor = "test"
        self.tau_pub.publish(msg)

    def expect_command(self, timeout_s=2.0):
        n = len(self.commands)
        assert self.spin_until(lambda: len(self.commands) > n, timeout_s), "no set-point arrived"
        return self.commands[-1]

    def expect_no_command(self, wait_s=0.4):
        n = len(self.commands)
        self.spin_for(wait_s)
        assert len(self.commands) == n, "a set-point was published from bad input"



@pytest.fixture
def harness(ros):
    h = Harness(ros)
    yield h
    h.close()


def test_setpoint_is_eq8_per_joint(harness):
    rng = np.random.default_rng(3)
    q_m = rng.uniform(hand.Q_MIN_RAD, hand.Q_MAX_RAD)  # anywhere in the joint range
    tau = rng.uniform(-3.0, 3.0, 12)  # some beyond the limits
    harness.send_joint_state(q_m)
    perm = rng.permutation(12)  # the message may list joints in any order
    harness.send_torques(tau[perm], names=[NAMES[i] for i in perm])
    q_d = harness.expect_command()
    for i in range(12):  # independent Eq. (8) with the clamp, element by element
        tau_i = min(max(tau[i], hand.TAU_MIN_NM[i]), hand.TAU_MAX_NM[i])
        assert q_d[i] == pytest.approx(tau_i / K_P[i] + q_m[i], abs=1e-12)


def test_joint_states_with_extra_joints_are_accepted(harness):
    q16 = hand.Q_MIN_FULL_RAD + np.linspace(0.05, 0.95, 16) * (hand.Q_MAX_FULL_RAD
                                                                - hand.Q_MIN_FULL_RAD)
    harness.send_joint_state(q16, names=hand.JOINT_NAMES)
    harness.send_torques(np.zeros(12))
    q_d = harness.expect_command()
    np.testing.assert_allclose(q_d, q16[hand.ACTUATED_TO_FULL_INDEX])


@pytest.mark.parametrize("case", ["nan", "inf", "short", "unknown_name", "missing_name",
                                  "duplicate_name", "stale", "unstamped", "future", "bad_f_g"])
def test_bad_torques_publish_nothing(harness, case):
    harness.send_joint_state(np.zeros(12))
    tau, names, stamp, f_g = np.full(12, 0.5), list(NAMES), None, 1.0
    if case == "nan":
        tau[4] = np.nan
    elif case == "inf":
        tau[0] = np.inf
    elif case == "short":
        tau = tau[:11]
    elif case == "unknown_name":
        names[3] = "f9_j0"
    elif case == "missing_name":
        tau, names = tau[:11], names[:11]
    elif case == "duplicate_name":
        names[1] = names[0]
    elif case == "stale":
        stamp = harness.now(-2.0)
    elif case == "unstamped":
        from builtin_interfaces.msg import Time
        stamp = Time()
    elif case == "future":
        stamp = harness.now(+2.0)
    elif case == "bad_f_g":
        f_g = float("nan")
    before = sum(harness.node.rejections.values())
    harness.send_torques(tau, names=names, stamp=stamp, f_g_n=f_g)
    harness.expect_no_command()
    assert sum(harness.node.rejections.values()) == before + 1
    # the pipe itself works: a good message right after produces a set-point (with a fresh
    # joint state: on a loaded machine the first may be older than max_joint_state_age_s by now)
    harness.send_joint_state(np.zeros(12))
    harness.send_torques(np.full(12, 0.5))
    harness.expect_command()


def test_stale_or_missing_joint_state_publishes_nothing(harness):
    harness.send_torques(np.zeros(12))  # no joint state yet
    harness.expect_no_command()
    assert harness.node.rejections["no_joint_state"] == 1
    harness.send_joint_state(np.zeros(12), stamp=harness.now(-1.0))  # rejected on arrival
    harness.send_torques(np.zeros(12))
    harness.expect_no_command()
    harness.send_joint_state(np.zeros(12))
    harness.spin_for(0.7)  # the accepted joint state ages past max_joint_state_age_s (0.5 s)
    harness.send_torques(np.zeros(12))
    harness.expect_no_command()
    assert harness.node.rejections["stale_joint_state"] >= 1
    harness.send_joint_state(np.zeros(12))
    harness.send_torques(np.zeros(12))
    harness.expect_command()


def test_nan_joint_state_is_ignored(harness):
    q = np.zeros(12)
    q[2] = np.nan
    harness.send_joint_state(q)
    harness.send_torques(np.zeros(12))
    harness.expect_no_command()


def _call(harness, service):
    client = harness.tester.create_client(Trigger, f"impedance_setpoint/{service}")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert harness.spin_until(future.done)
    return future.result()


def test_ramp_rises_stops_on_measured_lift(harness):
    assert _call(harness, "start_ramp").success
    assert not _call(harness, "start_ramp").success  # already running
    harness.spin_for(0.5)
    rising = [r.f_g_estimate_n for r in harness.ramps if r.state == GravityRamp.STATE_RAMPING]
    assert len(rising) > 5 and rising[-1] > rising[0]
    assert all(b >= a for a, b in zip(rising, rising[1:], strict=False))
    for z in (0.0, 0.002, 0.01):  # the lifted body rises 10 mm
        pose = PoseStamped()
        pose.header.stamp = harness.now()
        pose.pose.position.z = z
        harness.pose_pub.publish(pose)
        harness.spin_for(0.1)
    assert harness.spin_until(lambda: harness.ramps[-1].state == GravityRamp.STATE_LIFTED)
    frozen = harness.ramps[-1].f_g_estimate_n
    harness.spin_for(0.3)
    assert harness.ramps[-1].f_g_estimate_n == frozen
    assert harness.ramps[-1].state == GravityRamp.STATE_LIFTED


def test_lift_freezes_the_ramp_at_the_poses_stamp(harness):
    """A lift pose that arrives late freezes the estimate at its own stamp (the measurement's
    time), not at the time it is processed: the estimate then is the ramp's at that stamp."""
    assert _call(harness, "start_ramp").success
    pose = PoseStamped()
    pose.header.stamp = harness.now()
    harness.pose_pub.publish(pose)  # z0 = 0
    harness.spin_for(0.6)
    pose.header.stamp = harness.now(-0.3)  # measured 0.3 s ago, within the ramp
    pose.pose.position.z = 0.01
    harness.pose_pub.publish(pose)
    assert harness.spin_until(lambda: harness.ramps[-1].state == GravityRamp.STATE_LIFTED)
    rising = [(r.header.stamp.sec + 1e-9 * r.header.stamp.nanosec, r.f_g_estimate_n)
              for r in harness.ramps if r.state == GravityRamp.STATE_RAMPING]
    t_pose = pose.header.stamp.sec + 1e-9 * pose.header.stamp.nanosec
    expected = float(np.interp(t_pose, *zip(*rising, strict=True)))
    frozen = harness.ramps[-1].f_g_estimate_n
    # the ramp's messages are stamped as it updates: 4 N/s x a few ms between the two
    assert frozen == pytest.approx(expected, abs=0.05)
    assert frozen < rising[-1][1] - 0.5  # 0.3 s x 4 N/s below the latest rising estimate
    assert harness.node.rejections["lift_pose_stamp"] == 0


def test_lift_pose_stamped_before_the_ramp_counts_at_now(harness):
    assert _call(harness, "start_ramp").success
    pose = PoseStamped()
    pose.header.stamp = harness.now()
    harness.pose_pub.publish(pose)
    harness.spin_for(0.3)
    pose.header.stamp = harness.now(-5.0)  # another clock, or long before the ramp started
    pose.pose.position.z = 0.01
    harness.pose_pub.publish(pose)
    assert harness.spin_until(lambda: harness.ramps[-1].state == GravityRamp.STATE_LIFTED)
    rising = [r.f_g_estimate_n for r in harness.ramps if r.state == GravityRamp.STATE_RAMPING]
    assert harness.ramps[-1].f_g_estimate_n >= rising[-1]  # at now, not at the ramp's start
    assert harness.node.rejections["lift_pose_stamp"] == 1


def test_lift_pose_stamped_at_the_ramps_start_is_on_its_clock(harness):
    """A pose stamped at the ramp's start instant (its baseline, as sim_bridge's first pose
    after the start can be) is on the ramp's clock, although sec + nanosec * 1e-9 and the
    clock's nanoseconds * 1e-9 differ by an ulp in about 40 % of instants (2.4e-7 s at
    today's wall-clock seconds): stamped 0.5 us before the start, it still counts."""
    from rclpy.time import Time

    assert _call(harness, "start_ramp").success
    t0 = harness.node.ramp.history[0][0]
    pose = PoseStamped()
    pose.header.stamp = Time(nanoseconds=round(t0 * 1e9) - 500).to_msg()
    harness.pose_pub.publish(pose)
    assert harness.spin_until(lambda: harness.node.lift_z0_m is not None)
    harness.spin_for(0.1)
    assert harness.node.rejections["lift_pose_stamp"] == 0


def test_ramp_waits_for_torques(ros):
    """ramp.wait_for_torques (the default): started, the ramp holds F_start until set-points
    are sent from torques; it rises while they are, and holds again once the latest is older
    than max_torque_age_s."""
    h = Harness(ros, **{"ramp.wait_for_torques": True, "max_torque_age_s": 0.2})
    try:
        assert _call(h, "start_ramp").success
        h.spin_for(0.5)
        ramping = [r for r in h.ramps if r.state == GravityRamp.STATE_RAMPING]
        assert len(ramping) > 5 and {r.f_g_estimate_n for r in ramping} == {0.5}
        assert "waiting for torques" in ramping[-1].reason
        h.send_joint_state(np.zeros(12))
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # torques at about 50 Hz, each with a fresh state
            h.send_joint_state(np.zeros(12))
            h.send_torques(np.zeros(12))
            h.expect_command()
        rising = h.ramps[-1].f_g_estimate_n
        assert rising > 0.5 + 4.0 * 0.3  # 4 N/s over at least 0.3 s of the 1 s
        h.spin_for(0.8)  # no torques: 0.2 s of gap at most, then it holds
        held = h.ramps[-1].f_g_estimate_n
        assert held <= rising + 4.0 * 0.3
        h.spin_for(0.3)
        assert h.ramps[-1].f_g_estimate_n == held
        assert h.ramps[-1].state == GravityRamp.STATE_RAMPING
    finally:
        h.close()


def test_ramp_never_exceeds_its_maximum(harness):
    assert _call(harness, "start_ramp").success
    harness.spin_until(lambda: harness.ramps and
                       harness.ramps[-1].state == GravityRamp.STATE_SATURATED, 5.0)
    assert harness.ramps[-1].state == GravityRamp.STATE_SATURATED
    assert max(r.f_g_estimate_n for r in harness.ramps) == pytest.approx(6.0)
    assert _call(harness, "reset_ramp").success
    harness.spin_for(0.1)
    assert harness.ramps[-1].state == GravityRamp.STATE_IDLE


def test_limit_parameters_can_only_tighten(ros):
    wide = Harness(ros, tau_max_nm=[10.0] * 12, tau_min_nm=[-10.0] * 12)
    try:
        np.testing.assert_allclose(wide.node.tau_max, hand.TAU_MAX_NM)
        wide.send_joint_state(np.zeros(12))
        wide.send_torques(np.full(12, 9.0))
        q_d = wide.expect_command()
        np.testing.assert_allclose(q_d * np.array(K_P), hand.TAU_MAX_NM)
    finally:
        wide.close()


def test_q_m_is_latched_until_relatch(harness):
    q1, q2 = np.full(12, 0.1), np.full(12, 0.15)
    tau = np.full(12, 0.5)
    harness.send_joint_state(q1)
    harness.send_torques(tau)
    np.testing.assert_allclose(harness.expect_command(), tau / np.array(K_P) + q1)
    harness.send_joint_state(q2)  # the fingers moved a little: Eq. (8) keeps the latched q_m
    harness.send_torques(tau)
    np.testing.assert_allclose(harness.expect_command(), tau / np.array(K_P) + q1)
    q2 = np.full(12, 0.4)
    assert _call(harness, "latch").success
    harness.send_joint_state(q2)
    harness.send_torques(tau)
    np.testing.assert_allclose(harness.expect_command(), tau / np.array(K_P) + q2)
    assert _call(harness, "start_ramp").success  # a new ramp also re-latches
    q3 = np.full(12, 0.2)
    harness.send_joint_state(q3)
    harness.send_torques(tau)
    np.testing.assert_allclose(harness.expect_command(), tau / np.array(K_P) + q3)


def test_latest_mode_follows_every_joint_state(ros):
    h = Harness(ros, q_m_mode="latest")
    try:
        tau = np.full(12, 0.5)
        for q in (np.full(12, 0.1), np.full(12, 0.4)):
            h.send_joint_state(q)
            h.send_torques(tau)
            np.testing.assert_allclose(h.expect_command(), tau / np.array(K_P) + q)
    finally:
        h.close()


def test_setpoint_keeps_the_torque_at_the_measured_q_within_limits(harness):
    """A finger that moved far from the latched q_m: the set-point is limited so that
    k_p (q_d - q_measured) stays within the limits (checked joint by joint)."""
    q1 = np.zeros(12)
    harness.send_joint_state(q1)
    harness.send_torques(np.full(12, 0.9))
    harness.expect_command()
    q_far = np.full(12, -0.5)  # pushed 0.5 rad open: k_p * 0.5 rad is beyond every limit
    harness.send_joint_state(q_far)
    tau = np.full(12, 0.9)
    harness.send_torques(tau)
    q_d = harness.expect_command()
    for i in range(12):
        applied = K_P[i] * (q_d[i] - q_far[i])
        assert hand.TAU_MIN_NM[i] - 1e-9 <= applied <= hand.TAU_MAX_NM[i] + 1e-9
        unclipped = min(tau[i], hand.TAU_MAX_NM[i]) / K_P[i] + q1[i]
        assert q_d[i] == pytest.approx(min(unclipped, q_far[i] + hand.TAU_MAX_NM[i] / K_P[i]))
    assert harness.node.safety_clipped_count >= 1
