"""The spec option ``rest=1`` (``objects.loader``, eq. R1): the mesh turned onto its most
stable resting pose, the hull face nearest to the centre of mass."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tmd_torque.objects import load_object
from tmd_torque.objects.loader import parse_spec, stable_rest_rotation

SMALL = "small:0.0205,0.0156,0.0199,1.2403,0.1034,126355408;density=837.1"  # hh-64


def _com_height_min_over_rotations(mesh: trimesh.Trimesh, com, n: int = 4000) -> float:
    """Independent: the lowest height of the centre of mass above the lowest vertex over many
    random orientations (brute force; a lower bound is reached at the stable face)."""
    R = Rotation.random(n, random_state=7).as_matrix()
    v = np.asarray(mesh.convex_hull.vertices)
    z_v = np.einsum("nij,kj->nki", R, v)[:, :, 2]
    z_c = (R @ np.asarray(com))[:, 2]
    return float(np.min(z_c - z_v.min(axis=1)))


def test_a_tilted_box_is_laid_on_its_largest_face(tmp_path):
    box = trimesh.creation.box(extents=[0.03, 0.08, 0.12])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [20, 35, 10], degrees=True).as_matrix()
    box.apply_transform(T)
    path = tmp_path / "box.stl"
    box.export(path)
    obj = load_object(f"{path};rest=1")
    # lying flat on the 8 x 12 cm face (the shortest rotation keeps some yaw): 3 cm high, the
    # bottom face's area 8 x 12 cm^2
    from scipy.spatial import ConvexHull

    np.testing.assert_allclose(obj.extents_m[2], 0.03, atol=1e-6)
    v = np.asarray(obj.mesh.vertices)
    np.testing.assert_allclose(ConvexHull(v[v[:, 2] < 1e-6, :2]).volume, 0.08 * 0.12, rtol=1e-6)
    np.testing.assert_allclose(obj.com_object_m[2], 0.015, atol=1e-6)
    # without the option the tilted pose stays
    assert load_object(str(path)).extents_m[2] > 0.1


def test_the_rest_face_has_the_lowest_centre_of_mass():
    obj0 = load_object(SMALL)
    obj = load_object(SMALL + ";rest=1")
    assert obj.spec.endswith(";rest=1") and obj.mass_kg == pytest.approx(obj0.mass_kg, rel=1e-9)
    # R1's pose is at least as low as every sampled orientation (within the sampling's step)
    h_brute = _com_height_min_over_rotations(obj0.mesh, obj0.com_object_m)
    assert obj.com_object_m[2] <= h_brute + 1e-9
    assert obj.com_object_m[2] >= h_brute - 1e-3
    # the foot of the centre of mass lies inside the support: within the hull of the bottom
    v = np.asarray(obj.mesh.convex_hull.vertices)
    bottom = v[v[:, 2] < 1e-6, :2]
    assert len(bottom) >= 3
    from scipy.spatial import Delaunay

    assert Delaunay(bottom).find_simplex(obj.com_object_m[:2]) >= 0
    # the given orientation of this blob is not that pose
    assert obj0.com_object_m[2] > obj.com_object_m[2] + 1e-3


def test_rest_rotation_is_identity_on_a_resting_mesh_and_primitives_keep_their_pose():
    box = trimesh.creation.box(extents=[0.05, 0.06, 0.02])
    np.testing.assert_allclose(stable_rest_rotation(box, [0.0, 0.0, 0.0]), np.eye(3), atol=1e-12)
    a, b = load_object("box:0.05,0.06,0.12"), load_object("box:0.05,0.06,0.12;rest=1")
    np.testing.assert_array_equal(a.extents_m, b.extents_m)


@pytest.mark.parametrize("bad", ["box:0.05,0.06,0.12;rest=2", "box:0.05,0.06,0.12;rest=nan",
                                 "box:0.05,0.06,0.12;rest=-1", "box:0.05,0.06,0.12;rest=1;rest=1"])
def test_bad_rest_option_is_a_one_line_error(bad):
    with pytest.raises(ValueError) as exc:
        parse_spec(bad)
    assert "\n" not in str(exc.value)


def test_rest_rotation_rejects_a_centre_outside_or_nan():
    box = trimesh.creation.box(extents=[0.05, 0.06, 0.02])
    with pytest.raises(ValueError, match="inside"):
        stable_rest_rotation(box, [0.2, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        stable_rest_rotation(box, [np.nan, 0.0, 0.0])


def test_the_blob_stays_put_when_settled():
    from tmd_torque.grasps import sampler as sm
    from tmd_torque.grasps.format import Grasp
    from tmd_torque.sim.protocol import GraspSimulation

    obj = load_object(SMALL + ";rest=1")
    R = sm.hand_rotation([0.0, 0.0, -1.0], 0.0)
    g = Grasp(object_spec=obj.spec, p_object_hand_m=np.array([0.6, 0.6, 0.5]),
              quat_xyzw_object_hand=Rotation.from_matrix(R).as_quat(), q_rad=np.zeros(12),
              approach_dir_object=np.array([0.0, 0.0, -1.0]), group=0, score=0.0,
              score_kind="test", meta={})
    closed = GraspSimulation(g, obj, seed=0).close()
    # (without rest=1 this blob tips over by ~90 deg on the table)
    assert closed.object_settle_tilt_deg < 5.0
    assert closed.object_settle_drift_m < 3e-3


def test_a_pose_that_rests_is_kept(tmp_path):
    from tmd_torque.objects.loader import rests_as_given

    # a standing box rests as given (its centre of mass over its base): kept standing
    tall = trimesh.creation.box(extents=[0.04, 0.05, 0.15])
    tall.apply_translation([0.0, 0.0, 0.075])
    assert rests_as_given(tall, [0.0, 0.0, 0.075])
    assert not rests_as_given(tall, [0.0, 0.0245, 0.075])  # foot within 1 mm of the edge
    path = tmp_path / "tall.stl"
    tall.export(path)
    np.testing.assert_allclose(load_object(f"{path};rest=1").extents_m, [0.04, 0.05, 0.15],
                               atol=1e-9)
    # a sphere-like blob touches at a point: not a resting pose as given
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.02)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [11, 23, 5], degrees=True).as_matrix()
    ball.apply_transform(T)
    assert not rests_as_given(ball, [0.0, 0.0, 0.0])
