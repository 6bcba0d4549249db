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

Edge and vertex regions first try a walk over the polytope's features (``_walk_features``):
the nearest point q of a convex polytope is the feature (face, edge, vertex) whose normal cone
holds p - q, so the feature that Ericson's regions give on the maximising face is tested (edge:
p - q on the outer side of both adjacent triangles' in-plane edge normals; vertex: (p - v) .
(w - v) <= 0 for every neighbour w) and, where a test fails, the walk moves to the triangle
across; a feature that passes is exact, and the descent above runs only where the walk gives
up. The same float32 grids as the descent everywhere (tests, bench).

``rasterize_depth``: ``depth_view.render_point_cloud``'s rasterisation as one loop over each
triangle's pixel box, the same arithmetic in the same order as the vectorised numpy reference
(numpy's einsum sums three products as (x + z) + y), hence the same depths to the bit.

``best_first_next``: the lazy completion scorer (``completion``, "Scoring"): candidate planes
in order of their exact violation costs, best first over lower bounds of partly counted planes.
``bucket_sort``: the bucket grid of ``completion._bucket_grid`` by one counting sort (the order
of numpy's stable argsort). ``max_plane_excess``: the convexity check of
``sdf_grid.convex_planes`` without its (vertices x planes) temporary.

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
def _point_triangle_region(px, py, pz, tri):
    """(|p - closest point of triangle tri (3, 3)|, its region: 0, 1, 2 the vertex A, B, C;
    3, 4, 5 the edge AB, BC, CA (local edges 0, 1, 2); 6 the face) (Ericson, Real-Time
    Collision Detection, Sec. 5.1.5, the regions tested in his order A, B, AB, C, AC, BC,
    face)."""
    ax, ay, az = tri[0, 0], tri[0, 1], tri[0, 2]
    bx, by, bz = tri[1, 0], tri[1, 1], tri[1, 2]
    cx, cy, cz = tri[2, 0], tri[2, 1], tri[2, 2]
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return math.sqrt(apx * apx + apy * apy + apz * apz), 0
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return math.sqrt(bpx * bpx + bpy * bpy + bpz * bpz), 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        qx, qy, qz = px - (ax + v * abx), py - (ay + v * aby), pz - (az + v * abz)
        return math.sqrt(qx * qx + qy * qy + qz * qz), 3
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return math.sqrt(cpx * cpx + cpy * cpy + cpz * cpz), 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        qx, qy, qz = px - (ax + w * acx), py - (ay + w * acy), pz - (az + w * acz)
        return math.sqrt(qx * qx + qy * qy + qz * qz), 5
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        qx = px - (bx + w * (cx - bx))
        qy = py - (by + w * (cy - by))
        qz = pz - (bz + w * (cz - bz))
        return math.sqrt(qx * qx + qy * qy + qz * qz), 4
    denom = va + vb + vc
    v = vb / denom
    w = vc / denom
    qx = px - (ax + abx * v + acx * w)
    qy = py - (ay + aby * v + acy * w)
    qz = pz - (az + abz * v + acz * w)
    return math.sqrt(qx * qx + qy * qy + qz * qz), 6


@numba.njit(**_JIT)
def _point_triangle(px, py, pz, tri):
    """|p - closest point of triangle tri (3, 3)| (``_point_triangle_region``)."""
    return _point_triangle_region(px, py, pz, tri)[0]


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
def _walk_features(px, py, pz, f, d, region, tris, verts, faces, nrm, off, adj, v2f_ptr,
                   v2f_idx, v2v_ptr, v2v_idx, max_steps):
    """The distance from p (outside) to the convex polytope by a walk over its features, or
    -1 where the walk gives up (then the caller descends).

    At triangle f with p's nearest point of f in ``region`` (``_point_triangle_region``) at
    distance d: the face region of a triangle that faces p (n_f . p > b_f) is the nearest
    feature (its normal cone is the ray of n_f). An edge (a, b), shared with g = adj[f, e], is
    when p - q lies in its normal cone: (p - a) . m >= 0 for the outward in-plane edge normal
    m = t x n (oriented away from the third vertex) of f and of g, and p projects onto the
    segment; where g's test fails the walk moves to g. A vertex v is when (p - v) . (w - v)
    <= 0 for every neighbour w; where a neighbour fails the walk moves to a triangle of the
    edge (v, w). Each accepted feature is exact (a convex polytope's nearest point q is the one
    whose normal cone holds p - q), so the walk never returns a wrong distance, only gives up
    (after ``max_steps`` moves, at a missing neighbour or a triangle turned away)."""
    for _ in range(max_steps):
        if nrm[f, 0] * px + nrm[f, 1] * py + nrm[f, 2] * pz <= off[f]:
            return -1.0  # turned away from p
        if region == 6:
            return d
        nxt = -1
        if region <= 2:
            v = faces[f, region]
            vx, vy, vz = verts[v, 0], verts[v, 1], verts[v, 2]
            wx, wy, wz = px - vx, py - vy, pz - vz
            w_bad = -1
            for k in range(v2v_ptr[v], v2v_ptr[v + 1]):
                u = v2v_idx[k]
                if (wx * (verts[u, 0] - vx) + wy * (verts[u, 1] - vy)
                        + wz * (verts[u, 2] - vz)) > 0.0:
                    w_bad = u
                    break
            if w_bad < 0:
                return d
            for k in range(v2f_ptr[v], v2f_ptr[v + 1]):  # a triangle of the edge (v, w_bad)
                j = v2f_idx[k]
                if j != f and (faces[j, 0] == w_bad or faces[j, 1] == w_bad
                               or faces[j, 2] == w_bad):
                    nxt = j
                    break
            if nxt < 0:
                return -1.0
        else:
            e = region - 3
            g = adj[f, e]
            if g < 0:
                return -1.0
            a = faces[f, e]
            b = faces[f, (e + 1) % 3]
            ax, ay, az = verts[a, 0], verts[a, 1], verts[a, 2]
            tx, ty, tz = verts[b, 0] - ax, verts[b, 1] - ay, verts[b, 2] - az
            wx, wy, wz = px - ax, py - ay, pz - az
            wt = wx * tx + wy * ty + wz * tz
            if wt < 0.0 or wt > tx * tx + ty * ty + tz * tz:
                return -1.0
            for tri in (f, g):
                mx = ty * nrm[tri, 2] - tz * nrm[tri, 1]
                my = tz * nrm[tri, 0] - tx * nrm[tri, 2]
                mz = tx * nrm[tri, 1] - ty * nrm[tri, 0]
                c = faces[tri, 0]  # the third vertex of tri lies on the inner side
                if c == a or c == b:
                    c = faces[tri, 1]
                    if c == a or c == b:
                        c = faces[tri, 2]
                side = (verts[c, 0] - ax) * mx + (verts[c, 1] - ay) * my + (verts[c, 2] - az) * mz
                wm = wx * mx + wy * my + wz * mz
                if (side > 0.0 and wm > 0.0) or (side <= 0.0 and wm < 0.0):
                    if tri == f:
                        return -1.0
                    nxt = g
                    break
            if nxt < 0:
                return d
        f = nxt
        d, region = _point_triangle_region(px, py, pz, tris[f])
    return -1.0


@numba.njit(**_JIT)
def convex_sdf_grid(origin, res, nx, ny, nz, trunc, tris, nrm, off, faces, v2f_ptr, v2f_idx,
                    verts, adj, v2v_ptr, v2v_idx, voronoi):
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
            # (voronoi) the z outside which a line of the envelope is >= t + 1 um, so L is:
            # there the largest line's face distance is >= t + 1 um - rounding, and the voxel
            # is +t as it would be after the maximum below (the same value, without it)
            z_ok_lo, z_ok_hi = -np.inf, np.inf
            if voronoi:
                t_skip = trunc + 1e-6
                for k in range(top):
                    if ms[k] > 0.0:
                        z_ok_hi = min(z_ok_hi, (t_skip - cs[k]) / ms[k])
                    elif ms[k] < 0.0:
                        z_ok_lo = max(z_ok_lo, (t_skip - cs[k]) / ms[k])
                    elif cs[k] >= t_skip:
                        z_ok_lo = np.inf
            for iz in range(nz):
                pz = origin[2] + res * iz
                if pz <= lo[2] or pz >= hi[2] or pz <= z_ok_lo or pz >= z_ok_hi:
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
                    d0, region = _point_triangle_region(px, py, pz, tris[i])
                    if d0 <= lp + 1e-12:  # face region: the plane distance is exact
                        out[ix, iy, iz] = lp
                    else:  # edge or vertex region
                        d = -1.0
                        if voronoi:
                            d = _walk_features(px, py, pz, i, d0, region, tris, verts, faces,
                                               nrm, off, adj, v2f_ptr, v2f_idx, v2v_ptr,
                                               v2v_idx, 16)
                        if d >= 0.0:
                            out[ix, iy, iz] = min(d, trunc)
                            continue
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
                cnt += _violates(score_pts[k, 0] - f * nx, score_pts[k, 1] - f * ny,
                                 score_pts[k, 2] - f * nz, cam, axis, cos_field, e1, e2, q_lo,
                                 cell_m, gx, gy, cell_start, u_obs, r_obs, r2, depth_tol, z_min)
            counts[a, b] = cnt
    return counts


@numba.njit(inline="always", **_JIT)  # inlined in the callers' loops (many arguments)
def _violates(x, y, z, cam, axis, cos_field, e1, e2, q_lo, cell_m, gx, gy, cell_start, u_obs,
              r_obs, r2, depth_tol, z_min):
    """1 if the point (x, y, z) violates the view (``ray_violation_counts``), else 0."""
    if z < z_min:
        return 1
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
        return 1 if r_obs[arg] > r + depth_tol else 0
    return 1 if ux * axis[0] + uy * axis[1] + uz * axis[2] >= cos_field else 0


@numba.njit(**_JIT)
def _heap_less(key, idx, a, b):
    return key[a] < key[b] or (key[a] == key[b] and idx[a] < idx[b])


@numba.njit(**_JIT)
def _heap_push(hkey, hidx, size, key, k):
    i = size
    hkey[i] = key
    hidx[i] = k
    while i > 0:
        p = (i - 1) // 2
        if _heap_less(hkey, hidx, i, p):
            hkey[i], hkey[p] = hkey[p], hkey[i]
            hidx[i], hidx[p] = hidx[p], hidx[i]
            i = p
        else:
            break
    return size + 1


@numba.njit(**_JIT)
def _heap_pop(hkey, hidx, size):
    size -= 1
    hkey[0] = hkey[size]
    hidx[0] = hidx[size]
    i = 0
    while True:
        lft = 2 * i + 1
        if lft >= size:
            break
        c = lft
        if lft + 1 < size and _heap_less(hkey, hidx, lft + 1, lft):
            c = lft + 1
        if _heap_less(hkey, hidx, c, i):
            hkey[i], hkey[c] = hkey[c], hkey[i]
            hidx[i], hidx[c] = hidx[c], hidx[i]
            i = c
        else:
            break
    return size


@numba.njit(**_JIT)
def best_first_init(compact, hkey, hidx):
    """Fill the heap (hkey, hidx: (K,) arrays) with every plane k at its bound compact[k]
    (no score point counted yet); returns the heap's size."""
    size = 0
    for k in range(compact.shape[0]):
        size = _heap_push(hkey, hidx, size, compact[k], k)
    return size


@numba.njit(**_JIT)
def best_first_next(state, hkey, hidx, counts, done, pops, compact, n_o, score_pts, h, normals,
                    offsets, cam, axis, cos_field, e1, e2, q_lo, cell_m, gx, gy, cell_start,
                    u_obs, r_obs, radius, depth_tol, z_min):
    """The next candidate plane in the order of the exact costs (counts[k] / n + compact[k],
    ties by k), or -1 when all are out; plane k = a n_o + b has the mirrored points of
    ``ray_violation_counts``.

    Best first over lower bounds: the heap holds every plane not yet given out at
    counts[k] / n + compact[k], counts[k] the violations among its first done[k] score points
    (a lower bound of its cost, exact when done[k] = n). The top plane is given out when it
    is exact (every other plane's bound, hence its cost, sorts after it), else counted on
    while its bound sorts before the runner-up's (plus 2^pops[k] - 1 violations, pops[k] the
    times k was on top before) or to its end, and pushed back. Any such policy gives the same
    order (a bound stays a bound); this one bounds both the heap operations and the counting
    beyond need. Once more than state[1] score points were counted (a budget), every plane
    left is counted to its end and the heap rebuilt on the exact costs. state: [heap size,
    budget left, 1 once flushed]."""
    n_p = score_pts.shape[0]
    r2 = radius * radius
    size = state[0]
    while size > 0:
        k = hidx[0]
        if done[k] == n_p:
            size = _heap_pop(hkey, hidx, size)
            state[0] = size
            return k
        # the runner-up (the lesser child of the root): count on while k still sorts first
        r_key, r_idx = np.inf, np.int64(-1)
        for c in (1, 2):
            if c < size and (hkey[c] < r_key or (hkey[c] == r_key and hidx[c] < r_idx)):
                r_key, r_idx = hkey[c], hidx[c]
        a = k // n_o
        s = offsets[k % n_o]
        nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
        j = done[k]
        cnt = counts[k]
        key = cnt / n_p + compact[k]
        # past the runner-up by 2^pops - 1 violations (the pops-th time k is on top): a plane
        # that keeps coming back is counted in doubling steps, not one violation per heap
        # operation (what is counted beyond need is at most what was needed)
        r_key += ((1 << min(pops[k], 20)) - 1) / n_p
        pops[k] += 1
        while j < n_p and (key < r_key or (key == r_key and k < r_idx)):
            f = 2.0 * (h[a, j] - s)
            if _violates(score_pts[j, 0] - f * nx, score_pts[j, 1] - f * ny,
                         score_pts[j, 2] - f * nz, cam, axis, cos_field, e1, e2, q_lo, cell_m,
                         gx, gy, cell_start, u_obs, r_obs, r2, depth_tol, z_min):
                cnt += 1
                key = cnt / n_p + compact[k]
            j += 1
        state[1] -= j - done[k]
        done[k] = j
        counts[k] = cnt
        size = _heap_pop(hkey, hidx, size)
        size = _heap_push(hkey, hidx, size, key, k)
        if state[1] < 0 and state[2] == 0:
            # over the budget (the best cost is high: most planes need most of their points):
            # count every plane left to its end, plane by plane (as ray_violation_counts, whose
            # mirrored points stay in nearby buckets), and rebuild the heap on exact costs
            state[2] = 1
            left = np.sort(hidx[:size])
            for k in left:
                a = k // n_o
                s = offsets[k % n_o]
                nx, ny, nz = normals[a, 0], normals[a, 1], normals[a, 2]
                cnt = counts[k]
                for j in range(done[k], n_p):
                    f = 2.0 * (h[a, j] - s)
                    cnt += _violates(score_pts[j, 0] - f * nx, score_pts[j, 1] - f * ny,
                                     score_pts[j, 2] - f * nz, cam, axis, cos_field, e1, e2,
                                     q_lo, cell_m, gx, gy, cell_start, u_obs, r_obs, r2,
                                     depth_tol, z_min)
                counts[k] = cnt
                done[k] = n_p
            size = 0
            for k in left:
                size = _heap_push(hkey, hidx, size, counts[k] / n_p + compact[k], k)
    state[0] = size
    return -1


@numba.njit(**_JIT)
def bucket_sort(q, q_lo, cell_m, gx, gy):
    """CSR bucket grid of the 2-D points q (N, 2) (``completion._bucket_grid``): the offsets
    (gx gy + 1,) of the cells of edge cell_m from q_lo (cell (i, j) = floor((q - q_lo) /
    cell_m), flat index i gy + j) and the points' order sorted by cell, stable (a counting
    sort: the order of ``np.argsort(cell, kind="stable")``)."""
    n = q.shape[0]
    cid = np.empty(n, dtype=np.int64)
    start = np.zeros(gx * gy + 1, dtype=np.int64)
    for k in range(n):
        c = (np.int64(math.floor((q[k, 0] - q_lo[0]) / cell_m)) * gy
             + np.int64(math.floor((q[k, 1] - q_lo[1]) / cell_m)))
        cid[k] = c
        start[c + 1] += 1
    for c in range(gx * gy):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for k in range(n):
        order[fill[cid[k]]] = k
        fill[cid[k]] += 1
    return start, order


@numba.njit(**_JIT)
def max_plane_excess(points, nrm, off):
    """max over the points p (N, 3) and the planes (n_i, b_i) of n_i . p - b_i (m): <= 0 for
    points inside every plane (the convexity check of ``sdf_grid.convex_planes``)."""
    worst = -np.inf
    for i in range(nrm.shape[0]):
        nx, ny, nz, b = nrm[i, 0], nrm[i, 1], nrm[i, 2], off[i]
        for k in range(points.shape[0]):
            e = nx * points[k, 0] + ny * points[k, 1] + nz * points[k, 2] - b
            if e > worst:
                worst = e
    return worst


@numba.njit(**_JIT)
def rasterize_depth(v_cam, width, height, f, near):
    """Smallest ray parameter t > 0 per pixel (width x height, row-major; inf without a hit)
    of the camera-frame triangles v_cam (F, 3, 3) (``depth_view.render_point_cloud``): a
    triangle with every vertex farther than ``near`` from the camera plane, at pixel-centre
    coordinates u = f x / z + W/2 - 1/2, v = f y / z + H/2 - 1/2, hits pixel (r, c) iff its
    centre is inside the projected triangle (edge functions of one sign, not all zero), at
    t = (n . a) / (n . d(r, c)), n = (b - a) x (c - a)."""
    t_hit = np.full(width * height, np.inf)
    u_px = np.empty((1, 3))
    v_px = np.empty((1, 3))
    for i in range(v_cam.shape[0]):
        if not (v_cam[i, 0, 2] > near and v_cam[i, 1, 2] > near and v_cam[i, 2, 2] > near):
            continue
        for a in range(3):
            u_px[0, a] = f * v_cam[i, a, 0] / v_cam[i, a, 2] + 0.5 * width - 0.5
            v_px[0, a] = f * v_cam[i, a, 1] / v_cam[i, a, 2] + 0.5 * height - 0.5
        u0, u1, u2 = u_px[0, 0], u_px[0, 1], u_px[0, 2]
        w0, w1, w2 = v_px[0, 0], v_px[0, 1], v_px[0, 2]
        c0 = max(math.ceil(min(u0, u1, u2)), 0.0)
        c1 = min(math.floor(max(u0, u1, u2)), width - 1.0)
        r0 = max(math.ceil(min(w0, w1, w2)), 0.0)
        r1 = min(math.floor(max(w0, w1, w2)), height - 1.0)
        if c1 < c0 or r1 < r0:
            continue
        ax, ay, az = v_cam[i, 0, 0], v_cam[i, 0, 1], v_cam[i, 0, 2]
        bx, by, bz = v_cam[i, 1, 0] - ax, v_cam[i, 1, 1] - ay, v_cam[i, 1, 2] - az
        cx, cy, cz = v_cam[i, 2, 0] - ax, v_cam[i, 2, 1] - ay, v_cam[i, 2, 2] - az
        nx = by * cz - bz * cy
        ny = bz * cx - bx * cz
        nz = bx * cy - by * cx
        na = (nx * ax + nz * az) + ny * ay  # numpy's einsum order (x + z) + y
        for rr in range(np.int64(r0), np.int64(r1) + 1):
            for cc in range(np.int64(c0), np.int64(c1) + 1):
                au, av = u0 - cc, w0 - rr
                bu, bv = u1 - cc, w1 - rr
                cu, cv = u2 - cc, w2 - rr
                wa = bu * cv - bv * cu
                wb = cu * av - cv * au
                wc = au * bv - av * bu
                if not (((wa >= 0) and (wb >= 0) and (wc >= 0))
                        or ((wa <= 0) and (wb <= 0) and (wc <= 0))):
                    continue
                if wa + wb + wc == 0.0:
                    continue
                dx = (cc + 0.5 - 0.5 * width) / f
                dy = (rr + 0.5 - 0.5 * height) / f
                nd = (nx * dx + nz * 1.0) + ny * dy
                t = na / nd
                if math.isfinite(t) and t > 0.0:
                    p = rr * width + cc
                    if t < t_hit[p]:
                        t_hit[p] = t
    return t_hit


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
    verts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    adj = np.array([[2, 3, 1], [0, 3, 2], [1, 3, 0], [2, 1, 0]], dtype=np.int64)
    v2v_ptr = np.array([0, 3, 6, 9, 12], dtype=np.int64)
    v2v_idx = np.array([1, 2, 3, 0, 2, 3, 0, 1, 3, 0, 1, 2], dtype=np.int64)
    convex_sdf_grid(np.full(3, -0.5), 0.5, 4, 4, 4, 0.5, tri, nrm, off, faces, ptr, idx, verts,
                    adj, v2v_ptr, v2v_idx, True)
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
    compact = np.array([0.0, 0.01])
    hkey, hidx = np.empty(2), np.empty(2, dtype=np.int64)
    state = np.array([best_first_init(compact, hkey, hidx), 1, 0], dtype=np.int64)
    z2 = np.zeros(2, dtype=np.int64)
    best_first_next(state, hkey, hidx, z2.copy(), z2.copy(), z2.copy(), compact, 2, u,
                    np.zeros((1, 2)), np.array([[1.0, 0.0, 0.0]]), np.array([0.0, 0.01]),
                    np.zeros(3), axis, 0.9, e1, e2, lo, 0.02, 3, 3, start, u, np.ones(2), 0.015,
                    0.004, -1.0)
    bucket_sort(q, lo, 0.02, 3, 3)
    max_plane_excess(verts, nrm, off)
    rasterize_depth(tri + np.array([0.0, 0.0, 2.0]), 8, 6, 4.0, 0.01)
