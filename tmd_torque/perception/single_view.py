"""The observed shape of an object (Sec. IV-A): one synthetic depth view, completed.

The object rests upright on the table (its frame at the world origin); the camera looks at the
middle of its height, 0.54 m (``CAMERA_DISTANCE_M``) from it, at azimuth ~ U(0, 360) deg and
elevation ~ U(13, 36) deg (``ELEVATION_RANGE_DEG``; the two views of ``bench/bench_voxelizer.py``),
drawn from ``default_rng([object_seed(object_id), 7])`` (``tmd_torque.seeding``), so the view
depends on the object id only. The 160 x 120 pinhole view (40 deg field of view,
``depth_view.render_point_cloud``) is completed by ``completion.complete_shape`` (the voxelizer
node's completion), with the table points as free space. Its grid in the hand frame:
``sdf_grid.sdf_for_observed`` (the completed shape is convex; ``OBSERVED_SDF_METHOD``).
"""

from __future__ import annotations

import math

import numpy as np

from tmd_torque.perception.completion import complete_shape
from tmd_torque.perception.depth_view import render_point_cloud
from tmd_torque.seeding import object_seed

CAMERA_DISTANCE_M = 0.54
ELEVATION_RANGE_DEG = (13.0, 36.0)


def observed_view(mesh_object, object_id: str):
    """(camera position, look-at) (m, world = object frame at rest) of the object's synthetic
    view (module docstring)."""
    rng = np.random.default_rng([object_seed(object_id), 7])
    az = rng.uniform(0.0, 2 * math.pi)
    el = math.radians(rng.uniform(*ELEVATION_RANGE_DEG))
    look = np.array([0.0, 0.0, float(mesh_object.bounds[1, 2]) / 2])
    cam = look + CAMERA_DISTANCE_M * np.array([math.cos(el) * math.cos(az),
                                               math.cos(el) * math.sin(az), math.sin(el)])
    return cam, look


def complete_object(mesh_object, object_id: str, view_noise=None):
    """(completed mesh in the object frame, view info) of the object's synthetic view.

    ``view_noise``: optional ``DepthView -> DepthView`` applied to the rendered view before the
    completion (the sensor-noise model, ``tmd_torque.perception.noise``)."""
    cam, look = observed_view(mesh_object, object_id)
    view = render_point_cloud(mesh_object, cam, look, 160, 120, 40.0, table_z_m=0.0)
    if view_noise is not None:
        view = view_noise(view)
    free = view.points_world_m[view.on_table]
    res = complete_shape(view.object_points_world_m, cam, free_points_world_m=free)
    info = {"camera_m": [float(v) for v in cam], "n_points": int((~view.on_table).sum()),
            "plane": None if res.plane_normal is None else [float(v) for v in res.plane_normal],
            "fallback": getattr(res, "fallback_reason", None)}
    return res.mesh_world, info
