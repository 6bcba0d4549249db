"""Perception for torque prediction (paper Sec. IV-A): the object observation o of Eq. (7).

``sdf_grid``: the 48^3 signed distance grid in the hand frame, from a mesh or a completed point set
(``ObjectSdf``: one object-frame SDF per object, resampled per pose: the fast path; and
``sdf_for_observed``: the observed grid of a completed, convex shape, by ``OBSERVED_SDF_METHOD``).
``kernels``: compiled loops of the observed grid (convex distance, bucketed view rays).
``depth_view``: synthetic single-view depth point clouds (pinhole camera, exact ray casting).
``completion``: geometric completion of the unseen side of a single-view point cloud.
``single_view``: the observed shape of an object: one seeded synthetic view, completed.
"""

from tmd_torque.perception.completion import CompletionConfig, CompletionResult, complete_shape
from tmd_torque.perception.depth_view import DepthView, render_point_cloud
from tmd_torque.perception.sdf_grid import (
    DEFAULT_GRID,
    OBSERVED_SDF_METHOD,
    OBSERVED_SDF_METHODS,
    GridSpec,
    ObjectSdf,
    inside_mask,
    pose_matrix,
    sdf_for_convex_object,
    sdf_for_object,
    sdf_for_observed,
    sdf_from_convex_mesh,
    sdf_from_mesh,
    sdf_from_points,
    transform_points,
)

__all__ = [
    "DEFAULT_GRID",
    "OBSERVED_SDF_METHOD",
    "OBSERVED_SDF_METHODS",
    "CompletionConfig",
    "CompletionResult",
    "DepthView",
    "GridSpec",
    "ObjectSdf",
    "complete_shape",
    "inside_mask",
    "pose_matrix",
    "render_point_cloud",
    "sdf_for_convex_object",
    "sdf_for_object",
    "sdf_for_observed",
    "sdf_from_convex_mesh",
    "sdf_from_mesh",
    "sdf_from_points",
    "transform_points",
]
