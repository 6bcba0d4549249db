"""Compiled inner loops of the observed SDF grid (Sec. IV-A): convex distance and view rays.

Two loops of the observed grid (one synthetic depth view, completed, as an SDF in the hand frame)
are explicit loops over voxels or points, compiled with numba (``@njit``, cached on disk like
``tmd_torque.optimizer.kernels``): in numpy they cost one temporary array per step of a few
hundred thousand elements, and they prune per voxel, which numpy cannot. Nothing here is a new
model: ``sdf_grid.sdf_from_mesh`` and ``completion._View.violations`` stay the reference, and
``test/test_perception_observed_fast.py`` checks these kernels against them and against a
brute-force distance.

``convex_sdf_grid``: the signed distance to a convex polytope P = {x : n_i . x <= b_i} (outward
unit normals n_i, one plane per boundary triangle T_i) on a lattice,

    e_i(p) = n_i . p - b_i,   L(p) = max_i e_i(p),
    d(p) = L(p)                              if L(p) <= 0   (inside: exact for a convex P),
    d(p) = min_i dist(p, T_i) = dist(p, P)   if L(p) > 0    (outside),

clipped to [-t, t]. Outside, L(p) <= d(p) always and d(p) = L(p) exactly when the projection of
p onto the plane of the maximising face lies in its triangle (a face region). Computed per
lattice line parallel to z: along it e_i(z) = n_iz z + c_i are lines, and L is their upper
envelope (built once per line in O(F) with the slopes sorted once: the convex hull trick), so
L and its face cost O(F + n_z x envelope size) per line instead of O(F n_z). Voxels farther than
t from the polytope's bounding box are +t without it. In the edge and vertex regions (the
projection falls outside the face) the nearest triangle is found by steepest descent over the
triangles that face p (e_i(p) > 0: the closest point lies on one of them) and share a vertex
with the current one, from the maximising face. Faces turned away are excluded: there the
distance has local minima (the far face of a plate). On the lit side a descent that stopped
early would still return the distance to a true surface point (an overestimate, as the
reference's band errors are). The tests compare with a brute-force minimum over all
triangles at random rotations (equal to float32 rounding on every voxel).

``ray_violation_counts``: ``completion._View.violations`` for many point sets at once, with the
observed rays' unit directions in a uniform 2-D bucket grid (cells of the ray radius, in the
plane orthogonal to the view axis) instead of a KD tree: the orthogonal projection onto that
plane does not increase distances, so every observed direction within the ray radius of u lies
in the 3 x 3 cells around u's cell, and the nearest of them is the KD tree's answer.
"""

from __future__ import annotations

import math
import os

import numpy as np

# numba's on-disk cache of the compiled kernels (as tmd_torque.optimizer.kernels)
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache",
                                                      "tmd_torque", "numba"))

import numba  # noqa: E402

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}

