"""Pinned publishers (tmd_torque.ros.pinning): the pure rule, and impedance_setpoint over real
DDS against a second publisher in the same process and a rogue *process* (test/rogue_publisher.py)
on joint_states and hand_epoch: the node goes to its safe state (no set-point) with an ERROR
status, a forged epoch resets nothing, and the node follows its pinned publisher again once the
other one is gone."""

import numpy as np
import pytest

from tmd_torque.ros.pinning import Endpoint, PinState, TopicPin

A = Endpoint("aa" * 16, "/sim_bridge")
A2 = Endpoint("a2" * 16, "/sim_bridge")   # the same node restarted: a new GID
B = Endpoint("bb" * 16, "/rogue_publisher")


# -- the rule, without ROS --------------------------------------------------------------------
def test_pins_the_single_publisher_and_refuses_while_a_second_one_publishes():
    pin = TopicPin("/joint_states")
    assert not pin.observe([], 0) and pin.state == PinState.NO_PUBLISHER
    assert not pin.accepts(0) and pin.refused == 1
    assert pin.observe([A], 1) and pin.state == PinState.PINNED and pin.pinned == A
    assert pin.accepts(1) and pin.accepted == 1
    assert pin.observe([A, B], 2) and pin.state == PinState.CONFLICT and pin.unsafe
    assert "rogue_publisher" in pin.reason and pin.entered_unsafe == 1
    assert not pin.accepts(2) and pin.refused == 2
    assert pin.observe([A], 1) and pin.state == PinState.PINNED and pin.pinned == A
    assert pin.accepts(1)
    kinds = [k for k, _ in pin.take_events()]
    assert kinds == ["info", "error", "info"]  # pinned, conflict, pinned again


def test_a_message_received_while_unsafe_is_refused_when_taken_after_the_conflict_ended():
    """Under load the executor takes a message late: the rogue's sample, received during the
    conflict, taken once the rogue has gone (count 1, graph {A}: PINNED again) is refused;
    what is received after the look that found the topic safe again is taken."""
    pin = TopicPin("/hand_epoch")
    pin.observe([A], 1, now_ns=100)
    assert pin.accepts(1, received_ns=150)
    assert pin.observe([A, B], 2, now_ns=200) and pin.state == PinState.CONFLICT
    assert pin.observe([A], 1, now_ns=300) and pin.state == PinState.PINNED
    assert pin.unsafe_until_ns == 300
    assert not pin.accepts(1, received_ns=250) and pin.stale == 1 and pin.refused == 1
    assert not pin.accepts(1, received_ns=300) and pin.stale == 2
    assert pin.accepts(1, received_ns=301) and pin.accepts(1)  # no timestamp: as before
    assert pin.describe()["stale"] == 2


def test_a_writer_matched_before_the_graph_lists_it_is_a_conflict_at_once():
    pin = TopicPin("/torques")
    pin.observe([A], 1)
    assert not pin.accepts(2)  # DDS matched a second writer; the graph has only A
    assert pin.state == PinState.CONFLICT and pin.entered_unsafe == 1
    assert not pin.observe([A], 2)  # still two matched: stays
    assert pin.observe([A], 1) and pin.state == PinState.PINNED


def test_pinned_gone_then_the_same_node_restarted_is_re_pinned():
    pin = TopicPin("/joint_states")
    pin.observe([A], 1)
    assert pin.observe([], 0) and pin.state == PinState.LOST and not pin.unsafe
    assert pin.observe([A2], 1) and pin.state == PinState.PINNED and pin.pinned == A2
    assert pin.repins == 1 and pin.entered_unsafe == 0


def test_a_foreign_publisher_in_place_of_the_pinned_one_is_refused():
    pin = TopicPin("/joint_states")
    pin.observe([A], 1)
    assert pin.observe([B], 1) and pin.state == PinState.FOREIGN and pin.unsafe
    assert not pin.accepts(1)
    assert not pin.observe([A2, B], 2) and pin.state == PinState.FOREIGN  # two, none pinned
    assert pin.observe([A2], 1) and pin.state == PinState.PINNED and pin.pinned == A2


def test_a_publisher_whose_node_the_graph_does_not_know_is_never_the_same_node():
    unknown = Endpoint("cc" * 16, "_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_")
    pin = TopicPin("/joint_states")
    pin.observe([Endpoint(A.gid, unknown.node)], 1)  # pinned before its node was known
    pin.observe([A], 1)
    assert pin.pinned == A  # the name filled in from the graph
    pin.observe([], 0)
    assert pin.observe([unknown], 1) and pin.state == PinState.FOREIGN


def test_two_publishers_at_pinning_pin_nobody():
    pin = TopicPin("/joint_states")
    assert pin.observe([A, B], 2) and pin.state == PinState.CONFLICT and pin.pinned is None
    assert not pin.accepts(2)
    pin.unpin()
    assert pin.state == PinState.NO_PUBLISHER and pin.pinned is None


# -- impedance_setpoint over DDS ----------------------------------------------------------------
pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from rogue_process import RogueProcess  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from test_ros_impedance_node import NAMES, Harness  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.qos import LATCHED  # noqa: E402
from tmd_torque_msgs.msg import HandEpoch  # noqa: E402

