"""The fast SDF path (``ObjectSdf``: one object-frame SDF, resampled per pose) against the exact
reference ``sdf_for_object`` and against the analytic distance of a sphere."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from tmd_torque.objects import load_object
from tmd_torque.perception.sdf_grid import DEFAULT_GRID, GridSpec, ObjectSdf, sdf_for_object

#: stated tolerance of the fast grid vs the reference (docs/DATASET.md): under one 5 mm voxel
#: anywhere, a small fraction of a voxel on average over the truncation band, signs almost equal
MAX_DIFF_M = 4.0e-3
MEAN_BAND_DIFF_M = 0.4e-3
SIGN_MISMATCH_SHARE = 2e-3


def _poses(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(rng.normal(size=4)).as_matrix()
        T[:3, 3] = np.asarray(DEFAULT_GRID.centre_hand_m) + rng.uniform(-0.04, 0.04, 3)
        yield T


@pytest.mark.parametrize("spec", ["box:0.06,0.04,0.1", "superquadric:0.04,0.05,0.06,0.5,0.7",
                                  "ycb:025_mug"])
def test_fast_grid_matches_the_reference_within_the_tolerance(spec):
    mesh = load_object(spec).mesh
    fast = ObjectSdf(mesh)
    for T in _poses(2, seed=len(spec)):
        ref = sdf_for_object(mesh, T)
        got = fast.grid(T)
        assert got.shape == DEFAULT_GRID.shape and got.dtype == np.float32
        e = np.abs(got.astype(float) - ref)
        band = (np.abs(ref) < DEFAULT_GRID.truncation_m) | (np.abs(got) < DEFAULT_GRID.truncation_m)
        assert band.sum() > 1000  # the object is in the grid
        assert e.max() <= MAX_DIFF_M, spec
        assert e[band].mean() <= MEAN_BAND_DIFF_M, spec
        assert np.mean(np.sign(got) != np.sign(ref)) <= SIGN_MISMATCH_SHARE, spec
        assert np.all(np.abs(got) <= DEFAULT_GRID.truncation_m)


def test_fast_grid_of_a_sphere_equals_the_analytic_distance():
    r = 0.04
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    fast = ObjectSdf(sphere)
    spec = DEFAULT_GRID
    T = next(_poses(1, seed=3))
    centres = spec.voxel_centres_m()
    d = np.linalg.norm(centres - T[:3, 3], axis=-1) - r
    d = np.clip(d, -spec.truncation_m, spec.truncation_m)
    got = fast.grid(T)
    band = np.abs(d) < spec.truncation_m - 1e-3
    # the icosphere's facets lie within ~0.05 mm inside the sphere; the lattice nodes carry the
    # band error of sdf_from_mesh at 3.33 mm (finer than the reference, whose own max error on this
    # sphere is ~2.3 mm, mean ~0.3 mm) and trilinear interpolation adds O(h^2 / r)
    e = np.abs(got - d)[band]
    assert e.max() < 1.0e-3 and e.mean() < 0.2e-3


def test_far_object_gives_the_truncation_everywhere_and_bad_input_is_refused():
    mesh = load_object("box:0.06,0.04,0.1").mesh
    fast = ObjectSdf(mesh)
    T = np.eye(4)
    T[:3, 3] = [1.0, 0.0, 0.0]  # far outside the hand grid
    assert np.all(fast.grid(T) == np.float32(DEFAULT_GRID.truncation_m))
    assert np.array_equal(fast.grid(T), sdf_for_object(mesh, T))
    with pytest.raises(ValueError, match="truncation"):
        fast.grid(np.eye(4), GridSpec(truncation_m=0.05))
    with pytest.raises(ValueError, match="orthonormal"):
        fast.grid(np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="resolution_m"):
        ObjectSdf(mesh, resolution_m=0.0)
