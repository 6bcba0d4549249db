"""The observed grid's compiled stages against independent computations (perception.kernels).

- the compiled rasteriser against the numpy one (the same depths, bit for bit) and, through the
  default path, against trimesh's ray casting (test_perception.py);
- the lazy completion scorer (best first over lower bounds) against the full counts: the same
  completion on views that accept a plane, fall back as inconsistent, too large or growing too
  much (plane_too_far: no bench view or override found that reaches it), and with ties of cost;
  the planes it gives out in the order of the exact costs;
- the counting-sort buckets against numpy's stable argsort;
- the convex SDF's feature walk against the descent everywhere, trimesh's signed distance
  (closest points on the mesh) at sample voxels, and the adjacency it walks on;
- the compiled convexity check and the column reductions against numpy.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tmd_torque.objects import load_object
from tmd_torque.perception import completion as C
from tmd_torque.perception import kernels as K
from tmd_torque.perception import sdf_grid as S
from tmd_torque.perception.depth_view import render_point_cloud
from tmd_torque.perception.single_view import complete_object, observed_view

SPEC = S.DEFAULT_GRID


def _view(name: str):
    mesh = load_object(name).mesh
    cam, look = observed_view(mesh, name)
    return mesh, cam, look


def _random_pose(mesh, rng) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
    T[:3, 3] = np.asarray(SPEC.centre_hand_m) + rng.uniform(-0.02, 0.02, 3) - T[:3, :3] @ centre
    return T


@pytest.mark.parametrize("name", ["ycb:025_mug", "box:0.05,0.05,0.1"])
def test_compiled_rasteriser_gives_the_numpy_depths(name):
    mesh, cam, look = _view(name)
    ref = render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0, rasterizer="numpy")
    new = render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)
    assert np.array_equal(ref.points_world_m, new.points_world_m)
    assert np.array_equal(ref.on_table, new.on_table)
    assert np.array_equal(ref.pixel_rc, new.pixel_rc)
    assert (~new.on_table).sum() > 100
    with pytest.raises(ValueError, match="rasterizer"):
        render_point_cloud(mesh, cam, look, rasterizer="gpu")


def _same(a, b) -> None:
    assert np.array_equal(a.points_world_m, b.points_world_m)
    assert a.violation == b.violation and a.fallback_reason == b.fallback_reason
    assert a.on_table == b.on_table and a.plane_offset_m == b.plane_offset_m
    assert np.array_equal(a.mesh_world.vertices, b.mesh_world.vertices)
    assert np.array_equal(a.mesh_world.faces, b.mesh_world.faces)


@pytest.mark.parametrize("name, overrides, expect", [
    ("hull:3", {}, None),  # a plane is accepted
    ("ycb:048_hammer", {}, "too_large"),
    ("box:0.05,0.05,0.1", {}, "mirror_inconsistent"),
    ("hull:3", {"max_extent_m": 0.01}, "too_large"),
    ("hull:3", {"max_growth": 1.0}, "grows_too_much"),
    ("hull:3", {"compact_weight": 0.0}, None),  # many planes of equal cost: ties by order
])
def test_lazy_scorer_gives_the_full_counts_completion(name, overrides, expect):
    mesh, cam, look = _view(name)
    view = render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)
    obj, free = view.object_points_world_m, view.points_world_m[view.on_table]
    full = C.complete_shape(obj, cam, free_points_world_m=free,
                            config=C.CompletionConfig(scorer="buckets", **overrides))
    timings = {}
    lazy = C.complete_shape(obj, cam, free_points_world_m=free,
                            config=C.CompletionConfig(scorer="lazy", **overrides),
                            timings=timings)
    _same(full, lazy)
    if expect is None:
        assert lazy.fallback_reason is None and lazy.plane_normal is not None
    else:
        assert lazy.fallback_reason.startswith(expect)
    assert set(timings) == {"visible_hull", "rays", "planes", "mesh"}
    assert all(t >= 0.0 for t in timings.values())


@pytest.mark.parametrize("budget", [10**9, 500])  # never flushed; flushed early on
def test_best_first_gives_planes_in_the_order_of_the_exact_costs(budget):
    mesh, cam, look = _view("ycb:025_mug")
    view = render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)
    obj, free = view.object_points_world_m, view.points_world_m[view.on_table]
    v = C._View(cam, np.concatenate([obj, free]), compiled=True)
    pts = obj[:: max(1, len(obj) // 150)]
    xbar = obj.mean(axis=0)
    normals = np.array([[np.cos(t), np.sin(t), 0.0] for t in np.linspace(0.0, 6.0, 9)])
    offsets = np.arange(0.0, 0.06, 0.006)
    h = np.stack([(pts - xbar) @ n for n in normals])
    full = v.violation_counts(pts, h, normals, offsets, 0.004, -0.004).reshape(-1)
    compact = 0.05 * np.tile(offsets, len(normals)) / 0.06
    exact_order = np.argsort(full / len(pts) + compact, kind="stable")
    q_lo, cell, gx, gy, start, order = v._ray_buckets()
    n_k = full.size
    hkey, hidx = np.empty(n_k), np.empty(n_k, dtype=np.int64)
    state = np.array([K.best_first_init(compact, hkey, hidx), budget, 0])
    counts, done = np.zeros(n_k, dtype=np.int64), np.zeros(n_k, dtype=np.int64)
    pops = np.zeros(n_k, dtype=np.int64)
    out = []
    for _ in range(12):
        k = K.best_first_next(state, hkey, hidx, counts, done, pops, compact, len(offsets),
                              np.ascontiguousarray(pts), np.ascontiguousarray(h), normals,
                              offsets, np.asarray(cam, dtype=float), v.axis, v.cos_field, v.e1,
                              v.e2, q_lo, cell, gx, gy, start,
                              np.ascontiguousarray(v.u[order]), np.ascontiguousarray(v.r[order]),
                              v.ray_radius, 0.004, -0.004)
        out.append(k)
        assert counts[k] == full[k] and done[k] == len(pts)  # given out: exact
    assert out == exact_order[:12].tolist()
    # the others: lower bounds of their counts (exact once flushed), not all counted to the end
    # unless flushed
    rest = np.setdiff1d(np.arange(n_k), out)
    assert np.all(counts[rest] <= full[rest])
    if budget > 10**8:
        assert state[2] == 0 and np.sum(done[rest]) < rest.size * len(pts)
    else:
        assert state[2] == 1 and np.array_equal(counts, full)


def test_counting_sort_buckets_equal_numpy():
    rng = np.random.default_rng(4)
    q = np.concatenate([rng.normal(0.0, 0.1, (3000, 2)), [[0.05, 0.05]] * 3])
    a = C._bucket_grid(q, 0.01, compiled=False)
    b = C._bucket_grid(q, 0.01, compiled=True)
    assert a[2:4] == b[2:4]
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y))
    lo, hi = C._col_min_max(q)
    assert np.array_equal(lo, q.min(axis=0)) and np.array_equal(hi, q.max(axis=0))


@pytest.mark.parametrize("which", ["box", "mug"])
def test_feature_walk_equals_the_descent_and_trimesh(which):
    rng = np.random.default_rng(11)
    if which == "box":
        mesh = trimesh.creation.box((0.06, 0.04, 0.10))  # coplanar pairs: walks across them
    else:
        mesh = complete_object(load_object("ycb:025_mug").mesh, "ycb:025_mug")[0]
    T = _random_pose(mesh, rng)
    walk = S.sdf_for_convex_object(mesh, T, SPEC)
    desc = S.sdf_for_convex_object(mesh, T, SPEC, voronoi=False)
    assert np.array_equal(walk, desc)
    # independent: trimesh's closest points on the posed mesh (its signed distance is positive
    # inside), at voxels of the band on both sides
    posed = mesh.copy()
    posed.apply_transform(T)
    centres = SPEC.voxel_centres_m().reshape(-1, 3)
    band = np.flatnonzero(np.abs(walk.reshape(-1)) < SPEC.truncation_m - 1e-4)
    pick = rng.choice(band, 300, replace=False)
    ref = -trimesh.proximity.signed_distance(posed, centres[pick])
    err = np.abs(walk.reshape(-1)[pick] - ref)
    assert np.max(err[ref > 0]) < 1e-6  # outside (the walk): float32 rounding
    # inside (the largest face-plane distance, not the walk): a sliver triangle of the hull has
    # a tilted plane, up to ~10 um off at cm depth (measured 9.7 um on the mug's grid)
    assert np.max(err[ref < 0]) < 2e-5
    assert np.any(ref < 0) and np.any(ref > 0)


def test_convex_adjacency_and_excess():
    mesh = complete_object(load_object("ycb:025_mug").mesh, "ycb:025_mug")[0]
    faces, tris, nrm, off = S.convex_planes(mesh.vertices, mesh.faces)
    adj, ptr, idx = S._convex_adjacency(faces, len(mesh.vertices))
    assert np.all(adj >= 0)  # closed: every edge has its two triangles
    for f in range(0, len(faces), 7):
        for e in range(3):
            g = adj[f, e]
            edge = {faces[f, e], faces[f, (e + 1) % 3]}
            assert g != f and edge <= set(faces[g].tolist())
            assert f in adj[g]
    edges = {frozenset((int(f[e]), int(f[(e + 1) % 3]))) for f in faces for e in range(3)}
    for v in range(0, len(mesh.vertices), 5):
        nb = set(idx[ptr[v]:ptr[v + 1]].tolist())
        assert nb == {u for e in edges if v in e for u in e if u != v}
    pts = np.asarray(mesh.vertices)
    assert K.max_plane_excess(pts, nrm, off) == pytest.approx(float(np.max(pts @ nrm.T - off)),
                                                              abs=1e-15)
    outside = pts + 0.01 * (pts - pts.mean(axis=0))
    assert K.max_plane_excess(outside, nrm, off) > 1e-4
