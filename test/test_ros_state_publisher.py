"""state_publisher over real DDS: robot_description reaches a late subscriber (transient local),
/tf carries world -> palm and world -> object exactly as the poses it receives, and the links'
transforms compose to the forward kinematics of the hand (Pinocchio)."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("tf2_msgs.msg")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

from tmd_torque.hand.description import JOINT_NAMES, actuated_to_full, default_hand  # noqa: E402
from tmd_torque.hand.urdf import hand_urdf  # noqa: E402
from tmd_torque.ros.state_publisher_node import (  # noqa: E402
    LATCHED_QOS,
    TF_QOS,
    StatePublisherNode,
)


class Harness(NodeHarness):
    def __init__(self, ros, **params):
        node = StatePublisherNode(parameter_overrides=[Parameter(k, value=v)
                                                       for k, v in params.items()])
        self._start(node, ros.create_node("state_publisher_tester"))
        self.tf, self.tf_static = [], []
        self.tester.create_subscription(TFMessage, "/tf", self.tf.append, TF_QOS)
        self.tester.create_subscription(TFMessage, "/tf_static", self.tf_static.append,
                                        LATCHED_QOS)
        self.hand_pub = self.tester.create_publisher(PoseStamped, "hand_pose_world",
                                                     qos_profile_sensor_data)
        self.object_pub = self.tester.create_publisher(PoseStamped, "object_pose",
                                                       qos_profile_sensor_data)
        self.js_pub = self.tester.create_publisher(JointState, "joint_states",
                                                   qos_profile_sensor_data)
        assert self.spin_until(lambda: self.hand_pub.get_subscription_count() > 0
                               and self.object_pub.get_subscription_count() > 0
                               and self.tf_pub_matched())

    def tf_pub_matched(self):
        return self.node.tf_pub.get_subscription_count() > 0

    def pose(self, p, quat, frame="world"):
        msg = PoseStamped()
        msg.header.stamp = self.tester.get_clock().now().to_msg()
        msg.header.frame_id = frame
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = p
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = quat
        return msg

    def transforms(self):
        return {(t.header.frame_id, t.child_frame_id): t for m in self.tf for t in m.transforms}


@pytest.fixture
def harness(ros):
    h = Harness(ros, world_frame="map", object_frame="box")
    yield h
    h.close()


def _arrays(t):
    tr, r = t.transform.translation, t.transform.rotation
    return np.array([tr.x, tr.y, tr.z]), np.array([r.x, r.y, r.z, r.w])


def test_robot_description_reaches_a_late_subscriber(harness):
    got = []
    harness.spin_for(0.3)
    harness.tester.create_subscription(String, "robot_description", got.append, LATCHED_QOS)
    assert harness.spin_until(lambda: got)
    assert got[0].data == hand_urdf()
    assert harness.spin_until(lambda: harness.tf_static)
    static = {t.child_frame_id: t for t in harness.tf_static[-1].transforms}
    assert set(static) == {f"f{i}_tip" for i in range(1, 5)}
    assert all(t.header.frame_id == f"f{i}_l3" for i, t in
               ((int(k[1]), v) for k, v in static.items()))


def test_poses_become_world_transforms_with_the_frame_parameters(harness):
    quat = Rotation.from_euler("xyz", [0.3, -0.2, 1.1]).as_quat()
    hand = harness.pose((0.1, -0.2, 0.35), quat, frame="map")
    obj = harness.pose((0.4, 0.05, 0.02), (0.0, 0.0, 0.0, 1.0), frame="map")
    harness.hand_pub.publish(hand)
    harness.object_pub.publish(obj)
    assert harness.spin_until(lambda: {("map", "palm"), ("map", "box")}
                              <= set(harness.transforms()))
    for key, sent in ((("map", "palm"), hand), (("map", "box"), obj)):
        t = harness.transforms()[key]
        assert t.header.stamp == sent.header.stamp
        p, q = _arrays(t)
        np.testing.assert_allclose(p, [sent.pose.position.x, sent.pose.position.y,
                                       sent.pose.position.z])
        o = sent.pose.orientation
        np.testing.assert_allclose(q, [o.x, o.y, o.z, o.w], atol=1e-12)


@pytest.mark.parametrize("case", ["wrong_frame", "nan", "non_unit"])
def test_bad_poses_publish_nothing(harness, case):
    msg = {"wrong_frame": harness.pose((0, 0, 0), (0, 0, 0, 1), frame="world"),
           "nan": harness.pose((0, float("nan"), 0), (0, 0, 0, 1), frame="map"),
           "non_unit": harness.pose((0, 0, 0), (0, 0, 0, 2), frame="map")}[case]
    harness.hand_pub.publish(msg)
    reason = "wrong_frame" if case == "wrong_frame" else "invalid_pose"
    assert harness.spin_until(lambda: harness.node.rejections[reason] == 1)
    harness.spin_for(0.2)
    assert ("map", "palm") not in harness.transforms()


def test_link_transforms_compose_to_the_forward_kinematics(harness):
    kin = pytest.importorskip("tmd_torque.hand.kinematics")
    hand = default_hand()
    q12 = np.random.default_rng(3).uniform(hand.q_min_rad, hand.q_max_rad)
    js = JointState(name=list(JOINT_NAMES), position=[float(v) for v in actuated_to_full(q12)])
    js.header.stamp = harness.tester.get_clock().now().to_msg()
    harness.js_pub.publish(js)
    assert harness.spin_until(lambda: harness.node.published["links"] >= 1)
    assert harness.spin_until(lambda: any(len(m.transforms) == 16 for m in harness.tf))
    links = next(m for m in harness.tf if len(m.transforms) == 16)
    assert harness.spin_until(lambda: harness.tf_static)
    edges = {t.child_frame_id: t for t in (*links.transforms, *harness.tf_static[-1].transforms)}
    assert all(t.header.stamp == js.header.stamp for t in links.transforms)

    def pose_in_palm(link):
        if link == "palm":
            return np.eye(4)
        t = edges[link]
        p, q = _arrays(t)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rotation.from_quat(q).as_matrix(), p
        return pose_in_palm(t.header.frame_id) @ T

    for name, (R_ref, p_ref) in kin.HandKinematics().link_poses(q12).items():
        T = pose_in_palm(name)
        np.testing.assert_allclose(T[:3, 3], p_ref, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(T[:3, :3], R_ref, atol=1e-9, err_msg=name)

    # f2_j1 missing (f4_j3 would not be: a mimic joint follows f4_j2)
    bad = JointState(name=[n for n in JOINT_NAMES if n != "f2_j1"], position=[0.0] * 15)
    harness.js_pub.publish(bad)
    assert harness.spin_until(lambda: harness.node.rejections["invalid_joint_state"] == 1)


def test_hand_frame_must_be_the_urdf_root(ros):
    with pytest.raises(ValueError, match="root link"):
        StatePublisherNode(parameter_overrides=[Parameter("hand_frame", value="hand")])


def test_where_robot_state_publisher_runs_only_the_world_transforms(ros):
    h = Harness(ros, publish_robot_description=False, publish_link_transforms=False)
    try:
        got = []
        h.tester.create_subscription(String, "robot_description", got.append, LATCHED_QOS)
        h.js_pub.publish(JointState(name=list(JOINT_NAMES), position=[0.0] * 16))
        h.hand_pub.publish(h.pose((0.0, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)))
        assert h.spin_until(lambda: ("world", "palm") in h.transforms())
        h.spin_for(0.5)
        assert not got and not h.tf_static
        assert set(h.transforms()) == {("world", "palm")}
        assert h.js_pub.get_subscription_count() == 0
    finally:
        h.close()


def test_frame_prefix_names_every_frame_of_the_hand(ros):
    """frame_prefix left/: robot_description's links, the fixed and the moving link transforms
    and the world -> palm transform all carry it; joint names (joint_states) do not; a hand_frame
    without the prefix is refused (it is no longer the URDF's root)."""
    h = Harness(ros, frame_prefix="left/", hand_frame="left/palm", object_frame="left/object")
    try:
        got = []
        h.tester.create_subscription(String, "robot_description", got.append, LATCHED_QOS)

        def published_and_seen():
            h.js_pub.publish(JointState(name=list(JOINT_NAMES), position=[0.1] * 16))
            h.hand_pub.publish(h.pose((0.0, 0.0, 0.3), (0.0, 0.0, 0.0, 1.0)))
            return got and h.tf_static and ("world", "left/palm") in h.transforms() \
                and len(h.transforms()) > 5

        assert h.spin_until(published_and_seen)
        assert got[0].data == hand_urdf(frame_prefix="left/")
        frames = set(h.transforms()) | {(t.header.frame_id, t.child_frame_id)
                                        for m in h.tf_static for t in m.transforms}
        unprefixed = [(p, c) for p, c in frames if not c.startswith("left/")
                      or (p != "world" and not p.startswith("left/"))]
        assert not unprefixed, unprefixed
        assert ("left/f1_l3", "left/f1_tip") in frames
    finally:
        h.close()
    with pytest.raises(ValueError, match="root link"):
        StatePublisherNode(parameter_overrides=[Parameter("frame_prefix", value="left/")])
    with pytest.raises(ValueError, match="frame_prefix"):
        StatePublisherNode(parameter_overrides=[Parameter("frame_prefix", value="/left")])
