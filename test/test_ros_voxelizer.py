"""voxelizer over real DDS, and the SdfGrid / PointCloud2 conversions with hand-built messages."""

import array

import numpy as np
import pytest

pytest.importorskip("rclpy")
from builtin_interfaces.msg import Time  # noqa: E402
from geometry_msgs.msg import PoseStamped  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import qos_profile_sensor_data  # noqa: E402
from ros_harness import NodeHarness  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.perception import DEFAULT_GRID, render_point_cloud  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.voxelizer_node import GRID_QOS, STATE_QOS, VoxelizerNode  # noqa: E402
from tmd_torque_msgs.msg import GraspState, SdfGrid  # noqa: E402

SPEC = DEFAULT_GRID
BOX_EXT = np.array([0.06, 0.08, 0.12])  # ``box:`` spec: object frame at the bottom centre


# -- conversions ---------------------------------------------------------------------------------
def _cloud(points, *, extra_field=True, pad_row=4, big_endian=False, datatype=PointField.FLOAT32):
    """Hand-built organised cloud (2 rows) with an intensity field and row padding."""
    pts = np.asarray(points, dtype=np.float32)
    n = len(pts)
    assert n % 2 == 0
    e = ">" if big_endian else "<"
    step = 16 if extra_field else 12
    rec = np.zeros(n, dtype=np.dtype({"names": ["x", "y", "z", "i"],
                                      "formats": [e + "f4"] * 4,
                                      "offsets": [0, 4, 8, 12], "itemsize": 16}))
    rec["x"], rec["y"], rec["z"], rec["i"] = pts[:, 0], pts[:, 1], pts[:, 2], 7.0
    raw = rec.tobytes() if extra_field else np.ascontiguousarray(
        np.stack([rec["x"], rec["y"], rec["z"]], 1).astype(e + "f4")).tobytes()
    width = n // 2
    row = width * step
    data = b"".join(raw[r * row:(r + 1) * row] + b"\0" * pad_row for r in range(2))
    msg = PointCloud2()
    msg.header.frame_id = "world"
    msg.height, msg.width = 2, width
    msg.fields = [PointField(name=k, offset=4 * i, datatype=datatype, count=1)
                  for i, k in enumerate("xyz")]
    if extra_field:
        msg.fields.append(PointField(name="intensity", offset=12, datatype=PointField.FLOAT32,
                                     count=1))
    msg.is_bigendian = big_endian
    msg.point_step = step
    msg.row_step = row + pad_row
    msg.data = array.array("B", data)
    return msg


@pytest.mark.parametrize("big_endian", [False, True])
def test_point_cloud2_xyz_reads_hand_built_clouds(big_endian):
    pts = np.arange(24, dtype=float).reshape(8, 3) * 0.01
    got = conv.point_cloud2_xyz(_cloud(pts, big_endian=big_endian))
    np.testing.assert_allclose(got, pts.astype(np.float32))
    np.testing.assert_allclose(conv.point_cloud2_xyz(_cloud(pts, extra_field=False, pad_row=0)),
                               pts.astype(np.float32))


def test_point_cloud2_bad_clouds_raise():
    pts = np.ones((4, 3))
    nan = pts.copy()
    nan[1, 2] = np.nan
    with pytest.raises(conv.ConversionError, match="NaN"):
        conv.point_cloud2_xyz(_cloud(nan))
    np.testing.assert_allclose(conv.point_cloud2_xyz(_cloud(nan), drop_invalid=True), pts[:3])
    with pytest.raises(conv.ConversionError, match="FLOAT32"):
        conv.point_cloud2_xyz(_cloud(pts, datatype=PointField.FLOAT64))
    msg = _cloud(pts)
    msg.fields = msg.fields[1:]
    with pytest.raises(conv.ConversionError, match="no field 'x'"):
        conv.point_cloud2_xyz(msg)
    msg = _cloud(pts)
    msg.data = msg.data[:-1]
    with pytest.raises(conv.ConversionError, match="bytes"):
        conv.point_cloud2_xyz(msg)
    with pytest.raises(conv.ConversionError, match="empty"):
        conv.point_cloud2_xyz(PointCloud2(fields=_cloud(pts).fields, point_step=16))
    back = conv.point_cloud2_xyz(conv.make_point_cloud2(pts, frame_id="w", stamp=Time()))
    np.testing.assert_allclose(back, pts)