Q_MID = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)


class PinHarness(Harness):
    """The impedance harness plus the node's pin status and a hand_epoch publisher."""

    def __init__(self, ros):
        super().__init__(ros)
        self.pin_status = []
        self.tester.create_subscription(DiagnosticArray, diag.DIAGNOSTICS_TOPIC,
                                        self._on_diag, diag.DIAGNOSTICS_QOS)
        self.epoch_pub = self.tester.create_publisher(HandEpoch, "hand_epoch", LATCHED)
        self.epoch_pub.publish(conv.make_hand_epoch("aaaa.0", stamp=self.now()))
        assert self.spin_until(lambda: self.node.hand_epoch == "aaaa.0")

    def _on_diag(self, msg):
        status = diag.find_status(msg, "impedance_setpoint: input publishers")
        if status is not None:
            self.pin_status.append(status)

    def holding_command(self):
        """A joint state and torques from the tester: the set-point they give."""
        self.send_joint_state(Q_MID)
        self.send_torques(np.full(12, 0.2))
        return self.expect_command()


@pytest.fixture
def harness(ros):
    h = PinHarness(ros)
    yield h
    h.close()


@pytest.mark.ros
def test_a_second_publisher_in_the_process_puts_the_node_in_its_safe_state(harness, ros):
    q_d = harness.holding_command()
    pin = harness.node.pins.pins["joint_states"]
    assert pin.state == PinState.PINNED
    other = ros.create_node("second_joint_state_publisher")
    try:
        pub = other.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        harness.executor.add_node(other)
        assert harness.spin_until(lambda: harness.node.pins.unsafe, 10.0)
        assert pin.state == PinState.CONFLICT and "second_joint_state_publisher" in pin.reason
        assert harness.spin_until(lambda: harness.pin_status
                                  and harness.pin_status[-1].level == diag.ERROR, 5.0)
        msg = JointState()
        msg.header.stamp = harness.now()
        msg.name = list(NAMES)
        msg.position = [0.0] * 12
        refused = pin.refused
        pub.publish(msg)
        msg.position = [float(v) for v in Q_MID]
        harness.js_pub.publish(msg)  # the pinned one's is refused too
        assert harness.spin_until(lambda: pin.refused >= refused + 2)
        assert harness.node.q_m is None  # forgotten at the conflict
        harness.send_torques(np.full(12, 0.2))
        harness.expect_no_command()
        assert harness.node.rejections["input_publishers"] >= 1
        other.destroy_publisher(pub)
        assert harness.spin_until(lambda: not harness.node.pins.unsafe, 10.0)
    finally:
        harness.executor.remove_node(other)
        other.destroy_node()
    assert pin.state == PinState.PINNED and pin.entered_unsafe == 1
    # the pinned publisher alone again: followed, about the same latched q_m
    np.testing.assert_allclose(harness.holding_command(), q_d)
    assert harness.spin_until(lambda: harness.pin_status[-1].level == diag.OK, 5.0)


@pytest.mark.ros
def test_a_rogue_process_on_joint_states_gets_no_set_point_through(harness):
    harness.holding_command()
    n_commands = len(harness.commands)
    # the rogue publishes from when it matched the node's subscription until it is stopped
    with RogueProcess("joint_states", 100.0, "0.0", wait_for=("impedance_setpoint",)) as rogue:
        assert harness.spin_until(lambda: harness.node.pins.unsafe, 30.0), rogue.out
        pin = harness.node.pins.pins["joint_states"]
        assert pin.state == PinState.CONFLICT  # (the graph may not know the rogue's name yet)
        assert harness.spin_until(lambda: pin.refused > 20, 10.0)
        # torques keep coming from the pinned predictor: none becomes a set-point
        for _ in range(5):
            harness.send_torques(np.full(12, 0.2))
            harness.spin_for(0.05)
        assert len(harness.commands) == n_commands
        assert harness.node.q_m is None
        assert rogue.running(), rogue.out
    assert rogue.returncode == 0, rogue.out
    assert harness.spin_until(lambda: not harness.node.pins.unsafe, 30.0)
    harness.holding_command()  # the pinned publisher is followed again


@pytest.mark.ros
def test_a_forged_hand_epoch_from_another_process_resets_nothing(harness):
    harness.holding_command()
    latched = harness.node.q_m_latched.copy()
    ramp_state = harness.node.ramp.state
    pin = harness.node.pins.pins["hand_epoch"]
    with RogueProcess("hand_epoch", 20.0, "rogue.0", wait_for=("impedance_setpoint",)) as rogue:
        # (on a loaded machine the rogue's first sample can take seconds to arrive)
        assert harness.spin_until(lambda: pin.refused >= 1 or not rogue.running(), 60.0)
        assert rogue.running(), rogue.out
    assert rogue.returncode == 0, rogue.out
    harness.spin_for(0.5)
    assert pin.entered_unsafe >= 1 and pin.refused >= 1  # the forged one arrived, refused
    assert harness.node.hand_restarts == 0 and harness.node.hand_epoch == "aaaa.0"
    np.testing.assert_array_equal(harness.node.q_m_latched, latched)
    assert harness.node.ramp.state == ramp_state
