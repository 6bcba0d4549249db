"""Plausibility bounds of the single-view shape completion (issue 11, "Observed SDFs must not lie").

The failure these tests come from (bench/bench_voxelizer.py --split test, before the bounds):
048_hammer in the bench's "high" view was mirrored about a plane 0.26 m behind its visible points
(the mirrored points fall outside the camera's field of view, so they contradict nothing) and
completed to a shape 0.82 m across (Chamfer 9.6 -> 154.5 mm); a bare 0.33 m bar does the same.
"""

import dataclasses

import numpy as np
import pytest
import trimesh
from scipy.spatial.distance import pdist

from tmd_torque.objects import load_object
from tmd_torque.perception import CompletionConfig, CompletionResult, complete_shape
from tmd_torque.perception import render_point_cloud as render
from tmd_torque.perception.completion import FALLBACK_REASONS

HIGH = np.array([0.40, -0.25, 0.32])  # bench/bench_voxelizer.py VIEWS["high"]
UNBOUNDED = CompletionConfig(max_plane_gap_frac=10.0, max_extent_m=10.0, max_growth=100.0)


def _view(mesh, cam):
    v = render(mesh, cam, [0.0, 0.0, mesh.bounds[1, 2] / 2], 160, 120, 40.0, table_z_m=0.0)
    return v.object_points_world_m, v.points_world_m[v.on_table]


def _complete(view, cam, config=CompletionConfig()):
    obj, free = view
    return complete_shape(obj, cam, free_points_world_m=free, config=config)


def _diameter(mesh) -> float:
    return float(np.max(pdist(mesh.vertices)))


@pytest.fixture(scope="module")
def hammer_view():
    return _view(load_object("ycb:048_hammer").mesh, HIGH)


@pytest.fixture(scope="module")
def bar_view():
    bar = trimesh.creation.box((0.33, 0.03, 0.03))
    bar.apply_translation([0.0, 0.0, 0.015])
    return _view(bar, HIGH)


@pytest.mark.parametrize("which", ["hammer_view", "bar_view"])
def test_long_object_falls_back_to_the_visible_hull_and_says_so(which, request):
    view = request.getfixturevalue(which)
    loose = _complete(view, HIGH, UNBOUNDED)  # the failure: without bounds, > 0.7 m across
    assert loose.fallback_reason is None and _diameter(loose.mesh_world) > 0.7
    r = _complete(view, HIGH)
    vis = _complete(view, HIGH, CompletionConfig(method="visible_hull"))
    assert r.plane_normal is None and r.plane_offset_m is None
    assert r.fallback_reason.startswith("too_large:"), r.fallback_reason
    assert r.fallback_reason.endswith("visible hull used")
    # the shape is the visible hull: no larger than the size prior or the visible points allow
    limit = max(CompletionConfig().max_extent_m, r.visible_extent_m)
    assert _diameter(r.mesh_world) <= limit + 1e-9
    assert r.extent_m == pytest.approx(r.visible_extent_m)
    assert r.visible_extent_m == pytest.approx(_diameter(vis.mesh_world), abs=1e-9)
    assert r.mesh_world.volume == pytest.approx(vis.mesh_world.volume, rel=1e-9)
    assert r.mesh_world.is_watertight
    assert vis.fallback_reason is None  # visible_hull is asked for, not a fallback


def test_each_bound_alone_rejects_the_hammer_view(hammer_view):
    # the gap bound alone: the plane the view accepts best lies 0.26 m behind the hammer
    r = _complete(hammer_view, HIGH, dataclasses.replace(UNBOUNDED, max_plane_gap_frac=0.0))
    assert r.fallback_reason.startswith("plane_too_far:"), r.fallback_reason
    assert "0.257 m behind" in r.fallback_reason
    # the growth bound alone (default 1.5 x the visible hull's diameter)
    r = _complete(hammer_view, HIGH, dataclasses.replace(UNBOUNDED, max_growth=1.5))
    assert r.fallback_reason.startswith("grows_too_much:"), r.fallback_reason
    assert r.extent_m <= 1.5 * r.visible_extent_m
    # the size prior alone
    r = _complete(hammer_view, HIGH, dataclasses.replace(UNBOUNDED, max_extent_m=0.3))
    assert r.fallback_reason.startswith("too_large:"), r.fallback_reason
    assert r.fallback_reason.split(":")[0] in FALLBACK_REASONS


def test_plausible_completion_is_unchanged_and_within_the_bounds():
    cyl = trimesh.creation.cylinder(radius=0.035, height=0.12, sections=64)
    cyl.apply_translation([0.0, 0.0, 0.06])
    cam = np.array([0.45, 0.2, 0.12])
    view = _view(cyl, cam)
    r = _complete(view, cam)
    loose = _complete(view, cam, UNBOUNDED)
    assert r.fallback_reason is None and r.plane_normal is not None
    np.testing.assert_array_equal(r.plane_normal, loose.plane_normal)  # bounds don't bite here
    assert r.plane_offset_m == loose.plane_offset_m
    assert r.extent_m == pytest.approx(_diameter(r.mesh_world), abs=1e-9)
    assert r.extent_m <= CompletionConfig().max_growth * r.visible_extent_m
    assert r.extent_m <= 0.2  # the cylinder is 0.139 m across (diagonal)


def test_mirror_inconsistent_with_the_view_is_reported():
    bar = trimesh.creation.box((0.03, 0.33, 0.03))  # the bar seen from the side
    bar.apply_translation([0.0, 0.0, 0.015])
    r = _complete(_view(bar, HIGH), HIGH)
    assert r.plane_normal is None
    assert r.fallback_reason.startswith("mirror_inconsistent:"), r.fallback_reason
    assert r.violation > CompletionConfig().max_violation


def test_config_and_result_stay_backward_compatible():
    with pytest.raises(ValueError):
        CompletionConfig(max_growth=0.9)
    with pytest.raises(ValueError):
        CompletionConfig(max_extent_m=0.0)
    with pytest.raises(ValueError):
        CompletionConfig(max_plane_gap_frac=float("nan"))
    r = CompletionResult(trimesh.creation.box(), np.zeros((8, 3)), np.zeros((8, 3)), None, None,
                         0.0, True)  # the fields of before, positionally
    assert r.fallback_reason is None