def test_sdf_grid_message_order_and_round_trip():
    rng = np.random.default_rng(2)
    g = rng.uniform(-0.03, 0.03, SPEC.shape).astype(np.float32)
    msg = conv.make_sdf_grid(g, SPEC, stamp=Time(sec=3), frame_id="palm", object_id="o",
                             source="mesh")
    assert (msg.size_x, msg.size_y, msg.size_z) == SPEC.shape
    ny, nz = SPEC.shape[1], SPEC.shape[2]
    for ix, iy, iz in [(0, 0, 1), (1, 0, 0), (5, 40, 7), (47, 47, 47)]:
        assert msg.data[(ix * ny + iy) * nz + iz] == g[ix, iy, iz]  # documented C order
    o = np.array([msg.origin_m.x, msg.origin_m.y, msg.origin_m.z])
    np.testing.assert_allclose(o, SPEC.origin_m)
    back, spec = conv.sdf_grid_array(msg)
    np.testing.assert_array_equal(back, g)
    assert spec.shape == SPEC.shape
    np.testing.assert_allclose(spec.origin_m, SPEC.origin_m, atol=1e-7)
    msg.data = msg.data[:-1]
    with pytest.raises(conv.ConversionError):
        conv.sdf_grid_array(msg)
    with pytest.raises(conv.ConversionError):
        conv.make_sdf_grid(np.full(SPEC.shape, np.nan), SPEC, stamp=Time(), frame_id="palm")


# -- the node over DDS ---------------------------------------------------------------------------
class Harness(NodeHarness):
    SPIN_TIMEOUT_S = 10.0

    def __init__(self, ros, **params):
        self.node = VoxelizerNode(parameter_overrides=[Parameter(k, value=v)
                                                       for k, v in params.items()])
        self._start(self.node, ros.create_node("voxelizer_tester"))
        self.grids = []
        self.gs_pub = self.tester.create_publisher(GraspState, "grasp_state", STATE_QOS)
        self.pose_pub = self.tester.create_publisher(PoseStamped, "object_pose",
                                                     qos_profile_sensor_data)
        self.pc_pub = self.tester.create_publisher(PointCloud2, "points", qos_profile_sensor_data)
        self.spin_until(lambda: self.gs_pub.get_subscription_count() > 0)

    def subscribe(self):
        self.tester.create_subscription(SdfGrid, "sdf_grid", self.grids.append, GRID_QOS)

    def now(self, offset_s=0.0):
        t = self.tester.get_clock().now()
        return (t + Duration(seconds=offset_s) if offset_s >= 0
                else t - Duration(seconds=-offset_s)).to_msg()

    def grasp_state(self, p=(0.0, 0.0, -0.1), quat=(0.0, 0.0, 0.0, 1.0), stamp=None,
                    frame="world"):
        msg = GraspState()
        msg.header.stamp = stamp or self.now()
        msg.header.frame_id = frame
        msg.hand_pose.position.x, msg.hand_pose.position.y, msg.hand_pose.position.z = p
        o = msg.hand_pose.orientation
        o.x, o.y, o.z, o.w = quat
        msg.joint_names = list(hand.ACTUATED_JOINT_NAMES)
        msg.position_rad = [0.3] * 12
        msg.f_g_n = 2.0
        return msg

    def send(self, pub, msg, what):
        """Publish and wait until the node has taken (or rejected) the message."""
        rejected = sum(self.node.rejections.values())
        pub.publish(msg)
        stamp_attr = {"grasp_state": "grasp_stamp", "object_pose": "pose_stamp"}[what]
        assert self.spin_until(lambda: getattr(self.node, stamp_attr) == msg.header.stamp
                               or sum(self.node.rejections.values()) > rejected, 3.0)



def _object_pose(h, p=(0.0, 0.0, 0.0), stamp=None):
    msg = PoseStamped()
    msg.header.stamp = stamp or h.now()
    msg.header.frame_id = "world"
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = p
    msg.pose.orientation.w = 1.0
    return msg


def _box_sdf(p, centre, half):
    q = np.abs(p - centre) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


@pytest.fixture
def mesh_harness(ros):
    h = Harness(ros, object_spec="box:0.06,0.08,0.12")
    yield h
    h.close()


