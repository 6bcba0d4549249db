"""Compiled parts of the contact features (``contact_features``), per control step: the pass
over the points (``points_and_sums_kernel``: forward kinematics of the points, ``sample_field``
of ``field_of(grid)`` at each, read from the grid itself, with the central differences only
at the near points, and the per-link sums) and the per-link block (``link_features_kernel``).
Nothing is precomputed per grid (a precomputed field cost 0.3 ms of each new grid).

In numpy the per-step part is ~30 array operations on ~1000 points, 0.3-0.4 ms of interpreter
and allocation overhead per control step; these loops do the same arithmetic in one pass each.
Same numbers up to float rounding of the sums' order (test_contact_features compares them with
the numpy versions and with loops). numba as in
``tmd_torque.optimizer.kernels`` (same on-disk cache location), imported only when a network
with contact features is loaded.
"""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache",
                                                      "tmd_torque", "numba"))

import numba  # noqa: E402


@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _d(g, i, j, k, axis):  # pragma: no cover - compiled
    """The central difference D_axis o at voxel (i, j, k) (``contact_features.field_of``:
    (o[min(i + 1, n - 1)] - o[max(i - 1, 0)]) / 2 in float32)."""
    n = g.shape[axis]
    if axis == 0:
        return np.float32(0.5) * (g[min(i + 1, n - 1), j, k] - g[max(i - 1, 0), j, k])
    if axis == 1:
        return np.float32(0.5) * (g[i, min(j + 1, n - 1), k] - g[i, max(j - 1, 0), k])
    return np.float32(0.5) * (g[i, j, min(k + 1, n - 1)] - g[i, j, max(k - 1, 0)])


@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def _sample_one(g, u0, u1, u2, trunc_over_delta, out, i):  # pragma: no cover - compiled
    """``sample_field(field_of(g), p)`` for one point at grid coordinates u, from the grid g
    itself: the value by trilinear interpolation; only where the proximity w > 0 (the normal
    is multiplied by w) the central differences at the cell's 8 corners, interpolated with the
    same weights in the same order, so the numbers equal those of the precomputed field."""
    nx, ny, nz = g.shape[0], g.shape[1], g.shape[2]
    if (u0 < 0.0 or u0 > nx - 1.0 or u1 < 0.0 or u1 > ny - 1.0 or u2 < 0.0
            or u2 > nz - 1.0):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3], out[i, 4] = 1.0, 0.0, 0.0, 0.0, 0.0
        return
    j0, j1, j2 = min(int(u0), nx - 2), min(int(u1), ny - 2), min(int(u2), nz - 2)
    c0, c1, c2 = u0 - j0, u1 - j1, u2 - j2
    a0 = 0.0
    for dx in range(2):
        wx = c0 if dx else 1.0 - c0
        for dy in range(2):
            wy = c1 if dy else 1.0 - c1
            for dz in range(2):
                a0 += wx * wy * (c2 if dz else 1.0 - c2) * g[j0 + dx, j1 + dy, j2 + dz]
    prox = min(max(1.0 - max(a0, 0.0) * trunc_over_delta, 0.0), 1.0)
    out[i, 0], out[i, 1] = a0, prox
    if prox <= 0.0:
        out[i, 2], out[i, 3], out[i, 4] = 0.0, 0.0, 0.0
        return
    a1 = a2 = a3 = 0.0
    for dx in range(2):
        wx = c0 if dx else 1.0 - c0
        for dy in range(2):
            wy = c1 if dy else 1.0 - c1
            for dz in range(2):
                w = wx * wy * (c2 if dz else 1.0 - c2)
                x, y, z = j0 + dx, j1 + dy, j2 + dz
                a1 += w * _d(g, x, y, z, 0)
                a2 += w * _d(g, x, y, z, 1)
                a3 += w * _d(g, x, y, z, 2)
    norm = np.sqrt(a1 * a1 + a2 * a2 + a3 * a3)
    s = prox / norm if norm > 1e-6 else 0.0
    out[i, 2], out[i, 3], out[i, 4] = s * a1, s * a2, s * a3


