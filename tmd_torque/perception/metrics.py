"""Shape error measures for the completion (bench/bench_voxelizer.py, tests).

Chamfer distance between two surfaces A and B, from n area-uniform samples of each
(deterministic: the injected generator ``rng``):

    CD(A, B) = 1/2 [ mean_{a in A} min_{b in B} |a - b| + mean_{b in B} min_{a in A} |a - b| ]

IoU of the occupied volumes on a common lattice (voxel centres; the inside test of
``sdf_grid.inside_mask``, i.e. three-axis ray parity):

    IoU = |occ(A) & occ(B)| / |occ(A) | occ(B)|.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from tmd_torque.perception.sdf_grid import inside_mask


def chamfer_distance_m(mesh_a: trimesh.Trimesh, mesh_b: trimesh.Trimesh, rng: np.random.Generator,
                       n_samples: int = 20000) -> float:
    """Symmetric mean Chamfer distance (m) between two meshes' surfaces (module docstring)."""
    if n_samples < 1:
        raise ValueError("n_samples must be >= 1")
    seed_a, seed_b = (int(v) for v in rng.integers(0, 2**31 - 1, size=2))
    pa, _ = trimesh.sample.sample_surface(mesh_a, n_samples, seed=seed_a)
    pb, _ = trimesh.sample.sample_surface(mesh_b, n_samples, seed=seed_b)
    da, _ = cKDTree(pb).query(pa, k=1)
    db, _ = cKDTree(pa).query(pb, k=1)
    return float(0.5 * (da.mean() + db.mean()))


def occupancy_iou(mesh_a, mesh_b, resolution_m: float = 0.002, margin_m: float = 0.01) -> float:
    """IoU of the volumes enclosed by two meshes on a lattice covering both (module docstring)."""
    lo = np.minimum(mesh_a.bounds[0], mesh_b.bounds[0]) - margin_m
    hi = np.maximum(mesh_a.bounds[1], mesh_b.bounds[1]) + margin_m
    shape = tuple(int(n) for n in np.ceil((hi - lo) / resolution_m).astype(int) + 1)
    occ_a = inside_mask(mesh_a, lo, resolution_m, shape)
    occ_b = inside_mask(mesh_b, lo, resolution_m, shape)
    union = np.count_nonzero(occ_a | occ_b)
    if union == 0:
        raise ValueError("neither mesh encloses a lattice point")
    return float(np.count_nonzero(occ_a & occ_b) / union)