@numba.njit(**_JIT)
def _point_triangle(px, py, pz, tri):
    """|p - closest point of triangle tri (3, 3)| (Ericson, Real-Time Collision Detection,
    Sec. 5.1.5, the regions tested in his order A, B, AB, C, AC, BC, face)."""
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    bx, by, bz = tri[1, 0], tri[1, 1], tri[1, 2]
    cx, cy, cz = tri[2, 0], tri[2, 1], tri[2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return math.sqrt(apx * apx + apy * apy + apz * apz)
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return math.sqrt(bpx * bpx + bpy * bpy + bpz * bpz)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        qx, qy, qz = px - (ax + v * abx), py - (ay + v * aby), pz - (az + v * abz)
        return math.sqrt(qx * qx + qy * qy + qz * qz)
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return math.sqrt(cpx * cpx + cpy * cpy + cpz * cpz)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        qx, qy, qz = px - (ax + w * acx), py - (ay + w * acy), pz - (az + w * acz)
        return math.sqrt(qx * qx + qy * qy + qz * qz)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx = px - (bx + w * (cx - bx))
        qy = py - (by + w * (cy - by))
        qz = pz - (bz + w * (cz - bz))
        return math.sqrt(qx * qx + qy * qy + qz * qz)
    denom = va + vb + vc
    v = vb / denom
    w = vc / denom
    qx = px - (ax + abx * v + acx * w)
    qy = py - (ay + aby * v + acy * w)
    qz = pz - (az + abz * v + acz * w)
    return math.sqrt(qx * qx + qy * qy + qz * qz)


@numba.njit(**_JIT)
def _descend(px, py, pz, f0, d0, tris, nrm, off, faces, v2f_ptr, v2f_idx):
    """Steepest descent of dist(p, T) over the triangles T of a closed convex surface that face
    p (n_T . p > b_T), from triangle f0 (facing p) at distance d0, to a triangle sharing a
    vertex with the current one while that is strictly nearer; returns the distance reached
    (module docstring)."""
    cur = f0
    best = d0
    while True:
        nxt = cur
        for a in range(3):
            v = faces[cur, a]
            for k in range(v2f_ptr[v], v2f_ptr[v + 1]):
                j = v2f_idx[k]
                if j == cur or nrm[j, 0] * px + nrm[j, 1] * py + nrm[j, 2] * pz <= off[j]:
                    continue
                d = _point_triangle(px, py, pz, tris[j])
                if d < best:
                    best = d
                    nxt = j
        if nxt == cur:
            return best
        cur = nxt


@numba.njit(**_JIT)
def convex_sdf_grid(origin, res, nx, ny, nz, trunc, tris, nrm, off, faces, v2f_ptr, v2f_idx):
    """Signed distance (nx, ny, nz) float64 to the convex polytope of ``tris`` (module doc).

    origin (3,) centre of voxel (0, 0, 0), res voxel edge, trunc the clip (all m); tris (F, 3, 3)
    its boundary triangles, nrm (F, 3) their outward unit normals, off (F,) = n_i . a_i; faces
    (F, 3) their vertex indices and v2f_ptr (V + 1,), v2f_idx the triangles of each vertex (CSR).
    Also returns the number of voxels in edge or vertex regions.
    """
    out = np.empty((nx, ny, nz))
    n_f = tris.shape[0]
    n_edge = 0
    order = np.argsort(nrm[:, 2])
    m_s = nrm[order, 2].copy()
    ms = np.empty(n_f)
    cs = np.empty(n_f)
    ids = np.empty(n_f, dtype=np.int64)
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):  # the bounding box of the polytope, grown by t
        lo[a] = np.min(tris[:, :, a]) - trunc
        hi[a] = np.max(tris[:, :, a]) + trunc
    for ix in range(nx):
        px = origin[0] + res * ix
        for iy in range(ny):
            py = origin[1] + res * iy
            if px <= lo[0] or px >= hi[0] or py <= lo[1] or py >= hi[1]:
                for iz in range(nz):  # farther than t from the bounding box
                    out[ix, iy, iz] = trunc
                continue
            # the upper envelope of the lines e_i(z) = n_iz z + (n_ix x + n_iy y - b_i),
            # slopes ascending: L(p) and its face along this lattice line
            top = 0
            for k in range(n_f):
                i = order[k]
                m = m_s[k]
                c = nrm[i, 0] * px + nrm[i, 1] * py - off[i]
                if top > 0 and m - ms[top - 1] <= 1e-12:  # (nearly) parallel: the higher
                    if c <= cs[top - 1]:
                        continue
                    top -= 1
                while top >= 2 and ((cs[top - 2] - c) * (ms[top - 1] - ms[top - 2])
                                    <= (cs[top - 2] - cs[top - 1]) * (m - ms[top - 2])):
                    top -= 1
                ms[top] = m
                cs[top] = c
                ids[top] = i
                top += 1
            for iz in range(nz):
                pz = origin[2] + res * iz
                if pz <= lo[2] or pz >= hi[2]:
                    out[ix, iy, iz] = trunc
                    continue
                # the largest line of the envelope (a maximum over its few lines, not a walk:
                # rounding can leave a dominated, nearly coincident line in it)
                j = 0
                best_e = ms[0] * pz + cs[0]
                for k in range(1, top):
                    e = ms[k] * pz + cs[k]
                    if e > best_e:
                        best_e = e
                        j = k
                i = ids[j]
                lp = nrm[i, 0] * px + nrm[i, 1] * py + nrm[i, 2] * pz - off[i]
                if lp <= 0.0:  # inside: the nearest face plane
                    out[ix, iy, iz] = max(lp, -trunc)
                elif lp >= trunc:
                    out[ix, iy, iz] = trunc
                else:
                    d0 = _point_triangle(px, py, pz, tris[i])
                    if d0 <= lp + 1e-12:  # face region: the plane distance is exact
                        out[ix, iy, iz] = lp
                    else:  # edge or vertex region
                        n_edge += 1
                        d = _descend(px, py, pz, i, d0, tris, nrm, off, faces, v2f_ptr,
                                     v2f_idx)
                        out[ix, iy, iz] = min(d, trunc)
    return out, n_edge


