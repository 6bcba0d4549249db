"""The sim_bridge node over real DDS: joint states, set-points by the impedance law, watchdog,
bad commands, scenario services, the lift from the gravity ramp, the point cloud, /clock.

The node under test and a tester node run in one executor; messages travel through the rmw
(Fast DDS), not through Python calls.
"""

import math
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sensor_msgs.msg import JointState, PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from visualization_msgs.msg import Marker, MarkerArray  # noqa: E402

from tmd_torque import bounds  # noqa: E402
from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.objects import signed_distance  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.sim_bridge_node import (  # noqa: E402
    HARDWARE_ID,
    RELIABLE_1,
    STATUS_TYPES,
    STATUS_WHAT,
    SimBridgeNode,
)
from tmd_torque_msgs.msg import GravityRamp  # noqa: E402
from tmd_torque_msgs.srv import LoadScenario  # noqa: E402

GRASPS_BOX = Path(__file__).parent / "data" / "grasps_box.json"
ACT = [hand.JOINT_NAMES.index(n) for n in hand.ACTUATED_JOINT_NAMES]


class Harness(NodeHarness):
    SPIN_STEP_S = 0.005

    def __init__(self, ros, **overrides):
        params = {"point_cloud_rate_hz": 5.0, "markers_rate_hz": 20.0, "status_rate_hz": 10.0,
                  **overrides}
        self.node = SimBridgeNode(parameter_overrides=[Parameter(k, value=v)
                                                       for k, v in params.items()])
        self._start(self.node, ros.create_node("sim_bridge_tester"))
        self.js, self.points, self.status, self.markers, self.clock = [], [], [], [], []
        self.diagnostics = []  # the node's DiagnosticStatus messages; self.status: their dicts
        self.poses = {"object_pose": [], "lift_pose": [], "hand_pose": [], "hand_pose_world": []}
        sub = self.tester.create_subscription
        sub(JointState, "joint_states", self.js.append, qos_profile_sensor_data)
        sub(PointCloud2, "points", self.points.append, qos_profile_sensor_data)
        sub(DiagnosticArray, diag.DIAGNOSTICS_TOPIC, self._on_diagnostics, diag.DIAGNOSTICS_QOS)
        sub(MarkerArray, "contact_markers", self.markers.append, RELIABLE_1)
        sub(Clock, "/clock", self.clock.append,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        for topic, store in self.poses.items():
            sub(PoseStamped, topic, store.append, qos_profile_sensor_data)
        self.cmd_pub = self.tester.create_publisher(
            Float64MultiArray, "hand_position_controller/commands", RELIABLE_1)
        self.ramp_pub = self.tester.create_publisher(GravityRamp, "gravity_ramp", RELIABLE_1)
        assert self.spin_until(lambda: self.cmd_pub.get_subscription_count() > 0
                               and self.ramp_pub.get_subscription_count() > 0
                               and self.node.js_pub.get_subscription_count() > 0
                               and len(self.js) > 0)

    def _on_diagnostics(self, msg):
        status = diag.find_status(msg, f"sim_bridge: {STATUS_WHAT}")
        if status is not None:
            self.diagnostics.append(status)
            self.status.append(diag.diagnostic_to_dict(status, STATUS_TYPES))

    def command(self, q_d):
        """Publish a set-point and wait until the node took it (or rejected it)."""
        n_rej = sum(self.node.rejections.values())
        t_last = self.node._last_cmd_s
        self.cmd_pub.publish(Float64MultiArray(data=[float(v) for v in q_d]))
        assert self.spin_until(lambda: self.node._last_cmd_s != t_last
                               or sum(self.node.rejections.values()) > n_rej)

    def latest_js(self):
        n = len(self.js)
        assert self.spin_until(lambda: len(self.js) > n)
        return self.js[-1]

    def call(self, srv_type, name, request):
        client = self.tester.create_client(srv_type, f"sim_bridge/{name}")
        assert client.wait_for_service(timeout_sec=5.0)
        future = client.call_async(request)
        assert self.spin_until(future.done, 10.0)
        return future.result()



@pytest.fixture
def harness(ros):
    h = Harness(ros)
    yield h
    h.close()


def test_joint_states_and_poses(harness):
    harness.spin_for(0.3)
    msg = harness.latest_js()
    assert list(msg.name) == list(hand.JOINT_NAMES)
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == 16
    assert msg.header.stamp.sec > 0 or msg.header.stamp.nanosec > 0
    obj, lift, hp, hw = (harness.poses[k] for k in ("object_pose", "lift_pose", "hand_pose",
                                                    "hand_pose_world"))
    assert obj and lift and hp and hw
    assert obj[-1].header.frame_id == "world" and hp[-1].header.frame_id == "object"
    assert hw[-1].header.frame_id == "world"
    p_o, q_o = conv.pose_to_arrays(obj[-1].pose)
    p_l, _ = conv.pose_to_arrays(lift[-1].pose)
    p_h, q_h = conv.pose_to_arrays(hp[-1].pose)
    # hand in the object frame, composed with the object pose, is the hand in the world
    b = harness.node.bridge
    p_wh, _ = b.hand_pose_world()
    R_o = Rotation.from_quat(q_o)  # noqa: N806
    np.testing.assert_allclose(R_o.apply(p_h) + p_o, p_wh, atol=2e-3)
    np.testing.assert_allclose(conv.pose_to_arrays(hw[-1].pose)[0], p_wh, atol=1e-9)
    assert abs(p_l[2] - p_o[2]) < 2e-3


def test_command_drives_joints_by_the_impedance_law(harness):
    b = harness.node.bridge
    q0 = np.array(harness.latest_js().position)[ACT]
    q_d = b.q_hold_rad.copy()
    j = hand.ACTUATED_JOINT_NAMES.index("f2_j2")  # open finger 2's middle joint, off the object
    q_d[j] = q0[j] - 0.25
    harness.command(q_d)
    np.testing.assert_array_equal(b.q_setpoint_rad, q_d)
    harness.spin_for(0.8)
    msg = harness.latest_js()
    q = np.array(msg.position)[ACT]
    qdot = np.array(msg.velocity)[ACT]
    eff = np.array(msg.effort)[ACT]
    assert q0[j] - q[j] > 0.2 and abs(q[j] - q_d[j]) < 0.01
    # at rest, the measured effort is k_p (q_d - q) - k_d qdot (friction 0.02 N m aside)
    assert abs(eff[j] - (5.0 * (q_d[j] - q[j]) - 0.3 * qdot[j])) < 0.01
    # a set-point beyond the range: clamped into range + tau_max / k_p; the effort stays
    # within the hand's torque limits
    harness.command(q + 0.9)
    assert harness.node.rejections["command_clamped"] == 1
    lo, hi = bounds.setpoint_clamp_range(5.0)
    np.testing.assert_allclose(b.q_setpoint_rad, np.clip(q + 0.9, lo, hi))
    harness.spin_for(0.1)
    eff = np.array(harness.latest_js().effort)
    assert np.all(np.abs(eff[ACT]) <= hand.TAU_MAX_NM + 1e-9)
    assert np.all(eff[[hand.JOINT_NAMES.index(f"f{i}_j3") for i in range(1, 5)]] == 0.0)


def test_watchdog_holds_the_last_setpoint(harness):
    b = harness.node.bridge
    assert harness.node.hold_mode  # nothing commanded yet: light-touch set-point
    np.testing.assert_array_equal(b.q_setpoint_rad, b.q_hold_rad)
    q_d = b.q_hold_rad + 0.01
    harness.command(q_d)
    assert not harness.node.hold_mode
    assert harness.spin_until(lambda: harness.status and harness.status[-1]["mode"] == "commanded")
    last = harness.diagnostics[-1]  # OK (WARN only if this loaded machine made the sim lag)
    assert last.level == diag.OK or (last.level == diag.WARN and "backlog" in last.message), last
    assert harness.spin_until(lambda: harness.node.hold_mode, 2.0)  # timeout 0.2 s
    assert harness.spin_until(lambda: harness.status[-1]["mode"] == "hold")
    # a hold after commands is a fault (WARN; no lifting force, else ERROR), and says why
    last = harness.diagnostics[-1]
    assert last.level == diag.WARN and last.message.startswith("hold: no set-point for"), last
    assert last.hardware_id == HARDWARE_ID
    np.testing.assert_array_equal(b.q_setpoint_rad, q_d)  # still the last valid one
    harness.command(q_d)
    assert not harness.node.hold_mode


@pytest.mark.parametrize("bad", [[math.nan] * 12, [0.0] * 11, [0.0] * 13,
                                 [math.inf] + [0.0] * 11])
def test_bad_commands_are_rejected(harness, bad):
    b = harness.node.bridge
    before = b.q_setpoint_rad
    harness.command(bad)
    assert harness.node.rejections["command"] == 1
    np.testing.assert_array_equal(b.q_setpoint_rad, before)
    harness.spin_for(0.05)
    assert np.all(np.isfinite(b.data.ctrl)) and np.all(np.isfinite(b.data.qpos))
    assert harness.spin_until(
        lambda: harness.status and harness.status[-1]["rejections"].get("command") == 1)
    # the report that first counted the rejection is a WARN and names it
    first = next(d for d, s in zip(harness.diagnostics, harness.status, strict=True)
                 if s["rejections"].get("command") == 1)
    assert first.level == diag.WARN and "command +1" in first.message, first


def test_load_scenario_services(harness, tmp_path):
    node = harness.node
    scenario, bridge = node.scenario, node.bridge
    bad_file = tmp_path / "broken.json"
    bad_file.write_text("{not json")
    for req in (LoadScenario.Request(grasp_file=str(bad_file)),
                LoadScenario.Request(grasp_file=str(tmp_path / "missing.json")),
                LoadScenario.Request(grasp_file=str(GRASPS_BOX), grasp_index=999),
                LoadScenario.Request(object_spec="box:-1,0,0"),
                LoadScenario.Request(object_mass_kg=math.nan)):
        res = harness.call(LoadScenario, "load_scenario", req)
        assert not res.success and res.message
        assert node.scenario is scenario and node.bridge is bridge
    res = harness.call(LoadScenario, "load_scenario", LoadScenario.Request(
        grasp_file=str(GRASPS_BOX), grasp_index=0, object_mass_kg=0.3, seed=2))
    assert res.success, res.message
    assert len(res.q_closed_rad) == 12
    np.testing.assert_allclose(res.q_closed_rad, node.bridge.closed.q_closed_rad)
    assert node.bridge is not bridge and node.bridge.obj.mass_kg == pytest.approx(0.3)
    assert node.scenario.seed == 2
    loaded = node.bridge
    res = harness.call(Trigger, "reset", Trigger.Request())
    assert res.success
    assert node.bridge is not loaded and node.scenario.seed == 2
    np.testing.assert_array_equal(node.bridge.closed.q_closed_rad, loaded.closed.q_closed_rad)
    assert harness.call(Trigger, "remove_table", Trigger.Request()).success
    assert not harness.call(Trigger, "remove_table", Trigger.Request()).success
    assert node.bridge.table_removed


def test_gravity_ramp_drives_the_arm(harness):
    b = harness.node.bridge
    w = b.object_weight_n

    def ramp(state, f):
        msg = GravityRamp(state=state, f_g_estimate_n=f)
        msg.header.stamp = harness.tester.get_clock().now().to_msg()
        harness.ramp_pub.publish(msg)
        assert harness.spin_until(lambda: b.lift_force_n == (f if state else 0.0))

    ramp(GravityRamp.STATE_IDLE, 2.0 * w)  # idle: no lifting force
    harness.spin_for(0.2)
    assert b.lift_height_m == 0.0
    ramp(GravityRamp.STATE_RAMPING, 0.9 * w)
    harness.spin_for(0.2)
    assert b.lift_height_m == 0.0
    ramp(GravityRamp.STATE_RAMPING, 1.2 * w)
    harness.spin_for(0.3)
    assert b.lift_height_m > 0.003
    assert harness.spin_until(
        lambda: harness.status and harness.status[-1]["lift_height_m"] > 0.003)


def test_point_cloud_and_markers(harness):
    assert harness.spin_until(lambda: len(harness.points) > 0)
    msg = harness.points[-1]
    assert msg.header.frame_id == "world" and msg.height == 1 and msg.point_step == 12
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, PointField.FLOAT32, 1), ("y", 4, PointField.FLOAT32, 1),
        ("z", 8, PointField.FLOAT32, 1)]
    pts = conv.point_cloud2_xyz(msg).astype(float)
    assert len(pts) > 200
    b = harness.node.bridge
    p_o, q_o = b.object_pose_world()  # the object rests: the pose barely changes
    d = signed_distance(b.obj, Rotation.from_quat(q_o).inv().apply(pts - p_o), surface="mesh")
    assert np.max(np.abs(d)) < 1e-3
    assert harness.spin_until(lambda: len(harness.markers) > 0)
    markers = harness.markers[-1].markers
    assert [m.id for m in markers] == list(range(5))
    arrows = [m for m in markers if m.action == Marker.ADD]
    assert len(arrows) >= 4 and all(m.type == Marker.ARROW and len(m.points) == 2
                                    for m in arrows)


def test_clock_as_fast_as_possible(ros):
    h = Harness(ros, publish_clock=True, real_time_factor=0.0, point_cloud_rate_hz=0.0)
    try:
        t0 = time.monotonic()
        assert h.spin_until(lambda: len(h.clock) > 20)
        h.spin_for(0.5)
        wall = time.monotonic() - t0
        stamps = [c.clock.sec + 1e-9 * c.clock.nanosec for c in h.clock]
        assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
        assert stamps[-1] <= h.node.sim_clock_s + 1e-9
        js = h.js[-1].header.stamp
        assert js.sec + 1e-9 * js.nanosec <= h.node.sim_clock_s + 1e-9
        assert h.node.sim_clock_s > 0.0 and wall > 0.0
    finally:
        h.close()
