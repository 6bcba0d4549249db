"""voxelizer: the object observation o of Eq. (7) as an SDF grid in the hand frame (Sec. IV-A).

Subscribes
    ``grasp_state`` (tmd_torque_msgs/GraspState, reliable, depth 1): the hand (palm) pose in the
        world frame W (header.frame_id must be ``world_frame``; no tf2 on this install).
    ``hand_pose_world`` (geometry_msgs/PoseStamped, sensor-data QoS): the same hand pose as a
        plain pose (what sim_bridge publishes); either topic sets the hand pose.
    ``points`` (sensor_msgs/PointCloud2, sensor-data QoS; point-cloud mode): a single-view depth
        cloud, float32 x y z, in W, from the fixed camera at ``camera.position_m``.
    ``object_pose`` (geometry_msgs/PoseStamped, sensor-data QoS; mesh mode): pose of the object
        frame in W.
Publishes
    ``sdf_grid`` (tmd_torque_msgs/SdfGrid, reliable, transient local, depth 1: latched): the grid
        ``GridSpec`` (``grid.*`` parameters) in the hand frame ``hand_frame``; source ``mesh`` or
        ``point_cloud_completed``.
    ``/diagnostics`` (every second): ``voxelizer: object observation`` with the mode, what it
        waits for, grids built, the inputs' ages, build and completion times (p50 / p99, ms),
        rejections per reason; OK while waiting, WARN while rejections grow.

Modes. Mesh mode when ``object_spec`` (a ``tmd_torque.objects.load_object`` spec, e.g.
``ycb:006_mustard_bottle``) or ``object_mesh`` (a mesh file, its own frame is the object frame)
is set: grid = sdf_from_mesh(T_hand_object mesh), T_hand_object = T_W_hand^-1 T_W_object.
Otherwise point-cloud mode: the cloud is cropped to the grid cube enlarged by ``crop_margin_m``
(hand frame); points within ``table_tol_m`` of the table plane z = ``table_z_m`` (W) and the rest
of the cloud mark free space; the object points are completed (``tmd_torque.perception.
completion``, in W, with the camera position and the table as support) and the completed (convex)
mesh is voxelised in the hand frame by ``perception.sdf_grid.sdf_for_observed`` (the core's
``OBSERVED_SDF_METHOD``, the same default as the evaluation's observed torque source).

Rebuild rule (the grid is only rebuilt when what it shows can have changed):
- the grid moved relative to the object: the largest displacement of the 8 grid-cube corners,
  mapped by the old and by the new pose (T_object_hand in mesh mode, T_W_hand in point-cloud
  mode), exceeds ``rebuild_displacement_m`` (default 2.5 mm = half a voxel);
- mesh mode: the first pair of grasp state and object pose;
- point-cloud mode: a new cloud whose object points differ from the ones of the current
  completion: symmetric mean nearest-point distance (Chamfer) above ``cloud_change_m`` (3 mm) or
  a point count changed by more than 30 %; then the completion is redone too.
A hand pose that moved less than the threshold, or a cloud of the same object from the same
view, publishes nothing new: the latched grid stays valid.

Parameters: tmd_torque/ros/params/voxelizer.yaml; read-only (the grid, the mode, the object,
the completion) or dynamic (thresholds and input ages, used from the next message).

Pinned inputs (``tmd_torque.ros.pinning``; parameter ``pin_publishers``, default true): the
subscribed topics are taken only from the publisher pinned on each; while one has a second (or
a foreign) publisher no grid is published (the latched one stays) and the node reports ERROR on
``/diagnostics`` (status ``voxelizer: input publishers``).

Bad input is logged (throttled), counted in ``self.rejections`` and publishes nothing: wrong
frame_id, unstamped/stale/future stamps (``max_cloud_age_s``, ``max_pose_age_s``), NaN/inf
poses or a non-unit quaternion, unknown/missing joints or NaN joint angles in grasp_state, clouds
without float32 x/y/z, with NaN/inf points (unless ``drop_invalid_points``), empty or with fewer
than ``min_object_points`` object points, and a cloud before the first grasp state.
"""

from __future__ import annotations

import collections
import time
from pathlib import Path

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from rclpy.qos import (
    qos_profile_sensor_data,
)
from scipy.spatial import cKDTree
from sensor_msgs.msg import PointCloud2

from tmd_torque import bounds
from tmd_torque.hand import description as hand
from tmd_torque.perception.completion import CompletionConfig, complete_shape
from tmd_torque.perception.sdf_grid import (
    GridSpec,
    sdf_for_observed,
    sdf_from_mesh,
    transform_points,
)
from tmd_torque.ros import conversions as conv
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.node_main import ThrottledLog, guarded, run_node
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.pinning import PublisherPins
from tmd_torque.ros.qos import LATCHED, RELIABLE_1
from tmd_torque_msgs.msg import GraspState, SdfGrid