@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def points_and_sums_kernel(g, R, t, link_index, p_link, origin, inv_res,
                           trunc_over_delta):  # pragma: no cover - compiled
    """The per-point part of ``ContactFeaturizer.features`` in one pass over the P points of
    the grid g: p_i = R_l p_link_i + t_l (Eq. (FK), l = link_index[i]), phi_i =
    sample_field(field_of(g)) at p_i (``_sample_one``), and
    per link the sums [sum w, sum w p (3), sum w n (3), sum w (p - t_l) x n (3)] -> (P, 5)
    float32, (L, 10) float64."""
    P, L = p_link.shape[0], R.shape[0]
    out = np.empty((P, 5), np.float32)
    sums = np.zeros((L, 10))
    for i in range(P):
        lk = link_index[i]
        x0 = R[lk, 0, 0] * p_link[i, 0] + R[lk, 0, 1] * p_link[i, 1] + R[lk, 0, 2] * p_link[i, 2]
        x1 = R[lk, 1, 0] * p_link[i, 0] + R[lk, 1, 1] * p_link[i, 1] + R[lk, 1, 2] * p_link[i, 2]
        x2 = R[lk, 2, 0] * p_link[i, 0] + R[lk, 2, 1] * p_link[i, 1] + R[lk, 2, 2] * p_link[i, 2]
        p0, p1, p2 = x0 + t[lk, 0], x1 + t[lk, 1], x2 + t[lk, 2]
        _sample_one(g, (p0 - origin[0]) * inv_res, (p1 - origin[1]) * inv_res,
                    (p2 - origin[2]) * inv_res, trunc_over_delta, out, i)
        w = np.float64(out[i, 1])
        if w > 0.0:
            n0, n1, n2 = np.float64(out[i, 2]), np.float64(out[i, 3]), np.float64(out[i, 4])
            r0, r1, r2 = p0 - t[lk, 0], p1 - t[lk, 1], p2 - t[lk, 2]
            sums[lk, 0] += w
            sums[lk, 1] += w * p0
            sums[lk, 2] += w * p1
            sums[lk, 3] += w * p2
            sums[lk, 4] += n0
            sums[lk, 5] += n1
            sums[lk, 6] += n2
            sums[lk, 7] += r1 * n2 - r2 * n1
            sums[lk, 8] += r2 * n0 - r0 * n2
            sums[lk, 9] += r0 * n1 - r1 * n0
    return out, sums


@numba.njit(cache=True, nogil=True, fastmath=False, error_model="numpy")
def link_features_kernel(sums, t, J6, centre, lever_m, position_m):  # pragma: no cover
    """psi (L, 19) and the gated link Jacobians (L, 3, 12) of ``ContactFeaturizer.features``
    from the per-link sums of ``points_and_sums_kernel`` and the link frames' origins t (L, 3)
    and Jacobians J6 (L, 6, 12) (linear rows first): psi_l = [log(1 + W), -(Jv^T S_n + Jw^T
    S_m) / (max(W, 1) ell), (S_p - W c) / (max(W, 1) r), S_n / max(W, 1)], J_l = min(W, 1)
    (Jv - [c_l - t_l]x Jw) / ell with c_l = S_p / W (0 where W = 0)."""
    L = sums.shape[0]
    psi = np.zeros((L, 19))
    jac = np.zeros((L, 3, 12))
    for lk in range(L):
        W = sums[lk, 0]
        den = max(W, 1.0)
        psi[lk, 0] = np.log1p(W)
        for j in range(12):
            acc = 0.0
            for k in range(3):
                acc += J6[lk, k, j] * sums[lk, 4 + k] + J6[lk, 3 + k, j] * sums[lk, 7 + k]
            psi[lk, 1 + j] = -acc / (den * lever_m)
        for k in range(3):
            psi[lk, 13 + k] = (sums[lk, 1 + k] - W * centre[k]) / (den * position_m)
            psi[lk, 16 + k] = sums[lk, 4 + k] / den
        if W > 0.0:
            r0 = sums[lk, 1] / W - t[lk, 0]
            r1 = sums[lk, 2] / W - t[lk, 1]
            r2 = sums[lk, 3] / W - t[lk, 2]
            g = min(W, 1.0) / lever_m
            for j in range(12):
                w0, w1, w2 = J6[lk, 3, j], J6[lk, 4, j], J6[lk, 5, j]
                # J = Jv - [r]x Jw, [r]x w = r x w
                jac[lk, 0, j] = g * (J6[lk, 0, j] - (r1 * w2 - r2 * w1))
                jac[lk, 1, j] = g * (J6[lk, 1, j] - (r2 * w0 - r0 * w2))
                jac[lk, 2, j] = g * (J6[lk, 2, j] - (r0 * w1 - r1 * w0))
    return psi, jac
