"""The observed grid's fast path against its references (perception.kernels, sdf_grid, completion).

- ``sdf_from_convex_mesh`` against a brute-force distance (every voxel to every triangle, numpy,
  inside by the largest face-plane distance) at random rotations: the same grid to float32;
- ``sdf_for_observed`` (convex, the default) against ``method="reference"`` (``sdf_for_object``)
  on completed YCB views at random poses, within the tolerance stated in docs/DATASET.md;
- the bucketed completion scorer against the KD-tree reference: the same completion;
- the bucketed nearest-neighbour distances against the KD tree's.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from tmd_torque.objects import load_object
from tmd_torque.perception import completion as C
from tmd_torque.perception import sdf_grid as S
from tmd_torque.perception.depth_view import render_point_cloud
from tmd_torque.perception.single_view import complete_object, observed_view

SPEC = S.DEFAULT_GRID
#: stated tolerance of the convex observed grid against the reference (docs/DATASET.md: the
#: reference's own band error, it overestimates by up to 2 r_shell = 8.7 mm in theory; measured
#: max 3.2 mm, mean over the band <= 0.12 mm per object, no sign differences)
TOL_MAX_MM = 4.0
TOL_MEAN_MM = 0.2
TOL_SIGN_SHARE = 1e-3


def _random_pose(mesh, rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
    T[:3, 3] = np.asarray(SPEC.centre_hand_m) + rng.uniform(-0.02, 0.02, 3) - T[:3, :3] @ centre
    return T


def _brute_convex_sdf(verts: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Independent: every voxel against every triangle (sdf_grid.point_triangle_distance),
    inside from the largest face-plane distance, clipped."""
    _, tris, nrm, off = S.convex_planes(verts, faces)
    P = SPEC.voxel_centres_m().reshape(-1, 3)
    L = np.max(P @ nrm.T - off, axis=1)
    d = np.full(len(P), np.inf)
    for t in tris:
        d = np.minimum(d, S.point_triangle_distance(P, *(np.broadcast_to(v, P.shape) for v in t)))
    out = np.where(L <= 0.0, L, d)
    return np.clip(out, -SPEC.truncation_m, SPEC.truncation_m).reshape(SPEC.shape)


@pytest.fixture(scope="module")
def completed_mug():
    mesh = load_object("ycb:025_mug").mesh
    return mesh, complete_object(mesh, "ycb:025_mug")[0]


@pytest.mark.parametrize("which", ["box", "mug"])
def test_convex_sdf_matches_brute_force(which, completed_mug):
    rng = np.random.default_rng(3)
    if which == "box":
        mesh = trimesh.creation.box((0.06, 0.04, 0.10))  # coplanar triangle pairs, sharp edges
    else:
        mesh = completed_mug[1]
    for _ in range(3 if which == "box" else 1):
        T = _random_pose(mesh, rng)
        v = mesh.vertices @ T[:3, :3].T + T[:3, 3]
        fast = S.sdf_from_convex_mesh(v, mesh.faces, SPEC)
        ref = _brute_convex_sdf(v, np.asarray(mesh.faces))
        assert fast.shape == SPEC.shape and fast.dtype == np.float32
        assert np.max(np.abs(fast - ref)) < 1e-6
        assert np.any(fast < 0) and np.any(np.abs(fast) < SPEC.truncation_m)


@pytest.mark.parametrize("name", ["ycb:025_mug", "ycb:005_tomato_soup_can"])
def test_fast_observed_grid_within_tolerance_of_reference(name):
    mesh = load_object(name).mesh
    completed = complete_object(mesh, name)[0]
    rng = np.random.default_rng(5)
    for _ in range(2):
        T = _random_pose(mesh, rng)
        fast = S.sdf_for_observed(completed, T, SPEC)  # the default: convex
        ref = S.sdf_for_observed(completed, T, SPEC, method="reference")
        e = np.abs(fast.astype(float) - ref)
        band = (np.abs(ref) < SPEC.truncation_m) | (np.abs(fast) < SPEC.truncation_m)
        assert band.sum() > 1000
        assert 1e3 * e.max() <= TOL_MAX_MM
        assert 1e3 * e[band].mean() <= TOL_MEAN_MM
        assert np.mean(np.sign(fast) != np.sign(ref)) <= TOL_SIGN_SHARE
        # the reference never underestimates (distances to true surface points), the convex
        # path is exact: it is never (beyond float32 rounding) above the reference outside
        out = ref > 0
        assert np.all(fast[out] <= ref[out] + 1e-6)


