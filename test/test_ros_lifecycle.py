"""impedance_setpoint and torque_predictor as managed (lifecycle) nodes over real DDS: the states
through the standard ``get_state`` service, transitions through ``change_state`` (the calls
bringup makes, ``tmd_torque.ros.lifecycle.LifecycleClient``), what each state publishes and
answers, and a configure that fails.

The node under test and a tester node run in one executor; messages and service calls travel
through the rmw (Fast DDS)."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros.impedance_node import COMMANDS_QOS, ImpedanceSetpointNode  # noqa: E402
from tmd_torque.ros.lifecycle import LifecycleClient, LifecycleError  # noqa: E402
from tmd_torque.ros.torque_predictor_node import RELIABLE_1, TorquePredictorNode  # noqa: E402
from tmd_torque.torques.baselines import baseline_constant_nm  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques  # noqa: E402
from tmd_torque_msgs.srv import PredictTorques  # noqa: E402

NAMES = list(hand.ACTUATED_JOINT_NAMES)
K_P = 5.0
COMMANDS = "hand_position_controller/commands"
#: a message published just before a transition may still be delivered this long after it (s)
SETTLE_S = 0.2


class Harness(NodeHarness):
    SPIN_TIMEOUT_S = 5.0

    def __init__(self, ros, node):
        self._start(node, ros.create_node("lifecycle_tester"))
        self.name = node.get_name()
        self.lifecycle = LifecycleClient(self.tester,
                                         lambda future, t: self.spin_until(future.done, t))
        self.js_pub = self.tester.create_publisher(JointState, "joint_states",
                                                   qos_profile_sensor_data)

    def state(self) -> str:
        return self.lifecycle.get_state(self.name)

    def stamp(self):
        return self.tester.get_clock().now().to_msg()

    def joint_state(self, q):
        msg = JointState()
        msg.header.stamp = self.stamp()
        msg.name = NAMES
        msg.position = [float(v) for v in q]
        self.js_pub.publish(msg)

    def service_ready(self, client, timeout_s=1.0) -> bool:
        return self.spin_until(client.service_is_ready, timeout_s)

    def call(self, client, request):
        future = client.call_async(request)
        assert self.spin_until(future.done)
        return future.result()

    def publishers(self, topic) -> int:
        return self.tester.count_publishers(topic)


# -- impedance_setpoint ----------------------------------------------------------------------
class Impedance(Harness):
    def __init__(self, ros, **overrides):
        params = {"autostart": False, "k_p_nm_per_rad": K_P, "max_joint_state_age_s": 0.5,
                  **overrides}
        super().__init__(ros, ImpedanceSetpointNode(
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        self.commands, self.ramps = [], []
        self.tester.create_subscription(Float64MultiArray, COMMANDS,
                                        lambda m: self.commands.append(np.array(m.data)),
                                        COMMANDS_QOS)
        self.tester.create_subscription(GravityRamp, "gravity_ramp", self.ramps.append,
                                        COMMANDS_QOS)
        self.tau_pub = self.tester.create_publisher(JointTorques, "torques", COMMANDS_QOS)
        self.start_ramp = self.tester.create_client(Trigger, "impedance_setpoint/start_ramp")

    def torques(self, tau):
        msg = JointTorques()
        msg.header.stamp = self.stamp()
        msg.joint_names = NAMES
        msg.effort_nm = [float(v) for v in tau]
        msg.f_g_n = 1.0
        msg.predictor = "test"
        self.tau_pub.publish(msg)

    def feed(self, q, tau, duration_s=0.4):
        """Joint states and torques every 20 ms; returns the set-points that arrived."""
        n = len(self.commands)
        for _ in range(int(duration_s / 0.02)):
            self.joint_state(q)
            self.torques(tau)
            self.spin_for(0.02)
        return self.commands[n:]

    def connected(self):
        assert self.spin_until(lambda: self.tau_pub.get_subscription_count() > 0
                               and self.js_pub.get_subscription_count() > 0
                               and self.publishers(COMMANDS) > 0)


def test_impedance_states_and_what_each_publishes(ros):
    # a slow ramp (0.5 N/s: 39 s to f_g_max_n) keeps it RAMPING through seconds-long transitions
    h = Impedance(ros, **{"ramp.rate_n_per_s": 0.5, "ramp.f_g_max_n": 20.0})
    try:
        tau = np.full(12, 0.5)
        # unconfigured: none of its topics or services exist
        assert h.state() == "unconfigured"
        assert h.publishers(COMMANDS) == 0 and h.publishers("gravity_ramp") == 0
        assert not h.service_ready(h.start_ramp, 0.5)

        # configured, inactive: inputs taken, nothing published, start_ramp refused
        assert h.lifecycle.transition("impedance_setpoint", "configure") == "inactive"
        h.connected()
        q1 = np.full(12, 0.1)
        assert h.feed(q1, tau) == []
        assert h.ramps == [] and h.node.inactive_torques > 0
        assert h.service_ready(h.start_ramp)
        res = h.call(h.start_ramp, Trigger.Request())
        assert not res.success and res.message.startswith("not active")

        # active: q_m latched from a joint state received after the activation (not q1)
        assert h.lifecycle.transition("impedance_setpoint", "activate") == "active"
        before = h.node.rejections["no_joint_state"]
        h.torques(tau)
        assert h.spin_until(lambda: h.node.rejections["no_joint_state"] > before)
        q2 = np.full(12, 0.2)
        out = h.feed(q2, tau)
        assert out, "no set-points while active"
        np.testing.assert_allclose(out[0], tau / K_P + q2)
        assert h.spin_until(lambda: len(h.ramps) >= 3)  # gravity_ramp at its rate
        assert h.call(h.start_ramp, Trigger.Request()).success

        # deactivated: set-points and gravity_ramp stop
        assert h.lifecycle.transition("impedance_setpoint", "deactivate") == "inactive"
        t_off_s = h.node._now_s()
        h.spin_for(SETTLE_S)
        n_ramps = len(h.ramps)
        assert h.feed(q2, tau) == []
        assert len(h.ramps) == n_ramps

        # reactivated: q_m latched again, at the configuration now (q3), not the old q2
        t_start_paused_s = h.node.ramp.t_start_s
        t_on_s = h.node._now_s()
        assert h.lifecycle.transition("impedance_setpoint", "activate") == "active"
        q3 = np.full(12, 0.3)
        out = h.feed(q3, tau)
        assert out
        np.testing.assert_allclose(out[0], tau / K_P + q3)
        # gravity_ramp again, going on from where it was paused (the check in ramp time is in
        # test_ramp_paused_while_inactive_does_not_jump)
        assert h.spin_until(lambda: len(h.ramps) > n_ramps + 2)
        assert h.node.ramp.t_start_s - t_start_paused_s >= t_on_s - t_off_s

        # cleanup: back to unconfigured, its topics and services gone; configure works again
        assert h.lifecycle.transition("impedance_setpoint", "deactivate") == "inactive"
        assert h.lifecycle.transition("impedance_setpoint", "cleanup") == "unconfigured"
        assert h.spin_until(lambda: h.publishers(COMMANDS) == 0
                            and not h.start_ramp.service_is_ready())
        assert h.lifecycle.transition("impedance_setpoint", "configure") == "inactive"
        assert h.node.ramp.state.name == "IDLE"  # a fresh ramp
    finally:
        h.close()


def test_ramp_paused_while_inactive_does_not_jump(ros):
    h = Impedance(ros, **{"ramp.rate_n_per_s": 0.5, "ramp.f_g_max_n": 20.0})
    try:
        h.lifecycle.bring_up(["impedance_setpoint"])
        assert h.call(h.start_ramp, Trigger.Request()).success
        assert h.spin_until(lambda: h.ramps and h.ramps[-1].state == GravityRamp.STATE_RAMPING)
        h.spin_for(0.3)
        assert h.lifecycle.transition("impedance_setpoint", "deactivate") == "inactive"
        t_off_s = h.node._now_s()
        paused, t_start_s = h.node.ramp.f_g_estimate_n, h.node.ramp.t_start_s
        h.spin_for(1.5)  # 0.75 N of ramp if the pause counted
        n = len(h.ramps)
        t_on_s = h.node._now_s()
        assert h.lifecycle.transition("impedance_setpoint", "activate") == "active"
        assert h.spin_until(lambda: len(h.ramps) > n)
        # the ramp's start moved by the time inactive (at least the gap seen here; the
        # transitions' own time on top, which a slow service round trip makes seconds) ...
        t_start_on_s = h.node.ramp.t_start_s
        assert t_start_on_s - t_start_s >= t_on_s - t_off_s
        # ... so every estimate published after it is F_start + rate (t - t_0) from the moved
        # start, stamped after its update, and none is below the paused value
        cfg = h.node.ramp.config
        for msg in h.ramps[n:]:
            t_msg_s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            f_ramp = cfg.f_g_start_n + cfg.rate_n_per_s * (t_msg_s - t_start_on_s)
            assert paused <= msg.f_g_estimate_n <= min(f_ramp, cfg.f_g_max_n) + 1e-6, (
                paused, f_ramp, msg)
    finally:
        h.close()


def test_impedance_configure_failure_leaves_it_unconfigured(ros):
    # each value within its range (the schema), together not a ramp: the configure fails
    h = Impedance(ros, **{"ramp.f_g_start_n": 25.0})
    try:
        assert not h.lifecycle.change_state("impedance_setpoint", "configure")
        assert h.state() == "unconfigured"
        assert isinstance(h.node.configure_error, ValueError)
        assert "f_g_start_n must not exceed f_g_max_n" in str(h.node.configure_error)
        assert h.publishers(COMMANDS) == 0 and not h.service_ready(h.start_ramp, 0.5)
        # what bringup does with it: an error naming the node
        with pytest.raises(LifecycleError, match="impedance_setpoint: configure failed"):
            h.lifecycle.bring_up(["impedance_setpoint"])
    finally:
        h.close()


def test_autostart_with_a_bad_parameter_raises(ros):
    """autostart (no lifecycle manager): the node refuses to start, as before it was managed."""
    with pytest.raises(ValueError, match="q_m_mode"):
        ImpedanceSetpointNode(parameter_overrides=[Parameter("q_m_mode", value="bogus")])


# -- torque_predictor ------------------------------------------------------------------------
class Predictor(Harness):
    def __init__(self, ros, **overrides):
        params = {"autostart": False, "predictor": "baseline_scaled",
                  "f_g_source": "parameter", "f_g_n": 5.0, **overrides}
        super().__init__(ros, TorquePredictorNode(
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()]))
        self.torques = []
        self.tester.create_subscription(JointTorques, "torques", self.torques.append, RELIABLE_1)
        self.client = self.tester.create_client(PredictTorques, "predict_torques")

    def feed(self, duration_s=0.4):
        n = len(self.torques)
        for _ in range(int(duration_s / 0.02)):
            self.joint_state(np.zeros(12))
            self.spin_for(0.02)
        return self.torques[n:]

    def predict(self):
        req = PredictTorques.Request()
        req.grasp_state.joint_names = NAMES
        req.grasp_state.position_rad = [0.1] * 12
        req.grasp_state.f_g_n = 2.0
        req.grasp_state.hand_pose.orientation.w = 1.0
        return self.call(self.client, req)


def test_predictor_states_and_what_each_publishes(ros):
    h = Predictor(ros)
    try:
        assert h.state() == "unconfigured"
        assert h.publishers("torques") == 0 and not h.service_ready(h.client, 0.5)

        assert h.lifecycle.transition("torque_predictor", "configure") == "inactive"
        assert h.spin_until(lambda: h.publishers("torques") > 0
                            and h.js_pub.get_subscription_count() > 0)
        assert h.feed() == []
        assert h.service_ready(h.client)
        res = h.predict()
        assert not res.success and res.message.startswith("not active (inactive)"), res.message
        assert len(res.torques.effort_nm) == 0

        assert h.lifecycle.transition("torque_predictor", "activate") == "active"
        out = h.feed()
        assert len(out) >= 5
        np.testing.assert_allclose(out[-1].effort_nm, 0.5 * baseline_constant_nm())
        res = h.predict()
        assert res.success, res.message
        np.testing.assert_allclose(res.torques.effort_nm, 0.2 * baseline_constant_nm())

        assert h.lifecycle.transition("torque_predictor", "deactivate") == "inactive"
        h.spin_for(SETTLE_S)
        assert h.feed() == []
        assert not h.predict().success

        assert h.lifecycle.transition("torque_predictor", "cleanup") == "unconfigured"
        assert h.node.predictor is None
        assert h.spin_until(lambda: h.publishers("torques") == 0
                            and not h.client.service_is_ready())
        # and a manager brings it up again
        assert h.lifecycle.bring_up(["torque_predictor"]) == {"torque_predictor": "active"}
        assert h.predict().success
    finally:
        h.close()


@pytest.mark.parametrize("bad,why", [
    (dict(predictor="no_such_predictor"), "predictor: 'no_such_predictor' is not one of"),
    (dict(f_g_source="bogus"), "f_g_source: 'bogus' is not one of ['gravity_ramp', 'parameter']"),
    (dict(publish_rate_hz=0.0), "publish_rate_hz"),
])
def test_predictor_with_a_bad_parameter_is_not_made(ros, bad, why):
    """A value outside the schema (unknown name, range) refuses the node at once, one line."""
    from tmd_torque.ros.parameters import ParameterError

    with pytest.raises(ParameterError) as err:
        Predictor(ros, **bad)
    assert why in str(err.value) and "\n" not in str(err.value)


def test_predictor_configure_failure_leaves_it_unconfigured(ros):
    # a valid name, but the optimizer needs object_spec: the configure fails
    h = Predictor(ros, predictor="optimizer")
    try:
        with pytest.raises(LifecycleError, match="torque_predictor: configure failed"):
            h.lifecycle.transition("torque_predictor", "configure")
        assert h.state() == "unconfigured"
        assert h.node.configure_error is not None
        assert h.publishers("torques") == 0 and not h.service_ready(h.client, 0.5)
    finally:
        h.close()


def test_inputs_taken_while_inactive_are_checked_for_age_when_active(ros):
    """A joint state taken while inactive is only used while fresh: activated much later, the
    predictor publishes nothing until a fresh one comes."""
    h = Predictor(ros, max_input_age_s=0.2)
    try:
        h.lifecycle.transition("torque_predictor", "configure")
        assert h.spin_until(lambda: h.js_pub.get_subscription_count() > 0)
        h.feed(0.1)
        h.spin_for(0.4)
        n = len(h.torques)
        h.lifecycle.transition("torque_predictor", "activate")
        h.spin_for(0.3)
        assert len(h.torques) == n
        assert h.feed(0.3)
    finally:
        h.close()



def test_client_without_a_server_is_renewed_then_the_call_fails(ros, monkeypatch):
    """A lifecycle client that does not see its service is made afresh every RENEW_CLIENT_S
    (new DDS endpoints) until the timeout; then LifecycleError names the service."""
    from tmd_torque.ros import lifecycle

    monkeypatch.setattr(lifecycle, "RENEW_CLIENT_S", 0.3)
    node = ros.create_node("lifecycle_renew_tester")
    try:
        lc = LifecycleClient(node)
        first = lc._client("no_such_node", lifecycle.GetState, "get_state")
        with pytest.raises(LifecycleError, match="/no_such_node/get_state not available"):
            lc.get_state("no_such_node", timeout_s=1.0)
        now = lc._clients[("no_such_node", "get_state")]
        assert now is not first and now.srv_name == "/no_such_node/get_state"
        assert first not in node.clients and now in node.clients
    finally:
        node.destroy_node()


def test_service_unseen_by_the_client_but_in_the_graph_is_called_anyway(ros, monkeypatch):
    """The CI flake: a client's ``wait_for_service`` false for 30 s while the node serves.
    With a server in the graph the request is sent anyway after each RENEW_CLIENT_S slice, and
    the transitions go through; without one (the renewal test above) the call still fails."""
    from rclpy.client import Client

    from tmd_torque.ros import lifecycle

    monkeypatch.setattr(lifecycle, "RENEW_CLIENT_S", 0.2)
    h = Impedance(ros)
    try:
        monkeypatch.setattr(Client, "wait_for_service", lambda self, timeout_sec=None: False)
        assert h.spin_until(lambda: h.tester.count_services("/impedance_setpoint/get_state") > 0)
        assert h.state() == "unconfigured"
        assert h.lifecycle.transition("impedance_setpoint", "configure") == "inactive"
        assert h.lifecycle.transition("impedance_setpoint", "activate") == "active"
        assert h.lifecycle.transition("impedance_setpoint", "deactivate") == "inactive"
    finally:
        h.close()
