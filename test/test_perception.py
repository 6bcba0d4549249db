"""SDF grid, depth view and shape completion (paper Sec. IV-A), against closed forms and trimesh."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tmd_torque.perception import (
    DEFAULT_GRID,
    CompletionConfig,
    GridSpec,
    complete_shape,
    inside_mask,
    pose_matrix,
    render_point_cloud,
    sdf_for_object,
    sdf_from_mesh,
    sdf_from_points,
)
from tmd_torque.perception.metrics import chamfer_distance_m, occupancy_iou
from tmd_torque.perception.sdf_grid import point_triangle_distance

SPEC = DEFAULT_GRID
TRUNC = SPEC.truncation_m


def box_sdf(p, centre, half, R=np.eye(3)):  # noqa: N803
    """Closed-form signed distance of a box (centre, half extents, rotation R)."""
    q = np.abs((p - centre) @ R) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def test_grid_placement_and_order():
    o = SPEC.origin_m
    np.testing.assert_allclose(o + SPEC.resolution_m * 47 / 2, SPEC.centre_hand_m)
    c = SPEC.voxel_centres_m()
    assert c.shape == (48, 48, 48, 3)
    np.testing.assert_allclose(c[3, 17, 29], o + SPEC.resolution_m * np.array([3, 17, 29]))
    lo, hi = SPEC.bounds_m()
    np.testing.assert_allclose(hi - lo, 0.24)
    assert lo[2] < 0.153 < hi[2]  # the palm's inner face is inside the grid


def test_box_matches_closed_form_axis_aligned_and_rotated():
    centre, ext = np.array([0.0123, 0.0045, 0.24]), np.array([0.06, 0.10, 0.14])
    for R in (np.eye(3), Rotation.from_rotvec([0.2, 0.3, 0.4]).as_matrix()):
        box = trimesh.creation.box(extents=ext)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, centre
        box.apply_transform(T)
        s = sdf_from_mesh(box, SPEC)
        assert s.shape == SPEC.shape and s.dtype == np.float32
        p = SPEC.voxel_centres_m().reshape(-1, 3)
        d = np.clip(box_sdf(p, centre, ext / 2, R), -TRUNC, TRUNC).reshape(SPEC.shape)
        err = np.abs(s - d)
        assert err.max() < 0.5 * SPEC.resolution_m  # documented propagation bound: 2 r_shell
        assert np.mean(err < 1e-5) > 0.99  # exact nearly everywhere
        clear = np.abs(d) > 1e-4
        assert np.array_equal(s[clear] < 0, d[clear] < 0)


def test_sphere_matches_closed_form():
    c0, r = np.array([0.02, -0.01, 0.25]), 0.05
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=r)
    sphere.apply_translation(c0)
    s = sdf_from_mesh(sphere, SPEC)
    p = SPEC.voxel_centres_m().reshape(-1, 3)
    d = np.clip(np.linalg.norm(p - c0, axis=1) - r, -TRUNC, TRUNC).reshape(SPEC.shape)
    err = np.abs(s - d)
    assert err.max() < 0.5 * SPEC.resolution_m  # documented propagation bound
    assert np.mean(err < 2e-4) > 0.9  # within the faceting (< 0.1 mm) almost everywhere
    assert err.mean() < 1e-4
    assert np.array_equal(s[np.abs(d) > 1e-3] < 0, d[np.abs(d) > 1e-3] < 0)


def test_specific_voxel_of_an_asymmetric_object():
    """A small box off-centre in +x, -y: voxel (ix, iy, iz) is at origin + res (ix, iy, iz)."""
    centre, half = np.array([0.06, -0.05, 0.2]), np.array([0.01, 0.02, 0.03])
    box = trimesh.creation.box(extents=2 * half)
    box.apply_translation(centre)
    s = sdf_from_mesh(box, SPEC)
    ijk = np.rint((centre - SPEC.origin_m) / SPEC.resolution_m).astype(int)
    p = SPEC.origin_m + SPEC.resolution_m * ijk
    assert s[tuple(ijk)] < 0  # inside
    assert s[tuple(ijk)] == pytest.approx(box_sdf(p[None], centre, half)[0], abs=1e-6)
    mirrored = tuple(np.array(SPEC.shape) - 1 - ijk)  # the point mirrored through the centre
    assert s[mirrored] == pytest.approx(TRUNC)
    # the grid lies in C order over (x, y, z): the flat index of ijk holds the same value
    flat = s.reshape(-1)
    nx, ny, nz = SPEC.shape
    assert flat[(ijk[0] * ny + ijk[1]) * nz + ijk[2]] == s[tuple(ijk)]


def test_sdf_for_object_equals_transformed_mesh():
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    T = pose_matrix([0.01, 0.02, 0.23], Rotation.from_rotvec([0.5, 0.0, 0.2]).as_quat())
    a = sdf_for_object(cyl, T, SPEC)
    moved = cyl.copy()
    moved.apply_transform(T)
    np.testing.assert_array_equal(a, sdf_from_mesh(moved, SPEC))


def test_open_mesh_sign_is_repaired_by_the_vote():
    ext = np.array([0.08, 0.08, 0.08])
    box = trimesh.creation.box(extents=ext).subdivide().subdivide()
    box.apply_translation([0.0, 0.0, 0.25])
    mask = np.ones(len(box.faces), bool)
    top = np.nonzero(box.triangles_center[:, 2] > 0.25 + 0.039)[0]
    mask[top[:3]] = False  # punch a hole into the top face
    holed = trimesh.Trimesh(box.vertices, box.faces[mask], process=False)
    assert not holed.is_watertight
    occ = inside_mask(holed, SPEC.origin_m, SPEC.resolution_m, SPEC.shape)
    truth = box_sdf(SPEC.voxel_centres_m().reshape(-1, 3), [0, 0, 0.25], ext / 2) < 0
    assert np.mean(occ.reshape(-1) == truth) > 0.999


def test_point_triangle_distance_against_brute_force():
    rng = np.random.default_rng(0)
    a, b, c = rng.normal(size=(3, 200, 3))
    p = rng.normal(size=(200, 3)) * 2
    d = point_triangle_distance(p, a, b, c)
    uv = rng.random((4000, 2))
    uv = np.where(uv.sum(1, keepdims=True) > 1, 1 - uv, uv)  # uniform on the triangle
    for i in range(0, 200, 20):
        q = a[i] + uv[:, :1] * (b[i] - a[i]) + uv[:, 1:] * (c[i] - a[i])
        brute = np.linalg.norm(q - p[i], axis=1).min()
        assert d[i] <= brute + 1e-12 and brute - d[i] < 0.02 * (1 + d[i])


def test_sdf_from_points_with_normals_and_occupancy():
    c0, r = np.array([0.0, 0.0, 0.25]), 0.05
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    pts = sphere.vertices + c0
    p = SPEC.voxel_centres_m().reshape(-1, 3)
    d = np.clip(np.linalg.norm(p - c0, axis=1) - r, -TRUNC, TRUNC).reshape(SPEC.shape)
    s = sdf_from_points(pts, SPEC, normals_hand=sphere.vertex_normals)
    spacing = sphere.edges_unique_length.max()
    assert np.abs(s - d).max() < spacing
    s2 = sdf_from_points(pts, SPEC, occupancy=d < 0)
    np.testing.assert_array_equal(s2 < 0, d < 0)
    with pytest.raises(ValueError):
        sdf_from_points(pts, SPEC)


def test_bad_inputs_raise():
    with pytest.raises(ValueError):
        GridSpec(resolution_m=0.0)
    with pytest.raises(ValueError):
        GridSpec(shape=(48, 48))
    bad = np.zeros((2, 3, 3))
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError):
        sdf_from_mesh(bad, SPEC)
    with pytest.raises(ValueError):
        pose_matrix([0, 0, 0], [0, 0, 0, 2.0])
    with pytest.raises(ValueError):
        sdf_from_points(np.full((4, 3), np.nan), SPEC, normals_hand=np.ones((4, 3)))
    with pytest.raises(ValueError):
        complete_shape(np.zeros((3, 3)) + [0, 0, 0.1], [1.0, 0, 0.5])  # too few points


def test_depth_view_matches_trimesh_ray_casting():
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    mesh.apply_translation([0.0, 0.0, 0.05])
    cam, look = np.array([0.4, -0.1, 0.3]), np.array([0.0, 0.0, 0.05])
    view = render_point_cloud(mesh, cam, look, 40, 30, 30.0, table_z_m=0.0,
                              table_half_size_m=0.2)
    rows, cols = np.divmod(np.arange(40 * 30), 40)
    f = view.focal_px
    d = np.stack([(cols + 0.5 - 20) / f, (rows + 0.5 - 15) / f, np.ones(1200)], 1)
    d = d @ view.R_world_camera.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    loc, ray, _ = mesh.ray.intersects_location(np.tile(cam, (1200, 1)), d, multiple_hits=False)
    hits = dict(zip(ray.tolist(), loc, strict=True))
    pix = view.pixel_rc[:, 0] * 40 + view.pixel_rc[:, 1]
    on_mesh = pix[~view.on_table]
    assert set(on_mesh.tolist()) == set(hits)
    for k, p in zip(on_mesh, view.object_points_world_m, strict=True):
        np.testing.assert_allclose(p, hits[int(k)], atol=1e-9)
    assert np.allclose(view.points_world_m[view.on_table][:, 2], 0.0)


def _cylinder_view(cam):
    cyl = trimesh.creation.cylinder(radius=0.035, height=0.12, sections=64)
    cyl.apply_translation([0.0, 0.0, 0.06])  # stands on the table z = 0
    view = render_point_cloud(cyl, cam, [0.0, 0.0, 0.06], 120, 90, 40.0, table_z_m=0.0)
    return cyl, view


@pytest.mark.parametrize("cam", [[0.45, 0.2, 0.12], [0.4, -0.25, 0.35]])  # low / high view
def test_completion_beats_visible_only_on_a_cylinder(cam):
    cyl, view = _cylinder_view(np.array(cam))
    free = view.points_world_m[view.on_table]
    res = {}
    for method in ("visible_hull", "mirror_hull"):
        r = complete_shape(view.object_points_world_m, cam, free_points_world_m=free,
                           config=CompletionConfig(method=method))
        assert r.mesh_world.is_watertight and r.on_table
        res[method] = (chamfer_distance_m(r.mesh_world, cyl, np.random.default_rng(1), 5000),
                       occupancy_iou(r.mesh_world, cyl, 0.003))
    assert res["mirror_hull"][0] < res["visible_hull"][0]
    assert res["mirror_hull"][1] >= res["visible_hull"][1] - 0.01


def test_completion_noise_uses_injected_generator():
    cyl = trimesh.creation.cylinder(radius=0.035, height=0.12, sections=64)
    cyl.apply_translation([0.0, 0.0, 0.06])
    a = render_point_cloud(cyl, [0.4, 0, 0.3], [0, 0, 0.06], 40, 30, 40.0, depth_noise_m=0.001,
                           rng=np.random.default_rng(5))
    b = render_point_cloud(cyl, [0.4, 0, 0.3], [0, 0, 0.06], 40, 30, 40.0, depth_noise_m=0.001,
                           rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a.points_world_m, b.points_world_m)
    with pytest.raises(ValueError):
        render_point_cloud(cyl, [0.4, 0, 0.3], [0, 0, 0.06], 40, 30, 40.0, depth_noise_m=0.001)