@numba.njit(**_JIT)
def ray_violation_counts(score_pts, h, normals, offsets, cam, axis, cos_field, e1, e2, q_lo,
                         cell_m, gx, gy, cell_start, u_obs, r_obs, radius, depth_tol, z_min):
    """Violating counts (n_theta, n_offsets) of the mirrored score points of every candidate
    plane (``completion.complete_shape`` step 3; ``completion._View.violations``).

    The mirrored points of plane (theta_a, s_b) are score_pts - 2 (h[a] - s_b) n_a; a point x'
    at range r' along u violates when the nearest observed direction within ``radius`` of u
    (bucketed: observed directions sorted by their cell of the (e1, e2) plane, ``cell_start``
    the CSR offsets of the gx x gy cells of edge ``cell_m`` from ``q_lo``) has r_obs > r' +
    depth_tol, when none is within ``radius`` but u . axis >= cos_field (inside the observed
    field of view), or when z' < z_min (below the table).
    """
    n_t = h.shape[0]
    n_p = score_pts.shape[0]
    n_o = offsets.shape[0]
    r2 = radius * radius
    counts = np.zeros((n_t, n_o), dtype=np.int64)
    for a in range(n_t):
        nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
        for b in range(n_o):
            s = offsets[b]
            cnt = 0
            for k in range(n_p):
                f = 2.0 * (h[a, k] - s)
                x = score_pts[k, 0] - f * nx
                y = score_pts[k, 1] - f * ny
                z = score_pts[k, 2] - f * nz
                if z < z_min:
                    cnt += 1
                    continue
                rx, ry, rz = x - cam[0], y - cam[1], z - cam[2]
                r = math.sqrt(rx * rx + ry * ry + rz * rz)
                rr = max(r, 1e-9)
                ux, uy, uz = rx / rr, ry / rr, rz / rr
                qa = ux * e1[0] + uy * e1[1] + uz * e1[2]
                qb = ux * e2[0] + uy * e2[1] + uz * e2[2]
                ca = int(math.floor((qa - q_lo[0]) / cell_m))
                cb = int(math.floor((qb - q_lo[1]) / cell_m))
                best = r2
                arg = -1
                for ia in range(max(ca - 1, 0), min(ca + 2, gx)):
                    for ib in range(max(cb - 1, 0), min(cb + 2, gy)):
                        c = ia * gy + ib
                        for m in range(cell_start[c], cell_start[c + 1]):
                            dx = ux - u_obs[m, 0]
                            dy = uy - u_obs[m, 1]
                            dz = uz - u_obs[m, 2]
                            d2 = dx * dx + dy * dy + dz * dz
                            if d2 < best:
                                best = d2
                                arg = m
                if arg >= 0:
                    if r_obs[arg] > r + depth_tol:
                        cnt += 1
                elif ux * axis[0] + uy * axis[1] + uz * axis[2] >= cos_field:
                    cnt += 1
            counts[a, b] = cnt
    return counts


@numba.njit(**_JIT)
def bucket_nn_distances(u_sorted, q_sorted, q_lo, cell_m, gx, gy, cell_start, query_idx):
    """Distance from each point ``u_sorted[query_idx[k]]`` to its nearest other point (Euclidean,
    3-D) among the 3 x 3 cells around its own, where that distance is <= ``cell_m`` (then it is
    the nearest of all: the cells' projection does not increase distances); -1 where none is.
    u_sorted, q_sorted: the points (N, 3) and their (e1, e2) coordinates (N, 2), sorted by cell
    (CSR offsets ``cell_start`` of the gx x gy cells of edge ``cell_m`` from ``q_lo``)."""
    out = np.empty(query_idx.shape[0])
    c2 = cell_m * cell_m
    for k in range(query_idx.shape[0]):
        p = query_idx[k]
        ux, uy, uz = u_sorted[p, 0], u_sorted[p, 1], u_sorted[p, 2]
        ca = int(math.floor((q_sorted[p, 0] - q_lo[0]) / cell_m))
        cb = int(math.floor((q_sorted[p, 1] - q_lo[1]) / cell_m))
        best = np.inf
        for ia in range(max(ca - 1, 0), min(ca + 2, gx)):
            for ib in range(max(cb - 1, 0), min(cb + 2, gy)):
                c = ia * gy + ib
                for m in range(cell_start[c], cell_start[c + 1]):
                    if m == p:
                        continue
                    dx = ux - u_sorted[m, 0]
                    dy = uy - u_sorted[m, 1]
                    dz = uz - u_sorted[m, 2]
                    d2 = dx * dx + dy * dy + dz * dz
                    if d2 < best:
                        best = d2
        out[k] = math.sqrt(best) if best <= c2 else -1.0
    return out


def warm_up() -> None:
    """Compile (or load from numba's disk cache) every kernel here on tiny inputs, so that a
    node's first grid does not pay it (about a second on first use)."""
    tri = np.array([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
                    [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                    [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]],
                    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]], dtype=np.int64)
    nrm = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0],
                    [1.0, 1.0, 1.0] / np.sqrt(3.0)])
    off = np.array([0.0, 0.0, 0.0, 1.0 / np.sqrt(3.0)])
    ptr = np.array([0, 3, 6, 9, 12], dtype=np.int64)
    idx = np.array([0, 1, 2, 0, 2, 3, 0, 1, 3, 1, 2, 3], dtype=np.int64)
    convex_sdf_grid(np.full(3, -0.5), 0.5, 4, 4, 4, 0.5, tri, nrm, off, faces, ptr, idx)
    u = np.array([[0.0, 0.0, 1.0], [0.01, 0.0, 1.0]])
    u /= np.linalg.norm(u, axis=1)[:, None]
    q = u[:, :2].copy()
    start = np.array([0, 0, 0, 0, 2, 2, 2, 2, 2, 2], dtype=np.int64)
    lo = np.array([-0.02, -0.02])
    bucket_nn_distances(u, q, lo, 0.02, 3, 3, start, np.arange(2))
    e1, e2, axis = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    ray_violation_counts(u, np.zeros((1, 2)), np.array([[1.0, 0.0, 0.0]]), np.zeros(1),
                         np.zeros(3), axis, 0.9, e1, e2, lo, 0.02, 3, 3, start, u,
                         np.ones(2), 0.015, 0.004, -1.0)
