"""The object observation o of Eq. (7): a 48^3 signed distance grid in the hand frame (Sec. IV-A).

Grid (``GridSpec``)
-------------------
Voxel (ix, iy, iz) has its centre at

    p_hand(ix, iy, iz) = origin_m + resolution_m * (ix, iy, iz),
    origin_m = centre_hand_m - resolution_m * (shape - 1) / 2,

and the arrays are C order over (x, y, z), z fastest: exactly ``tmd_torque_msgs/SdfGrid``.
Values: signed distance to the object surface (m), positive outside, negative inside, clipped to
[-truncation_m, truncation_m].

Default placement (``DEFAULT_GRID``), from the hand geometry (``tmd_torque.hand.description``):
48^3 voxels (paper Sec. IV-A) of 5 mm, a 0.24 m cube. The fingers stand on the palm's inner face
(z = 0.153 m) and close over it: over 2000 random joint configurations inside the joint ranges the
fingertip centres above that face span x -0.14..0.18 m, y -0.16..0.09 m, z 0.153..0.294 m, and
fingers 1-3 (x < 0) oppose the thumb (x = +0.052 m). The grasp centre of the grasp sampler is
(0.009, 0.006, 0.153) m. The cube is centred at (0.010, 0.000, 0.263) m: x -0.11..0.13, y
-0.12..0.12, z 0.143..0.383 m. It starts 10 mm below the palm face (so the palm-side boundary of a
grasped object is inside the grid, not on its edge) and reaches 0.23 m above it: an object of the
20 cm class that the hand spans (thumb to fingers ~0.2 m; the hand's grasp sampler aims at objects
up to ~0.2 m) resting against the palm fits, with the closing fingers (z <= 0.294 m) well inside.
Truncation 30 mm = 6 voxels: a finger link (radius 11-14 mm) a few millimetres from the surface
sees an unclipped gradient over the whole link, and the distance field is computed only in a
30 mm band, which keeps ``sdf_from_mesh`` fast.

Distance (``sdf_from_mesh``, details in ``_unsigned_band``)
------------------------------------------------------------
|d(p)| = min over triangles T of dist(p, T) (exact point-triangle distance, Ericson, Real-Time
Collision Detection, Sec. 5.1.5), computed in three vectorised steps:
1. shell: the voxels within r_shell = res sqrt(3)/2 of the surface (every surface point lies in
   the cube of one of them) get the exact distance, against the triangles of their k nearest
   surface samples (sub-triangle centroids, spacing <= h = one voxel; KD tree);
2. propagation: every other voxel within the band takes the triangle of its nearest shell voxel
   (scipy's Euclidean distance transform with feature indices) and its exact distance to it;
3. repair: where the feature transform jumps (a face neighbour's nearest shell voxel is more than
   sqrt 3 voxels away: near a medial surface), the neighbour's triangle is tried too.
Each value is the distance to a true surface point (never an underestimate) and exact where the
voxel and its shell voxel share the closest triangle. Measured (tests): exact to 1e-5 m in > 99%
of the voxels of boxes and spheres, max error 1.9 mm (a rotated box) and 3 mm (6 of 110 592
voxels inside an axis-aligned box), i.e. under one voxel; the theoretical bound is 2 r_shell.
Voxels beyond truncation + r_shell from every shell voxel get |d| = truncation. Cost on one core:
60-180 ms per 48^3 grid for YCB meshes (16k faces; bench/bench_voxelizer.py), about 2000x faster
than trimesh's ``nearest.signed_distance`` on the same grid (it takes minutes).

Sign (``inside_mask``): ray parity along the grid lines, voted over the three axes
(Nooruddin & Turk 2003). For each axis a, each grid line parallel to a through the voxel centres
is intersected with every triangle (2-D point-in-triangle test in the plane orthogonal to a, the
crossing coordinate by barycentric interpolation), and a voxel is inside along a when the number
of crossings below it is odd. Lines are shifted by ~1e-6 voxel (a symbolic perturbation) so that
no line passes exactly through an edge or vertex, where a shared edge would count twice. For a
closed (watertight or closed non-manifold) surface the three parities agree and the sign is
exact; for an open mesh (holes in a scan) a hole corrupts only the lines through it, and the
2-of-3 vote repairs voxels where only one axis is wrong. Cost: O(lines crossing each triangle),
no per-voxel ray casts.

Fast path (``ObjectSdf``): the object's SDF computed once in its own frame on a finer
lattice (by ``sdf_from_mesh``), each pose's grid resampled from it by trilinear interpolation;
within a stated tolerance of the exact path, which stays the reference (class docstring).

Observed grid (``sdf_for_observed``): the completed single view (``completion``) is a convex
hull, whose SDF ``sdf_from_convex_mesh`` computes exactly (``kernels.convex_sdf_grid``: the
largest face-plane distance inside and in the face regions, the nearest feature elsewhere, by a
walk over the features' normal cones with a descent over the triangles where it gives up);
``OBSERVED_SDF_METHOD`` picks it or the general mesh path above (``"reference"``), one default
for every caller.

``sdf_from_points``: unsigned distance to the nearest point of an already completed, dense surface
point set (error <= half the point spacing) with the sign from its outward normals (inverse
distance weighted vote of sign((p - x_i) . n_i) over the k nearest points) or from a given
occupancy grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

#: allowed | |q| - 1 | of a pose quaternion
QUAT_NORM_TOL = 1e-3


@dataclass(frozen=True)
class GridSpec:
    """Placement of the SDF grid in the hand frame (see the module docstring for the defaults).

    Attributes:
        shape: voxels along x, y, z.
        resolution_m: voxel edge (m).
        centre_hand_m: centre of the grid (midpoint of the voxel centres) in the hand frame (m).
        truncation_m: distances are clipped to +-truncation_m (m).
    """

    shape: tuple[int, int, int] = (48, 48, 48)
    resolution_m: float = 0.005
    centre_hand_m: tuple[float, float, float] = (0.010, 0.000, 0.263)
    truncation_m: float = 0.030

    def __post_init__(self) -> None:
        shape = tuple(int(n) for n in self.shape)
        if len(shape) != 3 or any(n < 1 or n > 512 for n in shape):
            raise ValueError(f"GridSpec.shape must be 3 sizes in 1..512, got {self.shape}")
        object.__setattr__(self, "shape", shape)
        c = tuple(float(v) for v in self.centre_hand_m)
        if len(c) != 3 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"GridSpec.centre_hand_m must be 3 finite numbers, got {c}")
        object.__setattr__(self, "centre_hand_m", c)
        for name in ("resolution_m", "truncation_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"GridSpec.{name} must be finite and > 0, got {v}")
            object.__setattr__(self, name, v)

    @property
    def origin_m(self) -> np.ndarray:
        """Centre of voxel (0, 0, 0) in the hand frame (m), (3,)."""
        return np.asarray(self.centre_hand_m) - self.resolution_m * 0.5 * (
            np.asarray(self.shape, dtype=float) - 1.0)

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    def axis_m(self, axis: int) -> np.ndarray:
        """Voxel-centre coordinates (m, hand frame) along one axis (0 = x, 1 = y, 2 = z)."""
        return self.origin_m[axis] + self.resolution_m * np.arange(self.shape[axis])

    def voxel_centres_m(self) -> np.ndarray:
        """(nx, ny, nz, 3) voxel centres in the hand frame (m), C order (z fastest)."""
        x, y, z = (self.axis_m(a) for a in range(3))
        return np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1)

    def bounds_m(self) -> np.ndarray:
        """(2, 3) corners of the cube the voxels tile (voxel centres +- res/2), hand frame (m)."""
        half = 0.5 * self.resolution_m
        o = self.origin_m
        return np.stack([o - half, o + self.resolution_m * (np.asarray(self.shape) - 1) + half])

    def corners_m(self) -> np.ndarray:
        """(8, 3) corners of the grid cube in the hand frame (m)."""
        lo, hi = self.bounds_m()
        return np.array([[(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                         for i in (0, 1) for j in (0, 1) for k in (0, 1)])


#: the 48^3, 5 mm grid of paper Sec. IV-A placed over the grasp space (module docstring)
DEFAULT_GRID = GridSpec()


# -- poses --------------------------------------------------------------------------------------
def pose_matrix(position_m, quat_xyzw) -> np.ndarray:
    """4x4 homogeneous transform from a position (m) and a unit quaternion (x, y, z, w).

    Raises ValueError for non-finite values or | |q| - 1 | > QUAT_NORM_TOL (the quaternion is then
    not a rotation; a slightly off one is renormalised).
    """
    p = np.asarray(position_m, dtype=float)
    q = np.asarray(quat_xyzw, dtype=float)
    if p.shape != (3,) or q.shape != (4,):
        raise ValueError(f"pose needs a (3,) position and a (4,) quaternion, got {p.shape}, "
                         f"{q.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise ValueError("pose contains NaN or inf")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"quaternion norm {n:.6g} is not 1 (tolerance {QUAT_NORM_TOL})")
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q / n).as_matrix()
    T[:3, 3] = p
    return T


def _check_transform(T) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("transform must be a finite 4x4 matrix")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
        raise ValueError("transform rotation is not orthonormal with det +1")
    return T


def transform_points(T_to_from, points_from_m) -> np.ndarray:
    """p_to = R p_from + t for (N, 3) points with the 4x4 transform T_to_from."""
    T = _check_transform(T_to_from)
    p = _check_points(points_from_m, "points")
    return p @ T[:3, :3].T + T[:3, 3]


def _check_points(points, what: str, allow_empty: bool = False) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{what} must have shape (N, 3), got {np.shape(points)}")
    if not allow_empty and p.shape[0] == 0:
        raise ValueError(f"{what} is empty")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"{what} contain NaN or inf")
    return p


def _triangles(mesh) -> np.ndarray:
    """(F, 3, 3) float64 triangles of a trimesh (or an (F, 3, 3) array), validated."""
    tris = np.asarray(mesh.triangles if hasattr(mesh, "triangles") else mesh, dtype=float)
    if tris.ndim != 3 or tris.shape[1:] != (3, 3) or tris.shape[0] == 0:
        raise ValueError(f"mesh must have triangles of shape (F, 3, 3), F > 0; got {tris.shape}")
    if not np.all(np.isfinite(tris)):
        raise ValueError("mesh vertices contain NaN or inf")
    return tris


# -- sign: ray parity along the grid lines, voted over three axes ------------------------------
#: line offsets (fractions of a voxel) of the symbolic perturbation, per axis of the lattice
_PERTURB = np.array([1.23e-6, 2.71e-6, 3.17e-6])


def _parity_along_axis(tris_idx: np.ndarray, axis: int, shape: tuple[int, int, int]) -> np.ndarray:
    """Crossing parity along lattice lines parallel to ``axis``; triangles in index units.

    Returns (nx, ny, nz) uint8, 1 where an odd number of crossings lies below the voxel.
    """
    u, v = [a for a in range(3) if a != axis]
    nu, nv, na = shape[u], shape[v], shape[axis]
    pu = tris_idx[:, :, u]
    pv = tris_idx[:, :, v]
    iu0 = np.maximum(np.ceil(pu.min(axis=1)), 0).astype(np.int64)
    iu1 = np.minimum(np.floor(pu.max(axis=1)), nu - 1).astype(np.int64)
    iv0 = np.maximum(np.ceil(pv.min(axis=1)), 0).astype(np.int64)
    iv1 = np.minimum(np.floor(pv.max(axis=1)), nv - 1).astype(np.int64)
    cu = np.maximum(iu1 - iu0 + 1, 0)
    cv = np.maximum(iv1 - iv0 + 1, 0)
    cnt = cu * cv
    hist = np.zeros((nu, nv, na + 1), dtype=np.int64)
    keep = np.nonzero(cnt > 0)[0]
    if keep.size:
        c = cnt[keep]
        tri = np.repeat(keep, c)
        start = np.repeat(np.cumsum(c) - c, c)
        off = np.arange(tri.size) - start
        lu = iu0[tri] + off // cv[tri]
        lv = iv0[tri] + off % cv[tri]
        # 2-D edge functions of the lattice point (lu, lv) against the projected triangle
        au, av = pu[tri, 0] - lu, pv[tri, 0] - lv
        bu, bv = pu[tri, 1] - lu, pv[tri, 1] - lv
        cu_, cv_ = pu[tri, 2] - lu, pv[tri, 2] - lv
        wa = bu * cv_ - bv * cu_
        wb = cu_ * av - cv_ * au
        wc = au * bv - av * bu
        inside = ((wa > 0) & (wb > 0) & (wc > 0)) | ((wa < 0) & (wb < 0) & (wc < 0))
        if np.any(inside):
            tri, lu, lv = tri[inside], lu[inside], lv[inside]
            wa, wb, wc = wa[inside], wb[inside], wc[inside]
            pa = tris_idx[tri, :, axis]
            w_cross = (wa * pa[:, 0] + wb * pa[:, 1] + wc * pa[:, 2]) / (wa + wb + wc)
            # the crossing lies below voxel k of the line iff w_cross < k
            k0 = np.clip(np.floor(w_cross).astype(np.int64) + 1, 0, na)
            np.add.at(hist, (lu, lv, k0), 1)
    parity = (np.cumsum(hist, axis=2)[:, :, :na] & 1).astype(np.uint8)
    # back to (x, y, z) order
    order = np.argsort([u, v, axis])
    return np.transpose(parity, order)


def inside_mask(mesh, origin_m, resolution_m: float, shape) -> np.ndarray:
    """Inside test of the lattice origin_m + resolution_m * (ix, iy, iz): (nx, ny, nz) bool.

    Ray parity along the lattice lines of each axis, 2-of-3 vote (module docstring); exact for
    closed surfaces, robust to small holes. ``mesh``: trimesh or (F, 3, 3) triangles, in the
    lattice's frame.
    """
    tris = _triangles(mesh)
    origin = np.asarray(origin_m, dtype=float)
    shape = tuple(int(n) for n in shape)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise ValueError("origin_m must be 3 finite numbers")
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError("resolution_m must be finite and > 0")
    tris_idx = (tris - origin) / resolution_m + _PERTURB
    votes = sum(_parity_along_axis(tris_idx, a, shape).astype(np.int8) for a in range(3))
    return votes >= 2


# -- distance: exact point-triangle distance to candidate triangles -----------------------------
def point_triangle_distance(p, a, b, c) -> np.ndarray:
    """|p - closest point of triangle (a, b, c)| for row-wise (M, 3) arrays (Ericson 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_f = vb / denom
        w_f = vc / denom
        q = a + ab * v_f[:, None] + ac * w_f[:, None]  # face region
        # regions in reverse priority (Ericson tests them in the order A, B, AB, C, AC, BC)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        q = np.where(m[:, None], b + (c - b) * w_bc[:, None], q)
        w_ac = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        q = np.where(m[:, None], a + ac * w_ac[:, None], q)
        m = (d6 >= 0) & (d5 <= d6)
        q = np.where(m[:, None], c, q)
        v_ab = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        q = np.where(m[:, None], a + ab * v_ab[:, None], q)
        m = (d3 >= 0) & (d4 <= d3)
        q = np.where(m[:, None], b, q)
        m = (d1 <= 0) & (d2 <= 0)
        q = np.where(m[:, None], a, q)
    dist = np.linalg.norm(p - q, axis=1)
    bad = ~np.isfinite(dist)
    if np.any(bad):  # degenerate (zero-area) triangles: nearest vertex
        dist[bad] = np.min(np.stack([np.linalg.norm(p[bad] - x[bad], axis=1)
                                     for x in (a, b, c)]), axis=0)
    return dist


def surface_samples(tris: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Sub-triangle centroids covering every triangle with spacing <= ``spacing_m``.

    Triangle t with longest edge L is split into m^2 congruent sub-triangles, m = ceil(L / h);
    returns (points (S, 3), triangle index (S,)). Every surface point is within 2h/3 of a sample.
    """
    edges = np.stack([np.linalg.norm(tris[:, 1] - tris[:, 0], axis=1),
                      np.linalg.norm(tris[:, 2] - tris[:, 1], axis=1),
                      np.linalg.norm(tris[:, 0] - tris[:, 2], axis=1)], axis=1)
    m_all = np.clip(np.ceil(edges.max(axis=1) / spacing_m), 1, 256).astype(np.int64)
    pts, ids = [], []
    for m in np.unique(m_all):
        sel = np.nonzero(m_all == m)[0]
        st = []
        for i in range(m):  # barycentric (s, t) of the sub-triangle centroids
            for j in range(m - i):
                st.append(((i + 1 / 3) / m, (j + 1 / 3) / m))
                if i + j <= m - 2:
                    st.append(((i + 2 / 3) / m, (j + 2 / 3) / m))
        st = np.asarray(st)
        a = tris[sel, 0]
        ab = tris[sel, 1] - a
        ac = tris[sel, 2] - a
        p = a[:, None, :] + st[None, :, 0, None] * ab[:, None, :] + st[None, :, 1, None] * \
            ac[:, None, :]
        pts.append(p.reshape(-1, 3))
        ids.append(np.repeat(sel, len(st)))
    return np.concatenate(pts), np.concatenate(ids)


def _dilate_cube(mask: np.ndarray) -> np.ndarray:
    """Binary dilation with the 3x3x3 cube (separable: one +-1 shift per axis), no wrap-around."""
    out = mask.copy()
    for axis in range(3):
        grown = out.copy()
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis], hi[axis] = slice(0, -1), slice(1, None)
        grown[tuple(lo)] |= out[tuple(hi)]
        grown[tuple(hi)] |= out[tuple(lo)]
        out = grown
    return out


def _shell_voxels(tris: np.ndarray, origin: np.ndarray, res: float, shape, spacing_m: float,
                  k: int):
    """Exact distances of the shell: lattice voxels within r_shell = res sqrt(3)/2 of the surface.

    Returns (flat indices of the shell voxels, their distances (m), their nearest triangle)."""
    samples, tri_of = surface_samples(tris, spacing_m)
    shape_a = np.asarray(shape)
    idx = np.rint((samples - origin) / res).astype(np.int64)
    ok = np.all((idx >= -1) & (idx <= shape_a), axis=1)
    mark = np.zeros(tuple(shape_a + 2), dtype=bool)  # one voxel of slack on each side
    mark[tuple((idx[ok] + 1).T)] = True
    mark = _dilate_cube(mark)[1:-1, 1:-1, 1:-1]
    cand = np.flatnonzero(mark)
    if cand.size == 0:
        return cand, np.zeros(0), np.zeros(0, dtype=np.int64)
    r_shell = 0.5 * math.sqrt(3.0) * res
    ijk = np.stack(np.unravel_index(cand, tuple(shape_a)), axis=1)
    centres = origin + res * ijk
    tree = cKDTree(samples)
    kk = int(min(k, len(samples)))
    dd, nn = tree.query(centres, k=kk, distance_upper_bound=r_shell + 2.0 * spacing_m / 3.0)
    dd, nn = dd.reshape(len(cand), kk), nn.reshape(len(cand), kk)
    has = np.isfinite(dd[:, 0])
    cand, centres, dd, nn = cand[has], centres[has], dd[has], nn[has]
    valid = np.isfinite(dd)
    rows, cols = np.nonzero(valid)
    t = tri_of[nn[rows, cols]]
    d = point_triangle_distance(centres[rows], tris[t, 0], tris[t, 1], tris[t, 2])
    dmat = np.full(dd.shape, np.inf)
    tmat = np.zeros(dd.shape, dtype=np.int64)
    dmat[rows, cols] = d
    tmat[rows, cols] = t
    best = np.argmin(dmat, axis=1)
    r = np.arange(len(cand))
    d_best, t_best = dmat[r, best], tmat[r, best]
    shell = d_best <= r_shell
    return cand[shell], d_best[shell], t_best[shell]


def _unsigned_band(tris: np.ndarray, spec: GridSpec, spacing_m: float, k: int,
                   relax: bool = True) -> np.ndarray:
    """min(|d|, truncation) on the grid by exact shell distances + closest-triangle propagation.

    1. Shell: on the grid padded by P = ceil(truncation / res) + 1 voxels (surfaces just outside
       the grid still reach into it), the voxels within r_shell = res sqrt(3)/2 of the surface,
       found from surface samples and measured exactly against the triangles of their k nearest
       samples. Every surface point lies in the cube of a shell voxel.
    2. Propagation: every other voxel p takes the nearest shell voxel s (Euclidean distance
       transform with feature indices, scipy.ndimage) and d(p) = dist(p, T(s)), T(s) the
       triangle closest to s. d(p) is the distance to a true surface point, so it never
       underestimates, and it overestimates by at most |s - c(s)| + |p - s| - |p - s*| <=
       2 r_shell (s* the shell voxel holding p's true closest point); it is exact whenever p and
       s share their closest triangle, the normal case away from the medial axis.
    """
    res = spec.resolution_m
    trunc = spec.truncation_m
    pad = int(math.ceil(trunc / res)) + 1
    shape_p = tuple(n + 2 * pad for n in spec.shape)
    origin_p = spec.origin_m - pad * res
    lo = origin_p - res
    hi = origin_p + res * (np.asarray(shape_p) - 1) + res
    near = np.all((tris.max(axis=1) >= lo) & (tris.min(axis=1) <= hi), axis=1)
    out = np.full(spec.shape, trunc)
    if not np.any(near):
        return out
    tris = tris[near]
    shell_idx, shell_d, shell_t = _shell_voxels(tris, origin_p, res, shape_p, spacing_m, k)
    if shell_idx.size == 0:
        return out
    not_shell = np.ones(shape_p, dtype=bool)
    not_shell.flat[shell_idx] = False
    edt, feat = ndimage.distance_transform_edt(not_shell, sampling=res, return_indices=True)
    inner = tuple(slice(pad, pad + n) for n in spec.shape)
    edt = edt[inner]
    feat_flat = np.ravel_multi_index(tuple(f[inner] for f in feat), shape_p)
    tri_of_voxel = np.full(int(np.prod(shape_p)), -1, dtype=np.int64)
    tri_of_voxel[shell_idx] = shell_t
    d_of_voxel = np.full(int(np.prod(shape_p)), np.inf)
    d_of_voxel[shell_idx] = shell_d
    # voxels whose nearest shell voxel is within trunc + r_shell may be inside the band
    r_shell = 0.5 * math.sqrt(3.0) * res
    band = np.flatnonzero(edt <= trunc + r_shell)
    src = feat_flat.reshape(-1)[band]
    d = d_of_voxel[src].copy()
    t_band = tri_of_voxel[src]
    prop = np.flatnonzero(edt.reshape(-1)[band] > 0.0)
    ijk = np.stack(np.unravel_index(band, spec.shape), axis=1)
    p_band = spec.origin_m + res * ijk
    if prop.size:
        t = t_band[prop]
        d[prop] = point_triangle_distance(p_band[prop], tris[t, 0], tris[t, 1], tris[t, 2])
    if relax and prop.size:
        # 3. repair at feature-transform discontinuities: where a face neighbour's nearest
        #    shell voxel lies more than one diagonal step (sqrt 3 voxels) from the voxel's own,
        #    the voxel is near a medial surface and its nearest shell voxel's triangle may not be
        #    its closest one; it also tries the neighbour's triangle.
        P = ijk[prop] + pad  # noqa: N806 (padded lattice coordinates)
        own = np.stack([f[P[:, 0], P[:, 1], P[:, 2]] for f in feat], axis=1)
        best = d[prop]
        p_prop = p_band[prop]
        for axis in range(3):
            for step in (-1, 1):
                nb = P.copy()
                nb[:, axis] += step
                other = np.stack([f[nb[:, 0], nb[:, 1], nb[:, 2]] for f in feat], axis=1)
                jump = np.flatnonzero(np.sum((other - own) ** 2, axis=1) > 3)
                if jump.size:
                    tt = tri_of_voxel[np.ravel_multi_index(tuple(other[jump].T), shape_p)]
                    dn = point_triangle_distance(p_prop[jump], tris[tt, 0], tris[tt, 1],
                                                 tris[tt, 2])
                    best[jump] = np.minimum(best[jump], dn)
        d[prop] = best
    out.reshape(-1)[band] = np.minimum(d, trunc)
    return out


def sdf_from_mesh(mesh_hand, spec: GridSpec = DEFAULT_GRID, *,
                  sample_spacing_m: float | None = None, k_candidates: int = 6) -> np.ndarray:
    """Signed distance grid (spec.shape, float32, m) of a mesh given in the hand frame.

    Exact distance in the truncation band, sign by three-axis ray parity (module docstring).
    ``sample_spacing_m`` (default: one voxel) sets the surface samples' spacing h.
    """
    tris = _triangles(mesh_hand)
    h = spec.resolution_m if sample_spacing_m is None else float(sample_spacing_m)
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"sample_spacing_m must be finite and > 0, got {sample_spacing_m}")
    if k_candidates < 1:
        raise ValueError("k_candidates must be >= 1")
    inside = inside_mask(tris, spec.origin_m, spec.resolution_m, spec.shape)
    dist = _unsigned_band(tris, spec, h, k_candidates)
    return np.where(inside, -dist, dist).astype(np.float32)


def sdf_for_object(mesh_object, T_hand_object, spec: GridSpec = DEFAULT_GRID,  # noqa: N803
                   **kwargs) -> np.ndarray:
    """``sdf_from_mesh`` of an object mesh given in its object frame and the pose T_hand_object."""
    tris = _triangles(mesh_object)
    T = _check_transform(T_hand_object)
    tris_hand = tris @ T[:3, :3].T + T[:3, 3]
    return sdf_from_mesh(tris_hand, spec, **kwargs)


def sdf_from_points(points_hand_m, spec: GridSpec = DEFAULT_GRID, *, normals_hand=None,
                    occupancy=None, k: int = 8) -> np.ndarray:
    """Signed distance grid from a completed surface point set in the hand frame (module doc).

    |d| = distance to the nearest point (clipped); sign from ``normals_hand`` ((N, 3) outward
    normals, need not be unit) or from ``occupancy`` (bool array of spec.shape, True inside).
    Exactly one of the two must be given.
    """
    pts = _check_points(points_hand_m, "points_hand_m")
    if (normals_hand is None) == (occupancy is None):
        raise ValueError("give exactly one of normals_hand or occupancy")
    centres = spec.voxel_centres_m().reshape(-1, 3)
    tree = cKDTree(pts)
    if occupancy is not None:
        occ = np.asarray(occupancy)
        if occ.shape != spec.shape or occ.dtype != bool:
            raise ValueError(f"occupancy must be a bool array of shape {spec.shape}")
        dist, _ = tree.query(centres, k=1)
        inside = occ.reshape(-1)
    else:
        n = np.asarray(normals_hand, dtype=float)
        if n.shape != pts.shape or not np.all(np.isfinite(n)):
            raise ValueError("normals_hand must be finite with the shape of points_hand_m")
        norm = np.linalg.norm(n, axis=1)
        if np.any(norm <= 0.0):
            raise ValueError("normals_hand contains zero vectors")
        n = n / norm[:, None]
        kk = int(min(max(k, 1), len(pts)))
        dd, idx = tree.query(centres, k=kk)
        dd, idx = dd.reshape(len(centres), kk), idx.reshape(len(centres), kk)
        dist = dd[:, 0]
        side = np.einsum("mkj,mkj->mk", centres[:, None, :] - pts[idx], n[idx])
        w = 1.0 / (dd + 1e-6)
        inside = np.sum(w * np.sign(side), axis=1) < 0.0
    dist = np.minimum(dist, spec.truncation_m)
    return np.where(inside, -dist, dist).reshape(spec.shape).astype(np.float32)


# -- fast path: one object-frame SDF per object, resampled per pose ------------------------------
class ObjectSdf:
    """The signed distance of one object sampled once in its own frame, resampled per pose.

    Build (once per object): ``sdf_from_mesh`` of the mesh in the object frame on a lattice of
    spacing h (default: two thirds of the hand grid's voxel, 3.33 mm: on YCB meshes as close
    to the reference as 2.5 mm, mean 0.23 vs 0.21 mm, with 2.4x fewer nodes) covering the
    mesh's bounding box plus a margin m = truncation + 2 h on every side, with the truncation
    raised to t_f = truncation + 2 h (so that no interpolation stencil near |d| = truncation
    straddles a clipped value).

    Resample (per pose, ``grid``): every hand-grid voxel centre p_hand is taken to the object
    frame, p_object = R^T (p_hand - t) for T_hand_object = [R t; 0 1], and its distance is the
    trilinear interpolation of the object lattice at p_object (scipy.ndimage.map_coordinates,
    order 1), clipped to +-truncation. A point outside the object lattice lies at least m >
    truncation from the bounding box, hence from the surface: its value is +truncation, exactly.

    Error against ``sdf_for_object`` (the reference): trilinear interpolation reproduces an
    affine field exactly, so it is exact near flat faces; near an edge, a corner, a curved
    patch of radius r or the medial surface it is O(h^2 / r) plus the reference's own band
    error at the lattice nodes (both paths' values are distances to true surface points);
    measured by ``bench/bench_voxelizer.py`` and bounded in the tests. Why this and not a
    library: the per-grasp cost is one affine map and one trilinear gather of 48^3 points
    (a few ms on one core), independent of the mesh's size, with no new dependency; ray
    casting libraries (embree through trimesh, Open3D's RaycastingScene, point-cloud-utils)
    still pay a closest-point query per voxel and per grasp, and the dataset's observations
    use the same mesh (or the same completed view) for every grasp of an object.
    """

    def __init__(self, mesh_object, spec: GridSpec = DEFAULT_GRID, *,
                 resolution_m: float | None = None):
        tris = _triangles(mesh_object)
        h = spec.resolution_m / 1.5 if resolution_m is None else float(resolution_m)
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"resolution_m must be finite and > 0, got {resolution_m}")
        self.truncation_m = spec.truncation_m
        t_f = spec.truncation_m + 2.0 * h
        lo, hi = tris.reshape(-1, 3).min(axis=0), tris.reshape(-1, 3).max(axis=0)
        n = np.ceil((hi - lo + 2.0 * t_f) / h).astype(int) + 1
        if np.any(n > 512):
            raise ValueError(f"object lattice of {tuple(n)} nodes at {h * 1e3:.2f} mm exceeds "
                             "512 per axis; use a coarser resolution_m")
        self.lattice = GridSpec(shape=tuple(int(v) for v in n), resolution_m=h,
                                centre_hand_m=tuple(0.5 * (lo + hi)), truncation_m=t_f)
        self.values_m = sdf_from_mesh(tris, self.lattice)

    def grid(self, T_hand_object, spec: GridSpec = DEFAULT_GRID) -> np.ndarray:  # noqa: N803
        """The SDF grid (spec.shape, float32, m) of the object at pose T_hand_object."""
        T = _check_transform(T_hand_object)
        if spec.truncation_m > self.truncation_m + 1e-12:
            raise ValueError(f"grid truncation {spec.truncation_m} m exceeds the object "
                             f"lattice's {self.truncation_m} m")
        R, t = T[:3, :3], T[:3, 3]
        lat = self.lattice
        # index coordinates of the object lattice, separably: x_obj = R^T (p_hand - t)
        axes = [spec.axis_m(a) for a in range(3)]
        Rt = R.T / lat.resolution_m  # noqa: N806
        off = (-(R.T @ t) - lat.origin_m) / lat.resolution_m
        coords = np.empty((3, *spec.shape))
        for i in range(3):
            coords[i] = (Rt[i, 0] * axes[0][:, None, None] + Rt[i, 1] * axes[1][None, :, None]
                         + Rt[i, 2] * axes[2][None, None, :] + off[i])
        d = ndimage.map_coordinates(self.values_m, coords, order=1, mode="constant",
                                    cval=lat.truncation_m, prefilter=False)
        return np.clip(d, -spec.truncation_m, spec.truncation_m).astype(np.float32)


# -- the observed grid's fast path: the exact SDF of a convex surface -----------------------------
#: largest allowed n_i . v - b_i of a vertex v over the planes of a convex surface (m)
CONVEX_TOL_M = 1e-6


def convex_planes(vertices, faces) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(faces, triangles, outward unit normals n_i, offsets b_i = n_i . a_i) of a closed convex
    surface given by its (V, 3) vertices (m) and (F, 3) vertex indices.

    Zero-area triangles are dropped (their neighbours carry the surface). The normals point away
    from the vertices' centroid (an interior point of a convex body). Raises ValueError if a
    vertex lies more than ``CONVEX_TOL_M`` outside a face plane (the surface is not convex).
    """
    verts = _check_points(vertices, "vertices")
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0 or not np.issubdtype(
            faces.dtype, np.integer) or faces.min() < 0 or faces.max() >= len(verts):
        raise ValueError("faces must be (F, 3) indices into the vertices, F > 0")
    tris = verts[faces]
    nrm = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    norm = np.linalg.norm(nrm, axis=1)
    scale = max(float(verts[:, a].max() - verts[:, a].min()) for a in range(3))
    ok = norm > 1e-12 * max(scale, 1e-9) ** 2
    if not np.any(ok):
        raise ValueError("the convex surface has no triangle of non-zero area")
    faces, tris, nrm = faces[ok], tris[ok], nrm[ok] / norm[ok, None]
    used = verts[np.unique(faces)]
    centroid = used.mean(axis=0)
    off = np.einsum("ij,ij->i", nrm, tris[:, 0])
    flip = nrm @ centroid - off > 0.0
    nrm[flip] *= -1.0
    off[flip] *= -1.0
    from tmd_torque.perception.kernels import max_plane_excess

    worst = max_plane_excess(np.ascontiguousarray(used), np.ascontiguousarray(nrm), off)
    if worst > CONVEX_TOL_M:
        raise ValueError(f"the surface is not convex: a vertex lies {worst * 1e3:.3f} mm outside "
                         f"a face plane (tolerance {CONVEX_TOL_M * 1e3:g} mm)")
    return (np.ascontiguousarray(faces, dtype=np.int64), np.ascontiguousarray(tris),
            np.ascontiguousarray(nrm), off)


def _convex_adjacency(faces: np.ndarray, n_v: int):
    """(adj, v2v_ptr, v2v_idx) of a triangulated surface: adj[f, e] the triangle across local
    edge e = (faces[f, e], faces[f, (e + 1) % 3]) of triangle f (-1 unless exactly two
    triangles share the edge), and each vertex's neighbours (CSR)."""
    n_f = len(faces)
    a = faces.reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * n_v + hi
    order = np.argsort(key, kind="stable")
    ks = key[order]
    adj = np.full(3 * n_f, -1, dtype=np.int64)
    same = ks[1:] == ks[:-1]
    # a pair (m, m + 1) of equal keys with no third one on either side
    pair = same.copy()
    pair[1:] &= ~same[:-1]
    pair[:-1] &= ~same[1:]
    m = np.flatnonzero(pair)
    e0, e1 = order[m], order[m + 1]
    adj[e0], adj[e1] = e1 // 3, e0 // 3
    uniq = np.unique(key)
    u, w = uniq // n_v, uniq % n_v
    src = np.concatenate([u, w])
    dst = np.concatenate([w, u])
    o = np.argsort(src, kind="stable")
    v2v_ptr = np.zeros(n_v + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n_v), out=v2v_ptr[1:])
    return adj.reshape(n_f, 3), v2v_ptr, np.ascontiguousarray(dst[o], dtype=np.int64)


def sdf_from_convex_mesh(vertices_hand_m, faces, spec: GridSpec = DEFAULT_GRID, *,
                         voronoi: bool = True) -> np.ndarray:
    """Signed distance grid (spec.shape, float32, m) of a closed convex mesh in the hand frame,
    given by its (V, 3) vertices (m) and (F, 3) faces.

    The exact distance to the convex body (``tmd_torque.perception.kernels.convex_sdf_grid``:
    the largest face-plane distance inside and in the face regions, the nearest triangle in the
    edge and vertex regions), clipped to +-truncation; for a convex surface the same grid as
    ``sdf_from_mesh`` up to that one's band error (it never underestimates, by up to 2 r_shell;
    measured in docs/DATASET.md). ValueError if the surface is not convex (``convex_planes``).
    ``voronoi``: in the edge and vertex regions, first test whether the maximising face's
    nearest edge or vertex is the polytope's nearest feature (its normal cone holds p - q),
    the descent only where it is not, and skip the voxels of a lattice line beyond the one
    envelope line that exceeds the truncation by 1 um (the same float32 grids, tested; False:
    today's path, the descent everywhere).
    """
    from tmd_torque.perception.kernels import convex_sdf_grid

    verts = np.ascontiguousarray(_check_points(vertices_hand_m, "vertices"))
    faces, tris, nrm, off = convex_planes(verts, faces)
    n_v = len(verts)
    flat = faces.reshape(-1)
    v2f_idx = np.argsort(flat, kind="stable") // 3
    v2f_ptr = np.zeros(n_v + 1, dtype=np.int64)
    np.cumsum(np.bincount(flat, minlength=n_v), out=v2f_ptr[1:])
    if voronoi:
        adj, v2v_ptr, v2v_idx = _convex_adjacency(faces, n_v)
    else:
        adj, v2v_ptr, v2v_idx = (np.full((len(faces), 3), -1, dtype=np.int64),
                                 np.zeros(n_v + 1, dtype=np.int64), np.zeros(0, dtype=np.int64))
    nx, ny, nz = spec.shape
    d, _ = convex_sdf_grid(np.asarray(spec.origin_m, dtype=float), float(spec.resolution_m),
                           nx, ny, nz, float(spec.truncation_m), tris, nrm, off, faces,
                           v2f_ptr, v2f_idx.astype(np.int64), verts, adj, v2v_ptr, v2v_idx,
                           bool(voronoi))
    return d.astype(np.float32)


def sdf_for_convex_object(mesh_object, T_hand_object, spec: GridSpec = DEFAULT_GRID,  # noqa: N803
                          *, voronoi: bool = True) -> np.ndarray:
    """``sdf_from_convex_mesh`` of a convex trimesh given in its object frame at pose
    T_hand_object."""
    T = _check_transform(T_hand_object)
    verts = _check_points(mesh_object.vertices, "mesh vertices")
    return sdf_from_convex_mesh(verts @ T[:3, :3].T + T[:3, 3], mesh_object.faces, spec,
                                voronoi=voronoi)


#: how the observed grid (the SDF of a completed single view, a convex hull) is computed:
#: "convex" (``sdf_for_convex_object``, exact for the convex hull) or "reference"
#: (``sdf_for_object``, the general mesh path); within the tolerance stated in docs/DATASET.md
OBSERVED_SDF_METHODS = ("convex", "reference")
#: the one default, read by the evaluation's observed torque source and the voxelizer node
OBSERVED_SDF_METHOD = "convex"


def sdf_for_observed(mesh_completed, T_hand_completed, spec: GridSpec = DEFAULT_GRID,  # noqa: N803
                     method: str | None = None) -> np.ndarray:
    """The observed grid: the SDF of a completed shape (``completion.complete_shape``'s convex
    ``mesh_world``, in its own frame) at pose T_hand_completed, by ``method`` (default
    ``OBSERVED_SDF_METHOD``; see ``OBSERVED_SDF_METHODS``)."""
    method = OBSERVED_SDF_METHOD if method is None else method
    if method not in OBSERVED_SDF_METHODS:
        raise ValueError(f"observed SDF method must be one of {OBSERVED_SDF_METHODS}, "
                         f"got {method!r}")
    if method == "convex":
        return sdf_for_convex_object(mesh_completed, T_hand_completed, spec)
    return sdf_for_object(mesh_completed, T_hand_completed, spec)