def test_mesh_mode_latched_grid_reaches_a_late_subscriber(mesh_harness):
    h = mesh_harness
    # hand 0.16 m below the object frame: the box spans z 0.16..0.28 m in the hand frame
    h.send(h.gs_pub, h.grasp_state(p=(0.01, -0.005, -0.16)), "grasp_state")
    h.send(h.pose_pub, _object_pose(h), "object_pose")
    assert h.spin_until(lambda: h.node.builds == 1)
    h.spin_until(lambda: False, 0.2)
    h.subscribe()  # subscribes after the grid was published: transient local delivers it
    assert h.spin_until(lambda: len(h.grids) == 1), "late subscriber got no latched grid"
    grid, spec = conv.sdf_grid_array(h.grids[0])
    assert h.grids[0].source == "mesh" and h.grids[0].header.frame_id == "palm"
    assert h.grids[0].object_id == "box:0.06,0.08,0.12"
    centre_hand = np.array([-0.01, 0.005, 0.16 + 0.06])
    p = spec.voxel_centres_m().reshape(-1, 3)
    d = np.clip(_box_sdf(p, centre_hand, BOX_EXT / 2), -spec.truncation_m, spec.truncation_m)
    err = np.abs(grid.reshape(-1) - d)
    assert np.mean(err < 1e-5) > 0.999 and err.max() < spec.resolution_m  # within a voxel


def test_mesh_mode_rebuilds_only_when_the_grid_moves(mesh_harness):
    h = mesh_harness
    h.send(h.gs_pub, h.grasp_state(p=(0.0, 0.0, -0.16)), "grasp_state")
    h.send(h.pose_pub, _object_pose(h), "object_pose")
    assert h.spin_until(lambda: h.node.builds == 1)
    h.send(h.gs_pub, h.grasp_state(p=(0.001, 0.0, -0.16)), "grasp_state")  # 1 mm < 2.5 mm
    h.send(h.pose_pub, _object_pose(h), "object_pose")
    h.spin_until(lambda: False, 0.3)
    assert h.node.builds == 1
    h.send(h.pose_pub, _object_pose(h, p=(0.0, 0.01, 0.0)), "object_pose")  # object moved 1 cm
    assert h.spin_until(lambda: h.node.builds == 2)


@pytest.mark.parametrize("case", ["stale", "unstamped", "wrong_frame", "quat", "nan_pose",
                                  "bad_joints"])
def test_bad_grasp_states_publish_nothing(mesh_harness, case):
    h = mesh_harness
    h.send(h.pose_pub, _object_pose(h), "object_pose")
    msg = h.grasp_state(p=(0.0, 0.0, -0.16))
    if case == "stale":
        msg.header.stamp = h.now(-5.0)
    elif case == "unstamped":
        msg.header.stamp = Time()
    elif case == "wrong_frame":
        msg.header.frame_id = "camera"
    elif case == "quat":
        msg.hand_pose.orientation.w = 1.5
    elif case == "nan_pose":
        msg.hand_pose.position.x = float("nan")
    elif case == "bad_joints":
        msg.joint_names[0] = "f9_j0"
    h.gs_pub.publish(msg)
    assert h.spin_until(lambda: h.node.rejections["grasp_state"] == 1, 3.0)
    h.spin_until(lambda: False, 0.2)
    assert h.node.builds == 0
    h.send(h.gs_pub, h.grasp_state(p=(0.0, 0.0, -0.16)), "grasp_state")  # the pipe works
    assert h.spin_until(lambda: h.node.builds == 1)


# -- point-cloud mode ----------------------------------------------------------------------------
CAM = np.array([0.45, -0.2, 0.35])


def _box_view():
    import trimesh

    box = trimesh.creation.box(extents=BOX_EXT)
    box.apply_translation([0.0, 0.0, BOX_EXT[2] / 2])
    return render_point_cloud(box, CAM, [0.0, 0.0, 0.06], 100, 75, 40.0, table_z_m=0.0,
                              table_half_size_m=0.3)


@pytest.fixture
def cloud_harness(ros):
    h = Harness(ros, **{"camera.position_m": CAM.tolist()}, max_cloud_age_s=5.0)
    yield h
    h.close()


