"""The torque_predictor node over real DDS: topic output, the PredictTorques service, bad input."""

import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.duration import Duration  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros.torque_predictor_node import RELIABLE_1, TorquePredictorNode  # noqa: E402
from tmd_torque.torques.baselines import baseline_constant_nm  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques  # noqa: E402
from tmd_torque_msgs.srv import PredictTorques  # noqa: E402

NAMES = list(hand.ACTUATED_JOINT_NAMES)
TAU_BC = baseline_constant_nm()


class Harness(NodeHarness):
    SPIN_TIMEOUT_S = 3.0

    def __init__(self, ros, **params):
        self.node = TorquePredictorNode(
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        self._start(self.node, ros.create_node("predictor_tester"))
        self.torques = []
        self.tester.create_subscription(JointTorques, "torques", self.torques.append, RELIABLE_1)
        self.js_pub = self.tester.create_publisher(JointState, "joint_states",
                                                   qos_profile_sensor_data)
        self.ramp_pub = self.tester.create_publisher(GravityRamp, "gravity_ramp", RELIABLE_1)
        self.client = self.tester.create_client(PredictTorques, "predict_torques")
        assert self.client.wait_for_service(timeout_sec=5.0)
        self.spin_until(lambda: self.js_pub.get_subscription_count() > 0
                        and self.node.torque_pub.get_subscription_count() > 0)

    def stamp(self, age_s=0.0):
        return (self.tester.get_clock().now() - Duration(seconds=age_s)).to_msg()

    def joint_state(self, q=None, age_s=0.0):
        msg = JointState()
        msg.header.stamp = self.stamp(age_s)
        msg.name = NAMES
        msg.position = list(np.zeros(12) if q is None else q)
        self.js_pub.publish(msg)

    def ramp(self, f_g, state=GravityRamp.STATE_RAMPING, age_s=0.0):
        msg = GravityRamp()
        msg.header.stamp = self.stamp(age_s)
        msg.state, msg.f_g_estimate_n = state, f_g
        self.ramp_pub.publish(msg)

    def feed_and_collect(self, feed, duration_s=0.5):
        self.torques.clear()
        deadline = time.monotonic() + duration_s
        while time.monotonic() < deadline:
            feed()
            self.spin_until(lambda: False, 0.02)
        return list(self.torques)

    def call(self, request):
        future = self.client.call_async(request)
        assert self.spin_until(future.done)
        return future.result()



@pytest.fixture
def fixed_f_g(ros):
    h = Harness(ros, predictor="baseline_scaled", f_g_source="parameter", f_g_n=5.0)
    yield h
    h.close()


@pytest.fixture
def ramp_f_g(ros):
    h = Harness(ros, predictor="baseline_scaled", f_g_source="gravity_ramp")
    yield h
    h.close()


def test_topic_publishes_scaled_baseline_for_parameter_f_g(fixed_f_g):
    out = fixed_f_g.feed_and_collect(fixed_f_g.joint_state)
    assert len(out) >= 5
    msg = out[-1]
    assert list(msg.joint_names) == NAMES and msg.predictor == "baseline_scaled"
    np.testing.assert_allclose(msg.effort_nm, 0.5 * TAU_BC)  # (5 N / 10 N) tau_bc
    assert msg.f_g_n == 5.0 and not msg.clamped and msg.compute_time_s >= 0.0


def test_no_torques_without_fresh_joint_states(fixed_f_g):
    assert fixed_f_g.feed_and_collect(lambda: None, 0.3) == []
    assert fixed_f_g.feed_and_collect(lambda: fixed_f_g.joint_state(age_s=1.0), 0.3) == []
    q = np.zeros(12)
    q[0] = np.nan
    assert fixed_f_g.feed_and_collect(lambda: fixed_f_g.joint_state(q), 0.3) == []


def test_ramp_estimate_drives_the_torques(ramp_f_g):
    def feed():
        ramp_f_g.joint_state()
        ramp_f_g.ramp(8.0)
    out = ramp_f_g.feed_and_collect(feed)
    assert out, "no torques for an active ramp"
    np.testing.assert_allclose(out[-1].effort_nm, 0.8 * TAU_BC)
    assert out[-1].f_g_n == 8.0


@pytest.mark.parametrize("ramp_kw", [dict(state=GravityRamp.STATE_IDLE), dict(age_s=2.0),
                                     dict(f_g=float("nan"))])
def test_idle_stale_or_bad_ramp_gives_no_torques(ramp_f_g, ramp_kw):
    kw = dict(f_g=8.0)
    kw.update(ramp_kw)

    def feed():
        ramp_f_g.joint_state()
        ramp_f_g.ramp(**kw)
    assert ramp_f_g.feed_and_collect(feed, 0.3) == []


def test_clamped_torques_over_high_f_g(ros):
    h = Harness(ros, predictor="baseline_scaled", f_g_source="parameter", f_g_n=30.0)
    try:
        out = h.feed_and_collect(h.joint_state)
        assert out and out[-1].clamped
        tau = np.asarray(out[-1].effort_nm)
        assert np.all(tau <= hand.TAU_MAX_NM) and np.all(tau >= hand.TAU_MIN_NM)
        np.testing.assert_allclose(tau, np.minimum(3.0 * TAU_BC, hand.TAU_MAX_NM))
    finally:
        h.close()


def _request(**kw):
    req = PredictTorques.Request()
    req.grasp_state.joint_names = kw.get("names", NAMES)
    req.grasp_state.position_rad = kw.get("q", [0.1] * 12)
    req.grasp_state.f_g_n = kw.get("f_g", 2.0)
    req.grasp_state.hand_pose.orientation.w = kw.get("qw", 1.0)
    return req


def test_service_predicts(fixed_f_g):
    res = fixed_f_g.call(_request(f_g=2.0))
    assert res.success, res.message
    np.testing.assert_allclose(res.torques.effort_nm, 0.2 * TAU_BC)
    assert res.torques.predictor == "baseline_scaled" and res.torques.f_g_n == 2.0


@pytest.mark.parametrize("kw", [dict(q=[float("nan")] * 12), dict(q=[0.1] * 11),
                                dict(names=NAMES[:-1] + ["bogus"]), dict(f_g=-3.0),
                                dict(f_g=float("inf")), dict(qw=0.5)])
def test_service_rejects_malformed_requests(fixed_f_g, kw):
    res = fixed_f_g.call(_request(**kw))
    assert not res.success and res.message.startswith("rejected")
    assert len(res.torques.effort_nm) == 0
    # and the node keeps serving
    assert fixed_f_g.call(_request()).success