#: the latched grid: a late subscriber still receives the last one
GRID_QOS = LATCHED
STATE_QOS = RELIABLE_1
#: the <what> of the node's DiagnosticStatus name ``"voxelizer: <what>"``
STATUS_WHAT = "object observation"


def grid_displacement_m(spec: GridSpec, T_a, T_b) -> float:  # noqa: N803
    """max_i |T_a c_i - T_b c_i| over the 8 corners c_i of the grid cube (m)."""
    c = spec.corners_m()
    return float(np.max(np.linalg.norm(transform_points(T_a, c) - transform_points(T_b, c),
                                       axis=1)))


def cloud_change_m(tree_old: cKDTree, pts_old: np.ndarray, pts_new: np.ndarray) -> float:
    """Symmetric mean nearest-point distance between two point sets (m)."""
    d_new, _ = tree_old.query(pts_new, k=1)
    d_old, _ = cKDTree(pts_new).query(pts_old, k=1)
    return float(0.5 * (d_new.mean() + d_old.mean()))


class VoxelizerNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("voxelizer", **kwargs)
        #: the parameters (tmd_torque/ros/params/voxelizer.yaml)
        self.params = NodeParameters(self, "voxelizer", on_change=self._on_params)

        gp = self.get_parameter
        self.world_frame = str(gp("world_frame").value)
        self.hand_frame = str(gp("hand_frame").value)
        self.spec = GridSpec(shape=tuple(gp("grid.size").value),
                             resolution_m=float(gp("grid.resolution_m").value),
                             centre_hand_m=tuple(gp("grid.centre_hand_m").value),
                             truncation_m=float(gp("grid.truncation_m").value))
        bounds.check_grid_header(self.spec.shape, self.spec.resolution_m,  # the declared table
                                 self.spec.truncation_m, self.spec.origin_m, what="grid")
        self.camera_pos = np.asarray(gp("camera.position_m").value, dtype=float)  # 3, bounded
        self.table_z = float(gp("table_z_m").value)
        self.table_tol = float(gp("table_tol_m").value)
        self.crop_margin = float(gp("crop_margin_m").value)
        self.min_object_points = int(gp("min_object_points").value)
        self.drop_invalid = bool(gp("drop_invalid_points").value)
        self.completion = CompletionConfig(method=str(gp("completion.method").value),
                                           table_tol_m=self.table_tol)
        self.rebuild_displacement = float(gp("rebuild_displacement_m").value)
        self.cloud_change = float(gp("cloud_change_m").value)
        self.max_cloud_age = float(gp("max_cloud_age_s").value)
        self.max_pose_age = float(gp("max_pose_age_s").value)

        spec_str, mesh_path = str(gp("object_spec").value), str(gp("object_mesh").value)
        if spec_str and mesh_path:
            raise ValueError("set object_spec or object_mesh, not both")
        self.object_tris: np.ndarray | None = None  # mesh mode: (F, 3, 3), object frame
        self.object_id = str(gp("object_id").value)
        if spec_str:
            from tmd_torque.objects import load_object

            self.object_tris = np.asarray(load_object(spec_str).mesh.triangles, dtype=float)
            self.object_id = self.object_id or spec_str
        elif mesh_path:
            self.object_tris = self._load_mesh_file(mesh_path)
            self.object_id = self.object_id or Path(mesh_path).stem
        self.mesh_mode = self.object_tris is not None
        if not self.mesh_mode:  # the observed grid's compiled kernels, before the first cloud
            from tmd_torque.perception.kernels import warm_up

            warm_up()

        self.T_W_hand: np.ndarray | None = None
        self.T_W_object: np.ndarray | None = None
        self.grasp_stamp = None
        self.pose_stamp = None
        self.completed = None  # CompletionResult of the current object cloud (W)
        self.completed_tree: cKDTree | None = None
        self.completed_stamp = None
        self.built_pose: np.ndarray | None = None  # the pose the latched grid was built for
        self.built_completion = None
        self.last_grid: np.ndarray | None = None
        self.builds = 0
        self.last_build_s = float("nan")
        self.rejections: collections.Counter[str] = collections.Counter()
        self.throttled = ThrottledLog(self.get_logger(), 1.0)
        #: wall time of a grid build (and of a completion, point-cloud mode)
        self.build_latency = diag.LatencyWindow()
        self.completion_latency = diag.LatencyWindow()
        self.diagnostics = diag.NodeDiagnostics(self, STATUS_WHAT, self.status)

        self.grid_pub = self.create_publisher(SdfGrid, "sdf_grid", GRID_QOS)
        self.pins = PublisherPins(self, bool(gp("pin_publishers").value))
        self.pins.subscribe(GraspState, "grasp_state", self._on_grasp_state, STATE_QOS)
        self.pins.subscribe(PoseStamped, "hand_pose_world", self._on_hand_pose_world,
                            qos_profile_sensor_data)
        if self.mesh_mode:
            self.pins.subscribe(PoseStamped, "object_pose", self._on_object_pose,
                                qos_profile_sensor_data)
        else:
            self.pins.subscribe(PointCloud2, "points", self._on_points, qos_profile_sensor_data)
        self.pins.make_monitor()
        self.pins.check(force_report=True)
        self.get_logger().info(
            f"voxelizer up: {'mesh ' + self.object_id if self.mesh_mode else 'point-cloud'} "
            f"mode, grid {self.spec.shape} x {self.spec.resolution_m * 1e3:.1f} mm at "
            f"{self.spec.centre_hand_m} in {self.hand_frame}")

    def _on_params(self, names: list[str]) -> None:
        """Apply the dynamic parameters that changed (the schema allows no other change)."""
        gp = self.get_parameter
        self.crop_margin = float(gp("crop_margin_m").value)
        self.min_object_points = int(gp("min_object_points").value)
        self.drop_invalid = bool(gp("drop_invalid_points").value)
        self.rebuild_displacement = float(gp("rebuild_displacement_m").value)
        self.cloud_change = float(gp("cloud_change_m").value)
        self.max_cloud_age = float(gp("max_cloud_age_s").value)
        self.max_pose_age = float(gp("max_pose_age_s").value)
        self.get_logger().info(f"parameters changed: {', '.join(names)}")

    def status(self) -> dict:
        """The node's /diagnostics content (``STATUS_WHAT``): mode, grids built, the inputs'
        ages, build and completion times (p50 / p99, ms), rejections per reason. OK while
        waiting for inputs (the idle state); WARN while rejections grow."""
        now = self._now_s()

        def age(stamp):
            return diag.age_s(now, None if stamp is None else conv.stamp_to_s(stamp))

        waiting = None if self.last_grid is not None else (
            "a hand pose" if self.T_W_hand is None else
            "an object pose" if self.mesh_mode else "a point cloud")
        return {
            "state": f"{'mesh' if self.mesh_mode else 'point-cloud'} mode, "
                     + (f"{self.builds} grid(s) built" if waiting is None
                        else f"waiting for {waiting}"),
            "object_id": self.object_id,
            "grids": self.builds,
            "hand_pose_age_s": age(self.grasp_stamp),
            "object_pose_age_s": age(self.pose_stamp),
            "cloud_age_s": age(self.completed_stamp),
            "build_latency": self.build_latency.summary(),
            "completion_latency": self.completion_latency.summary(),
            "rejections": dict(self.rejections),
        }

    @staticmethod
    def _load_mesh_file(path: str) -> np.ndarray:
        import trimesh

        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"object_mesh {path!r} does not exist")
        bounds.check_mesh_file(p)  # size (and a binary STL's face count) before parsing
        try:
            mesh = trimesh.load(p, force="mesh")
        except Exception as exc:  # trimesh raises many types for corrupt files
            raise ValueError(f"object_mesh {path!r} cannot be read: {exc}") from exc
        tris = np.asarray(mesh.triangles, dtype=float)
        if tris.size == 0 or not np.all(np.isfinite(tris)):
            raise ValueError(f"object_mesh {path!r} has no finite triangles")
        if len(tris) > bounds.MESH_FACES_MAX:
            raise ValueError(f"object_mesh {path!r}: {len(tris)} faces, budget "
                             f"{bounds.MESH_FACES_MAX} (tmd_torque.bounds)")
        return tris

    # -- helpers --------------------------------------------------------------------------
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, reason: str, detail: str) -> None:
        self.rejections[reason] += 1
        self.throttled.warning(reason, lambda: f"{detail}; no grid published")

    def _check_header(self, header, max_age_s: float, what: str) -> None:
        if header.frame_id != self.world_frame:
            raise conv.ConversionError(
                f"{what}: frame_id {header.frame_id!r}, expected {self.world_frame!r}")
        conv.check_age(header.stamp, self._now_s(), max_age_s, what)

    def _publish(self, grid: np.ndarray, stamp, source: str) -> None:
        if self.pins.unsafe:  # safe state: the latched grid stays the last safe one
            self.rejections["input_publishers"] += 1
            self.throttled.warning("input_publishers", lambda: (
                f"no grid published (safe state): {self.pins.unsafe_reason()}"))
            return
        self.last_grid = grid
        self.builds += 1
        self.grid_pub.publish(conv.make_sdf_grid(
            grid, self.spec, stamp=stamp, frame_id=self.hand_frame, object_id=self.object_id,
            source=source))

    # -- callbacks ------------------------------------------------------------------------
    @guarded
    def _on_grasp_state(self, msg: GraspState) -> None:
        try:
            self._check_header(msg.header, self.max_pose_age, "grasp_state")
            conv.grasp_state_arrays(msg, hand.ACTUATED_JOINT_NAMES)
            T = conv.pose_to_matrix(msg.hand_pose)
        except (conv.ConversionError, ValueError) as err:
            self._reject("grasp_state", str(err))
            return
        self.T_W_hand, self.grasp_stamp = T, msg.header.stamp
        self._maybe_rebuild()

    @guarded
    def _on_hand_pose_world(self, msg: PoseStamped) -> None:
        try:
            self._check_header(msg.header, self.max_pose_age, "hand_pose_world")
            T = conv.pose_to_matrix(msg.pose)
        except (conv.ConversionError, ValueError) as err:
            self._reject("hand_pose_world", str(err))
            return
        self.T_W_hand, self.grasp_stamp = T, msg.header.stamp
        self._maybe_rebuild()

    @guarded
    def _on_object_pose(self, msg: PoseStamped) -> None:
        try:
            self._check_header(msg.header, self.max_pose_age, "object_pose")
            T = conv.pose_to_matrix(msg.pose)
        except (conv.ConversionError, ValueError) as err:
            self._reject("object_pose", str(err))
            return
        self.T_W_object, self.pose_stamp = T, msg.header.stamp
        self._maybe_rebuild()

    @guarded
    def _on_points(self, msg: PointCloud2) -> None:
        try:
            self._check_header(msg.header, self.max_cloud_age, "points")
            pts_w = conv.point_cloud2_xyz(msg, drop_invalid=self.drop_invalid)
        except conv.ConversionError as err:
            self._reject("points", str(err))
            return
        if self.T_W_hand is None:
            self._reject("no_grasp_state", "point cloud before the first hand pose")
            return
        # crop to the grid cube (+ margin) in the hand frame; split object / free space
        T_hand_W = np.linalg.inv(self.T_W_hand)  # noqa: N806
        p_hand = transform_points(T_hand_W, pts_w)
        lo, hi = self.spec.bounds_m()
        in_box = np.all((p_hand >= lo - self.crop_margin) & (p_hand <= hi + self.crop_margin),
                        axis=1)
        is_obj = in_box & (pts_w[:, 2] > self.table_z + self.table_tol)
        obj, free = pts_w[is_obj], pts_w[~is_obj]
        if len(obj) < self.min_object_points:
            self._reject("points", f"points: {len(obj)} object points near the hand "
                                   f"(need {self.min_object_points})")
            return
        if self.completed is not None:
            vis = self.completed.visible_world_m
            change = cloud_change_m(self.completed_tree, vis, obj)
            ratio = len(obj) / max(len(vis), 1)
            if change <= self.cloud_change and 0.7 <= ratio <= 1.0 / 0.7:
                return self._maybe_rebuild()
        t0 = time.perf_counter()
        try:
            result = complete_shape(obj, self.camera_pos, table_z_m=self.table_z,
                                    free_points_world_m=free, config=self.completion)
        except ValueError as err:
            self._reject("completion", f"completion failed: {err}")
            return
        self.completion_latency.add(time.perf_counter() - t0)
        self.completed = result
        self.completed_tree = cKDTree(result.visible_world_m)
        self.completed_stamp = msg.header.stamp
        self._maybe_rebuild()

    def _maybe_rebuild(self) -> None:
        if self.T_W_hand is None:
            return
        if self.mesh_mode:
            if self.T_W_object is None:
                return
            pose = np.linalg.inv(self.T_W_object) @ self.T_W_hand  # T_object_hand
            stamp = max(self.grasp_stamp, self.pose_stamp, key=conv.stamp_to_s)
        else:
            if self.completed is None:
                return
            pose = self.T_W_hand
            stamp = self.completed_stamp
        if (self.built_pose is not None and self.built_completion is self.completed
                and grid_displacement_m(self.spec, pose, self.built_pose)
                <= self.rebuild_displacement):
            return
        t0 = time.perf_counter()
        if self.mesh_mode:
            T_hand_object = np.linalg.inv(pose)  # noqa: N806
            tris = self.object_tris @ T_hand_object[:3, :3].T + T_hand_object[:3, 3]
            source = "mesh"
            grid = sdf_from_mesh(tris, self.spec)
        else:  # the completed (convex) shape: the core's observed-grid method
            grid = sdf_for_observed(self.completed.mesh_world, np.linalg.inv(pose), self.spec)
            source = "point_cloud_completed"
        self.last_build_s = time.perf_counter() - t0
        self.build_latency.add(self.last_build_s)
        self.built_pose, self.built_completion = pose, self.completed
        self._publish(grid, stamp, source)


def main(args=None) -> None:
    run_node(VoxelizerNode, args)


if __name__ == "__main__":
    main()