def test_point_cloud_mode_completes_and_latches(cloud_harness):
    h = cloud_harness
    view = _box_view()
    h.send(h.gs_pub, h.grasp_state(p=(0.0, 0.0, -0.16)), "grasp_state")
    cloud = conv.make_point_cloud2(view.points_world_m, frame_id="world", stamp=h.now())
    h.pc_pub.publish(cloud)
    assert h.spin_until(lambda: h.node.builds == 1, 15.0)
    h.subscribe()
    assert h.spin_until(lambda: len(h.grids) == 1)
    grid, spec = conv.sdf_grid_array(h.grids[0])
    assert h.grids[0].source == "point_cloud_completed"
    p = spec.voxel_centres_m().reshape(-1, 3)
    truth = _box_sdf(p, np.array([0.0, 0.0, 0.16 + 0.06]), BOX_EXT / 2).reshape(spec.shape)
    inside, outside = truth < -0.005, truth > 0.005
    assert np.mean(grid[inside] < 0) > 0.95 and np.mean(grid[outside] > 0) > 0.95
    # the same cloud again (new stamp): same object, nothing rebuilt
    h.pc_pub.publish(conv.make_point_cloud2(view.points_world_m, frame_id="world",
                                            stamp=h.now()))
    h.spin_until(lambda: False, 0.5)
    assert h.node.builds == 1


@pytest.mark.parametrize("case", ["nan", "empty", "wrong_fields", "stale", "no_object",
                                  "wrong_frame"])
def test_bad_clouds_publish_nothing(cloud_harness, case):
    h = cloud_harness
    h.send(h.gs_pub, h.grasp_state(p=(0.0, 0.0, -0.16)), "grasp_state")
    pts = _box_view().points_world_m
    msg = conv.make_point_cloud2(pts, frame_id="world", stamp=h.now())
    if case == "nan":
        bad = pts.copy()
        bad[5] = np.nan
        msg = conv.make_point_cloud2(bad, frame_id="world", stamp=h.now())
    elif case == "empty":
        msg = conv.make_point_cloud2(np.zeros((0, 3)), frame_id="world", stamp=h.now())
    elif case == "wrong_fields":
        msg.fields[2].name = "intensity"
    elif case == "stale":
        msg.header.stamp = h.now(-10.0)
    elif case == "no_object":  # only the table
        msg = conv.make_point_cloud2(pts[pts[:, 2] < 0.001], frame_id="world", stamp=h.now())
    elif case == "wrong_frame":
        msg.header.frame_id = "camera"
    h.pc_pub.publish(msg)
    assert h.spin_until(lambda: sum(h.node.rejections.values()) == 1, 5.0)
    h.subscribe()
    h.spin_until(lambda: False, 0.3)
    assert h.node.builds == 0 and not h.grids


def test_hand_pose_world_sets_the_hand_pose(mesh_harness):
    """sim_bridge publishes the hand pose as a PoseStamped on hand_pose_world: same effect as a
    grasp state."""
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import qos_profile_sensor_data

    h = mesh_harness
    pub = h.tester.create_publisher(PoseStamped, "hand_pose_world", qos_profile_sensor_data)
    h.spin_until(lambda: pub.get_subscription_count() > 0)
    h.send(h.pose_pub, _object_pose(h), "object_pose")
    gs = h.grasp_state(p=(0.0, 0.0, -0.16))
    msg = PoseStamped()
    msg.header = gs.header
    msg.pose = gs.hand_pose
    pub.publish(msg)
    assert h.spin_until(lambda: h.node.builds == 1)
    bad = PoseStamped()
    bad.header = h.grasp_state().header
    bad.pose.orientation.w = 2.0
    pub.publish(bad)
    assert h.spin_until(lambda: h.node.rejections["hand_pose_world"] == 1)


@pytest.mark.parametrize("params, match", [
    ({"object_spec": "box:0.06,0.08,0.16", "grid.size": [500, 500, 500]},
     r"grid.size: 500 outside \[1, 128\]"),  # the schema: bounds.GRID_SIZE_MAX
    ({"object_spec": "box:0.06,0.08,0.16", "grid.resolution_m": 1.0}, "resolution"),
    ({"object_mesh": "BIG_MESH"}, "faces"),
])
def test_voxelizer_refuses_what_is_outside_the_bounds(ros, tmp_path, params, match):
    import trimesh

    if params.get("object_mesh") == "BIG_MESH":
        big = tmp_path / "sphere327k.stl"  # 327 680 faces: rejected from the STL header
        trimesh.creation.icosphere(subdivisions=7, radius=0.04).export(big)
        params = {"object_mesh": str(big)}
    with pytest.raises(ValueError, match=match):
        VoxelizerNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
