"""Parameters of live nodes over real DDS, set through the standard ~/set_parameters service (what
`ros2 param set` and rqt_reconfigure call): a managed node takes any parameter while
unconfigured or inactive (the pattern cleanup -> set -> configure works), refuses a structural
one while active with the reason, takes a dynamic one while active and applies it at once; a
value outside its range or of the wrong type is refused in every state; a plain node refuses its
read-only parameters and applies its dynamic ones."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from tmd_torque.ros.impedance_node import COMMANDS_QOS, ImpedanceSetpointNode  # noqa: E402
from tmd_torque.ros.lifecycle import LifecycleClient  # noqa: E402
from tmd_torque.ros.torque_predictor_node import RELIABLE_1, TorquePredictorNode  # noqa: E402
from tmd_torque.torques.baselines import baseline_constant_nm  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques  # noqa: E402


class Harness(NodeHarness):
    SPIN_TIMEOUT_S = 30.0

    def __init__(self, ros, node):
        self._start(node, ros.create_node("param_tester"))
        self.name = node.get_name()
        self.lifecycle = LifecycleClient(self.tester,
                                         lambda future, t: self.spin_until(future.done, t))
        self.params = AsyncParameterClient(self.tester, self.name)
        assert self.spin_until(lambda: self.params.services_are_ready())

    def set(self, **values):
        """(successful, reason) of one ~/set_parameters call per parameter."""
        future = self.params.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert self.spin_until(future.done)
        results = future.result().results
        assert len(results) == len(values)
        return [(r.successful, r.reason) for r in results]

    def transition(self, name):
        return self.lifecycle.transition(self.name, name)


def test_impedance_parameters_by_state(ros):
    h = Harness(ros, ImpedanceSetpointNode(parameter_overrides=[
        Parameter("autostart", value=False)]))
    try:
        # unconfigured: a structural parameter is taken, and read at configure
        assert h.set(q_m_mode="latest") == [(True, "")]
        assert h.transition("configure") == "inactive"
        assert h.node.q_m_mode == "latest"
        # inactive: taken too (read at the next configure)
        assert h.set(q_m_mode="latched") == [(True, "")]
        assert h.transition("activate") == "active"
        assert h.node.q_m_mode == "latest"  # not re-read while configured
        # active: a structural one is refused with the reason, nothing changes
        (ok, reason), = h.set(q_m_mode="latest", )
        assert not ok and "read at configure: not while active" in reason, reason
        assert h.node.get_parameter("q_m_mode").value == "latched"
        (ok, reason), = h.set(k_p_nm_per_rad=4.0)
        assert not ok and "not while active" in reason
        # active: a dynamic one is taken and applied at once
        assert h.set(**{"ramp.rate_n_per_s": 4.0, "max_joint_state_age_s": 0.3}) == \
            [(True, ""), (True, "")]
        assert h.node.ramp.config.rate_n_per_s == 4.0
        assert h.node.max_joint_state_age_s == 0.3
        # out of range, NaN, wrong type, an enum outside its choices: refused in every state
        for bad in ({"ramp.rate_n_per_s": 1e5}, {"ramp.rate_n_per_s": float("nan")},
                    {"max_torque_age_s": 1}, {"tau_max_nm": [1.0] * 11 + [99.0]}):
            (ok, reason), = h.set(**bad)
            assert not ok and reason, bad
        assert h.node.ramp.config.rate_n_per_s == 4.0
        # the lifecycle pattern: deactivate, cleanup, set, configure, activate
        assert h.transition("deactivate") == "inactive"
        assert h.transition("cleanup") == "unconfigured"
        (ok, reason), = h.set(q_m_mode="bogus")
        assert not ok and "'bogus' is not one of ['latched', 'latest']" in reason
        assert h.set(q_m_mode="latest", **{"ramp.f_g_start_n": 1.5}) == [(True, "")] * 2
        assert h.transition("configure") == "inactive"
        assert h.transition("activate") == "active"
        assert h.node.q_m_mode == "latest" and h.node.ramp.config.f_g_start_n == 1.5
    finally:
        h.close()


def test_a_dynamic_ramp_rate_shows_in_the_published_ramp(ros):
    """The ramp rate changed while the ramp runs: the published estimate's slope over its own
    stamps is the new rate (an independent reading of the effect)."""
    h = Harness(ros, ImpedanceSetpointNode(parameter_overrides=[
        Parameter("ramp.f_g_start_n", value=0.5),
        # no torque source here: the ramp rises without them (the default waits for them)
        Parameter("ramp.wait_for_torques", value=False)]))
    ramps = []
    h.tester.create_subscription(GravityRamp, "gravity_ramp", ramps.append, COMMANDS_QOS)
    start = h.tester.create_client(Trigger, "impedance_setpoint/start_ramp")
    try:
        assert h.spin_until(start.service_is_ready)
        future = start.call_async(Trigger.Request())
        assert h.spin_until(future.done) and future.result().success
        assert h.set(**{"ramp.rate_n_per_s": 0.25}) == [(True, "")]
        n = len(ramps)
        assert h.spin_until(lambda: len(ramps) >= n + 10)
        ramping = [m for m in ramps[n:] if m.state == GravityRamp.STATE_RAMPING]
        assert len(ramping) >= 2
        a, b = ramping[0], ramping[-1]
        t = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in (a, b)]
        slope = (b.f_g_estimate_n - a.f_g_estimate_n) / (t[1] - t[0])
        assert slope == pytest.approx(0.25, rel=0.05), slope
    finally:
        h.close()


def test_predictor_f_g_and_rate_are_dynamic(ros):
    from sensor_msgs.msg import JointState

    from tmd_torque.hand import description as hand

    h = Harness(ros, TorquePredictorNode(parameter_overrides=[
        Parameter("predictor", value="baseline_scaled"), Parameter("f_g_source", value="parameter"),
        Parameter("f_g_n", value=5.0), Parameter("max_input_age_s", value=1.0)]))
    torques = []
    h.tester.create_subscription(JointTorques, "torques", torques.append, RELIABLE_1)
    js = h.tester.create_publisher(JointState, "joint_states", 10)

    def feed(n_msgs):
        for _ in range(n_msgs):
            msg = JointState()
            msg.header.stamp = h.tester.get_clock().now().to_msg()
            msg.name = list(hand.ACTUATED_JOINT_NAMES)
            msg.position = [0.0] * 12
            js.publish(msg)
            h.spin_for(0.02)

    try:
        assert h.node.is_active
        feed(20)
        assert torques
        np.testing.assert_allclose(torques[-1].effort_nm, 0.5 * baseline_constant_nm())
        assert h.set(f_g_n=8.0, publish_rate_hz=20.0) == [(True, "")] * 2
        assert h.node.timer.timer_period_ns == 50_000_000
        n = len(torques)
        feed(20)
        assert len(torques) > n
        np.testing.assert_allclose(torques[-1].effort_nm, 0.8 * baseline_constant_nm())
        (ok, reason), = h.set(predictor="baseline_constant")
        assert not ok and "read at configure: not while active" in reason
        (ok, reason), = h.set(f_g_n=5000.0)
        assert not ok and "out of range" in reason
        (ok, reason), = h.set(realtime_priority=10)
        assert not ok and "read-only" in reason
    finally:
        h.close()


def test_plain_node_read_only_and_dynamic(ros):
    from tmd_torque.ros.voxelizer_node import VoxelizerNode

    h = Harness(ros, VoxelizerNode())
    try:
        (ok, reason), = h.set(**{"grid.resolution_m": 0.004})
        assert not ok and "read-only" in reason
        assert h.set(min_object_points=50, max_pose_age_s=0.8) == [(True, "")] * 2
        assert h.node.min_object_points == 50 and h.node.max_pose_age == 0.8
        (ok, reason), = h.set(min_object_points=2)
        assert not ok and "out of range" in reason.lower()
        assert h.node.min_object_points == 50
    finally:
        h.close()


def test_a_misspelt_override_is_named(ros):
    """rclpy ignores an override nobody declares; the node names it (a config typo), but not
    the shared parameters every node receives through /**."""
    from tmd_torque.ros.voxelizer_node import VoxelizerNode

    node = VoxelizerNode(parameter_overrides=[
        Parameter("max_pose_age_sec", value=0.3), Parameter("k_p_nm_per_rad", value=5.0),
        Parameter("min_object_points", value=40)])
    try:
        assert node.params.unknown_overrides() == ["max_pose_age_sec"]
        assert node.min_object_points == 40
    finally:
        node.destroy_node()
