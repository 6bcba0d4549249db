"""state_publisher: the hand's description and poses for RViz and tf.

Publishes
    ``robot_description`` (std_msgs/String, reliable + transient local, depth 1, as
        robot_state_publisher offers it): the hand's URDF (``tmd_torque.hand.urdf.hand_urdf``),
        once; late subscribers (RViz's RobotModel) get it too. With
        ``publish_robot_description`` (off where the launch file starts robot_state_publisher,
        which then publishes it).
    ``/tf`` (tf2_msgs/TFMessage, reliable, depth 100: tf2_ros's dynamic broadcaster QoS):
        ``world_frame`` -> ``hand_frame`` from ``hand_pose_world`` and ``world_frame`` ->
        ``object_frame`` from ``object_pose`` (sim_bridge's poses, their stamps); with
        ``publish_link_transforms``, each moving URDF joint's parent -> child link from
        ``joint_states``, what robot_state_publisher publishes (off where the launch file starts
        robot_state_publisher itself).
    ``/tf_static`` (TFMessage, reliable + transient local, depth 1): the fixed joints (fingertip
        frames), once, with ``publish_link_transforms``.
    ``/diagnostics`` (every second): ``state_publisher: robot state``, transforms published,
        the inputs' ages, rejections per reason.
Subscribes
    ``hand_pose_world``, ``object_pose`` (geometry_msgs/PoseStamped, sensor-data QoS): poses in
        ``world_frame``.
    ``joint_states`` (sensor_msgs/JointState, best effort, depth 1: only the latest matters).

Frame ids are parameters; ``hand_frame`` must be the URDF's root link (the palm), so that the
links of ``robot_description`` hang below it. ``frame_prefix`` (e.g. ``left/``: several hands in
one tf tree, REP 105 style) is put before every link name of the URDF, so robot_description and
the link transforms carry it, and ``hand_frame`` must then be ``<frame_prefix>palm`` (bringup and
the launch file set both from their ``frame_prefix`` argument). A pose in another frame than
``world_frame``, NaN/inf values, a non-unit quaternion, a missing or NaN joint position are
rejected (counted in ``self.rejections``, logged throttled) and publish nothing.
"""

from __future__ import annotations

import collections

from geometry_msgs.msg import PoseStamped, TransformStamped
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from tmd_torque.hand import tf_tree
from tmd_torque.hand.urdf import hand_urdf
from tmd_torque.ros import conversions as conv
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.node_main import guarded, run_node
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.qos import LATCHED

#: robot_state_publisher's robot_description and tf2_ros's StaticTransformBroadcaster QoS
LATCHED_QOS = LATCHED
#: the <what> of the node's DiagnosticStatus name ``"state_publisher: <what>"``
STATUS_WHAT = "robot state"
#: tf2_ros's TransformBroadcaster (DynamicBroadcasterQoS)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: only the latest joint state matters
JOINT_STATE_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.BEST_EFFORT)


def make_transform(parent: str, child: str, R, p_m, stamp) -> TransformStamped:  # noqa: N803
    """(R (3, 3), p (3,) m) of ``child`` in ``parent`` -> geometry_msgs/TransformStamped."""
    msg = TransformStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = parent
    msg.child_frame_id = child
    t = msg.transform.translation
    t.x, t.y, t.z = (float(v) for v in p_m)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in tf_tree.quat_xyzw(R))
    return msg


class StatePublisherNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("state_publisher", **kwargs)

        #: the parameters (tmd_torque/ros/params/state_publisher.yaml)
        self.params = NodeParameters(self, "state_publisher")
        gp = self.get_parameter
        self.world_frame = str(gp("world_frame").value)
        self.hand_frame = str(gp("hand_frame").value)
        self.object_frame = str(gp("object_frame").value)
        self.publish_description = bool(gp("publish_robot_description").value)
        self.publish_links = bool(gp("publish_link_transforms").value)
        frames = (self.world_frame, self.hand_frame, self.object_frame)
        if not all(frames) or len(set(frames)) != 3:
            raise ValueError(f"world, hand and object frames must be distinct ids, got {frames}")

        self.urdf = hand_urdf(frame_prefix=str(gp("frame_prefix").value))
        self.joints = tf_tree.parse_urdf_joints(self.urdf)
        root = tf_tree.root_link(self.joints)
        if self.hand_frame != root:
            raise ValueError(f"hand_frame {self.hand_frame!r} must be the URDF's root link "
                             f"{root!r} (the links of robot_description hang below it)")
        self.rejections: collections.Counter[str] = collections.Counter()
        self.published = collections.Counter()
        #: receive time (s, node clock) of the latest input of each kind
        self.received_s: dict[str, float] = {}
        self.diagnostics = diag.NodeDiagnostics(self, STATUS_WHAT, self.status)

        self.description_pub = self.create_publisher(String, "robot_description", LATCHED_QOS)
        self.tf_pub = self.create_publisher(TFMessage, "/tf", TF_QOS)
        self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", LATCHED_QOS)
        if self.publish_description:
            self.description_pub.publish(String(data=self.urdf))
        if self.publish_links:
            stamp = self.get_clock().now().to_msg()
            self.tf_static_pub.publish(TFMessage(transforms=[
                make_transform(j.parent, j.child, R, p, stamp)
                for j, R, p in tf_tree.fixed_transforms(self.joints)]))
            self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                     JOINT_STATE_QOS)
        self.create_subscription(PoseStamped, "hand_pose_world", self._on_hand_pose,
                                 qos_profile_sensor_data)
        self.create_subscription(PoseStamped, "object_pose", self._on_object_pose,
                                 qos_profile_sensor_data)
        described = f"robot_description ({len(self.joints)} joints), " \
            if self.publish_description else ""
        self.get_logger().info(
            f"state_publisher up: {described}/tf {self.world_frame} -> {self.hand_frame}, "
            f"{self.object_frame}{' and the hand links' if self.publish_links else ''}")

    def status(self) -> dict:
        """The node's /diagnostics content (``STATUS_WHAT``): transforms published per kind,
        the inputs' ages (since received), rejections per reason; OK while waiting."""
        now = self.get_clock().now().nanoseconds * 1e-9
        return {
            "state": "publishing" if self.published else "waiting for poses",
            "robot_description": self.publish_description,
            "published": dict(self.published),
            **{f"{k}_age_s": diag.age_s(now, self.received_s.get(k))
               for k in ("hand_pose", "object_pose", "joint_states")},
            "rejections": dict(self.rejections),
        }

    def _received(self, what: str) -> None:
        self.received_s[what] = self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, reason: str, detail: str) -> None:
        self.rejections[reason] += 1
        self.get_logger().warning(f"{detail}; no transform published",
                                  throttle_duration_sec=1.0)

    def _pose_transform(self, msg: PoseStamped, child: str, what: str):
        if msg.header.frame_id != self.world_frame:
            self._reject("wrong_frame", f"{what}: frame_id {msg.header.frame_id!r}, expected "
                                        f"{self.world_frame!r}")
            return None
        try:
            p, quat = conv.pose_to_arrays(msg.pose)
        except conv.ConversionError as err:
            self._reject("invalid_pose", f"{what}: {err}")
            return None
        out = TransformStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.world_frame
        out.child_frame_id = child
        t, r = out.transform.translation, out.transform.rotation
        t.x, t.y, t.z = (float(v) for v in p)
        r.x, r.y, r.z, r.w = (float(v) for v in quat)
        return out

    @guarded
    def _on_hand_pose(self, msg: PoseStamped) -> None:
        self._received("hand_pose")
        tf = self._pose_transform(msg, self.hand_frame, "hand_pose_world")
        if tf is not None:
            self.tf_pub.publish(TFMessage(transforms=[tf]))
            self.published["hand"] += 1

    @guarded
    def _on_object_pose(self, msg: PoseStamped) -> None:
        self._received("object_pose")
        tf = self._pose_transform(msg, self.object_frame, "object_pose")
        if tf is not None:
            self.tf_pub.publish(TFMessage(transforms=[tf]))
            self.published["object"] += 1

    @guarded
    def _on_joint_states(self, msg: JointState) -> None:
        self._received("joint_states")
        if len(msg.position) != len(msg.name) or len(set(msg.name)) != len(msg.name):
            self._reject("invalid_joint_state",
                         f"joint_states: {len(msg.name)} names ({len(set(msg.name))} distinct), "
                         f"{len(msg.position)} positions")
            return
        try:
            moving = tf_tree.moving_transforms(self.joints, dict(zip(msg.name, msg.position,
                                                                     strict=True)))
        except ValueError as err:
            self._reject("invalid_joint_state", f"joint_states: {err}")
            return
        self.tf_pub.publish(TFMessage(transforms=[
            make_transform(j.parent, j.child, R, p, msg.header.stamp) for j, R, p in moving]))
        self.published["links"] += 1


def main(args=None) -> None:
    run_node(StatePublisherNode, args)


if __name__ == "__main__":
    main()
