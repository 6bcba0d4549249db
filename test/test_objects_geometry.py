"""Signed distance / closest point / normal against closed forms and trimesh's mesh queries."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trimesh.triangles import closest_point as closest_on_triangles

from tmd_torque.objects import closest_point_and_normal, load_object, signed_distance


def _points_around(obj, rng, n=400, pad=0.03):
    lo, hi = obj.bounds_object_m
    return rng.uniform(lo - pad, hi + pad, size=(n, 3))


def test_sphere_closed_form():
    rng = np.random.default_rng(0)
    obj = load_object("sphere:0.04")
    c = np.array([0, 0, 0.04])
    p = _points_around(obj, rng)
    closest, n, d = closest_point_and_normal(obj, p)
    r = np.linalg.norm(p - c, axis=1)
    np.testing.assert_allclose(d, r - 0.04, atol=1e-12)
    u = (p - c) / r[:, None]
    np.testing.assert_allclose(n, u, atol=1e-12)
    np.testing.assert_allclose(closest, c + 0.04 * u, atol=1e-12)
    np.testing.assert_allclose(signed_distance(obj, p), d)


def _box_sd_closed_form(p, half, centre):
    """Outside: distance to the clamped point; inside: minus the distance to the nearest face."""
    r = p - centre
    clamped = np.clip(r, -half, half)
    outside = np.linalg.norm(r - clamped, axis=1)
    inside = np.min(half - np.abs(r), axis=1)
    return np.where(np.all(np.abs(r) <= half, axis=1), -inside, outside)


def test_box_closed_form_and_face_normals():
    rng = np.random.default_rng(1)
    obj = load_object("box:0.06,0.10,0.18")
    half, centre = np.array([0.03, 0.05, 0.09]), np.array([0, 0, 0.09])
    p = _points_around(obj, rng, n=1000)
    closest, n, d = closest_point_and_normal(obj, p)
    np.testing.assert_allclose(d, _box_sd_closed_form(p, half, centre), atol=1e-12)
    # the closest points lie on the box surface and at |d| from p
    q = np.abs(closest - centre) - half
    np.testing.assert_allclose(q.max(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p - closest, axis=1), np.abs(d), atol=1e-12)
    # points near a face centre (off the edges): normal is that face's axis, sign outward
    face_pts = centre + np.array([[0.031, 0.0, 0.0], [0.0, -0.049, 0.01], [0.0, 0.01, 0.0905]])
    _, n_f, _ = closest_point_and_normal(obj, face_pts)
    np.testing.assert_allclose(n_f, [[1, 0, 0], [0, -1, 0], [0, 0, 1]], atol=1e-12)
    # independent: trimesh's exact triangle distance on the box mesh, sign by containment
    closest_t, dist_t, _ = trimesh.proximity.closest_point(obj.mesh, p)
    sign = np.where(obj.mesh.contains(p), -1.0, 1.0)
    np.testing.assert_allclose(d, sign * dist_t, atol=1e-9)


def _brute_force_distance(mesh, p):
    """Unsigned distance of each point to every triangle (trimesh.triangles), minimum."""
    tri = mesh.triangles
    return np.array([np.min(np.linalg.norm(closest_on_triangles(tri, np.repeat(q[None], len(tri),
                                                                                0)) - q, axis=1))
                     for q in p])


def test_cylinder_closed_form_against_fine_mesh():
    rng = np.random.default_rng(2)
    obj = load_object("cylinder:0.03,0.12")
    p = _points_around(obj, rng, n=300)
    _, n, d = closest_point_and_normal(obj, p)
    fine = trimesh.creation.cylinder(radius=0.03, height=0.12, sections=512)
    fine.apply_translation([0, 0, 0.06])
    sign = np.where(fine.contains(p), -1.0, 1.0)
    sagitta = 0.03 * (1 - np.cos(np.pi / 512))
    np.testing.assert_allclose(d, sign * _brute_force_distance(fine, p), atol=sagitta + 1e-9)
    # side points: normal radial; cap points: normal +-z
    side = np.array([[0.035, 0.0, 0.06], [0.0, -0.025, 0.03]])
    caps = np.array([[0.01, 0.0, 0.125], [0.0, 0.01, -0.002]])
    _, n_s, d_s = closest_point_and_normal(obj, np.vstack([side, caps]))
    np.testing.assert_allclose(n_s, [[1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(d_s, [0.005, -0.005, 0.005, 0.002], atol=1e-12)


@pytest.mark.parametrize("spec", ["ellipsoid:0.03,0.04,0.06", "hull:4", "ycb:005_tomato_soup_can"])
def test_convex_pieces_against_trimesh(spec):
    rng = np.random.default_rng(3)
    obj = load_object(spec)
    hull = obj.collision_meshes[0]
    p = _points_around(obj, rng, n=300)
    closest, n, d = closest_point_and_normal(obj, p)
    sign = np.where(hull.contains(p), -1.0, 1.0)
    # exact inside (face planes); outside within trimesh's r-tree search error (micrometres)
    np.testing.assert_allclose(d, sign * _brute_force_distance(hull, p), atol=1e-5)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(p - closest, axis=1), np.abs(d), atol=1e-9)


@pytest.mark.parametrize("spec", ["box:0.06,0.10,0.18", "cylinder:0.03,0.12", "sphere:0.04",
                                  "ellipsoid:0.03,0.04,0.06"])
def test_normal_is_gradient_of_signed_distance(spec):
    """n = grad d, checked by central finite differences at points 2-10 mm off the surface."""
    rng = np.random.default_rng(4)
    obj = load_object(spec)
    p = _points_around(obj, rng, n=2000, pad=0.01)
    _, n, d = closest_point_and_normal(obj, p)
    p = p[(np.abs(d) > 0.002) & (np.abs(d) < 0.01)][:80]
    _, n, _ = closest_point_and_normal(obj, p)
    h = 1e-6
    grad = np.stack([(signed_distance(obj, p + h * e) - signed_distance(obj, p - h * e)) / (2 * h)
                     for e in np.eye(3)], axis=1)
    # exact except where the nearest feature switches within +-h (measure zero)
    ok = np.linalg.norm(grad - n, axis=1) < 1e-4
    assert ok.mean() > 0.95


def test_mesh_surface_query_on_concave_mug():
    """surface='mesh' sees the mug's cavity; the collision hull does not (d_hull <= d_mesh)."""
    obj = load_object("ycb:025_mug")
    rng = np.random.default_rng(5)
    p = _points_around(obj, rng, n=200, pad=0.02)
    d_hull = signed_distance(obj, p)
    d_mesh = signed_distance(obj, p, surface="mesh")
    outside_hull = d_hull > 1e-4
    assert np.all(d_mesh[outside_hull] >= d_hull[outside_hull] - 1e-9)
    with pytest.raises(ValueError):
        signed_distance(obj, p, surface="voxels")


@pytest.mark.parametrize("bad", [np.zeros((3, 2)), np.array([[0.0, np.nan, 0.0]]),
                                 np.zeros((2, 3, 1)), "abc"])
def test_bad_points_raise(bad):
    obj = load_object("sphere:0.04")
    with pytest.raises(ValueError):
        signed_distance(obj, bad)