def test_observed_default_and_bad_method():
    assert S.OBSERVED_SDF_METHOD in S.OBSERVED_SDF_METHODS
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    with pytest.raises(ValueError, match="observed SDF method"):
        S.sdf_for_observed(box, np.eye(4), SPEC, method="fast")


def test_convex_planes_rejects_a_non_convex_surface():
    a = trimesh.creation.box((0.05, 0.05, 0.05))
    b = trimesh.creation.box((0.05, 0.05, 0.05))
    b.apply_translation((0.04, 0.04, 0.0))
    both = trimesh.util.concatenate([a, b])
    with pytest.raises(ValueError, match="not convex"):
        S.convex_planes(both.vertices, both.faces)
    with pytest.raises(ValueError, match="faces"):
        S.convex_planes(a.vertices, np.array([[0, 1, 99]]))


@pytest.mark.parametrize("name", ["ycb:006_mustard_bottle", "ycb:013_apple", "hull:3"])
def test_bucketed_scorer_gives_the_reference_completion(name):
    mesh = load_object(name).mesh
    cam, look = observed_view(mesh, name)
    view = render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)
    obj, free = view.object_points_world_m, view.points_world_m[view.on_table]
    ref = C.complete_shape(obj, cam, free_points_world_m=free,
                           config=C.CompletionConfig(scorer="kdtree"))
    fast = C.complete_shape(obj, cam, free_points_world_m=free)
    assert np.array_equal(ref.points_world_m, fast.points_world_m)
    assert ref.violation == fast.violation and ref.fallback_reason == fast.fallback_reason
    assert np.array_equal(ref.mesh_world.faces, fast.mesh_world.faces)
    # and the per-plane counts equal the reference's per-plane violations
    v = C._View(cam, np.concatenate([obj, free]))
    pts = obj[:: max(1, len(obj) // 100)]
    xbar = obj.mean(axis=0)
    normals = np.array([[np.cos(t), np.sin(t), 0.0] for t in (0.3, 1.9, 4.0)])
    offsets = np.array([0.0, 0.01, 0.03])
    h = np.stack([(pts - xbar) @ n for n in normals])
    counts = v.violation_counts(pts, h, normals, offsets, 0.004, -0.004)
    for a, n in enumerate(normals):
        for b, s in enumerate(offsets):
            mirrored = pts - 2.0 * (h[a] - s)[:, None] * n
            bad = v.violations(mirrored, 0.004) | (mirrored[:, 2] < -0.004)
            assert counts[a, b] == int(bad.sum())
    # the mirrored points of these planes include violations and non-violations
    assert 0 < counts.sum() < counts.size * len(pts)


def test_bucketed_nn_distances_match_the_kd_tree():
    rng = np.random.default_rng(2)
    cam = np.zeros(3)
    # a dense patch, a sparse far cluster and a duplicate direction
    pts = np.concatenate([rng.normal([0, 0, 1], [0.05, 0.05, 0.0], (3000, 3)),
                          rng.normal([0.4, 0.3, 1], 0.02, (5, 3)), [[0.1, 0.1, 1.0]] * 2])
    v = C._View(cam, pts)
    ref = cKDTree(v.u).query(v.u, k=2)[0][:, 1]
    assert np.array_equal(v._nn_distances(), ref)
    assert np.min(ref) == 0.0


def test_kernel_warm_up_runs():
    from tmd_torque.perception.kernels import warm_up

    warm_up()  # compiles or loads every kernel on tiny inputs; raises if a signature broke
