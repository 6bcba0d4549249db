"""Compiled inner loops of the Sec. III-B solver (the rate of the labels).

The same equations as ``model`` (Eqs. 3-5 and the residual Jacobian of Eq. 1), written as
explicit loops over contacts and compiled with numba (``@njit``): the solver calls them tens of
thousands of times per object on a handful of contacts (N ~ 2-12), where numpy's per-call
overhead (einsum dispatch, temporaries, ``np.where`` on (B, N, 3, 3) arrays) costs more than the
arithmetic. Nothing here is a new model, and this module imports nothing of the project: the
numpy formulation stays beside the model (``model.contact_forces_reference``,
``solver.polish_eval_numpy``; ``SolverOptions(reference=True)`` runs the solver on it), and
``test/test_optimizer_kernels.py`` checks every kernel against it on random and on degenerate
inputs.

Why numba and not a C extension: it compiles these few loops from Python source at first use
(cached on disk, ``cache=True``), needs no compiler on the user's machine, and is the field's
well-kept JIT for numpy code; the contact law stays readable next to its equations.

Kernels
-------
``contact_forces``: f_i and df_i/dd_i of Eqs. (3a)-(5) for a batch (B, N, 3) of displacements
    (contacts with gaps g_i: the law of the spring deformation e_i = d_i - g_i n_i).
``polish_eval``: everything SLSQP needs at one point z of ``solver.polish_slsqp`` (objective,
    residual rows, torques and their derivatives in z), one call instead of ~30 numpy calls.
"""

from __future__ import annotations

import os

import numpy as np

# numba's on-disk cache of the compiled kernels: ~/.cache/tmd_torque/numba unless the user set
# NUMBA_CACHE_DIR (not next to this file, which may be a read-only install)
os.environ.setdefault("NUMBA_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache",
                                                      "tmd_torque", "numba"))

import numba  # noqa: E402

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@numba.njit(**_JIT)
def contact_forces(d, n, gap, mu, k, want_jac):
    """Eqs. (3a)-(5) for d (B, N, 3) m; n (N, 3) outward normals; gap (N,) m; mu (N,); k N/m.

    Returns f (B, N, 3) N, in_contact (B, N), sliding (B, N), delta (B, N) m and, if
    ``want_jac``, df/dd (B, N, 3, 3) N/m (else an empty (0, 0, 3, 3) array). With the spring
    deformation e = d - g n (e = d exactly where g = 0; Eq. 3a):
        delta = n . e, d_t = e - delta n, t = |d_t|
        stick (delta > 0, t <= mu delta): f = -k e,                    df/dd = -k I
        slide (delta > 0, t >  mu delta): f = -k (delta n + mu delta u), u = d_t / t,
                                           df/dd = -k [n n^T + mu (u n^T + delta/t (P - u u^T))]
        open  (delta <= 0):               f = 0,                       df/dd = 0
    with P = I - n n^T.
    """
    n_b, n_c = d.shape[0], d.shape[1]
    f = np.zeros((n_b, n_c, 3))
    in_contact = np.zeros((n_b, n_c), dtype=np.bool_)
    sliding = np.zeros((n_b, n_c), dtype=np.bool_)
    delta_out = np.zeros((n_b, n_c))
    if want_jac:
        jac = np.zeros((n_b, n_c, 3, 3))
    else:
        jac = np.zeros((0, 0, 3, 3))
    dt = np.empty(3)
    u = np.empty(3)
    for b in range(n_b):
        for i in range(n_c):
            n0, n1, n2 = n[i, 0], n[i, 1], n[i, 2]
            d0, d1, d2 = d[b, i, 0], d[b, i, 1], d[b, i, 2]
            g = gap[i]
            if g != 0.0:  # e = d - g n (Eq. 3a); untouched without a gap, bit for bit
                d0 = d0 - g * n0
                d1 = d1 - g * n1
                d2 = d2 - g * n2
            # (x0 y0 + x2 y2) + x1 y1: the order numpy's einsum sums three products in on
            # x86-64 (measured), so that this kernel and the numpy formulation agree to the bit
            delta = (d0 * n0 + d2 * n2) + d1 * n1
            delta_out[b, i] = delta
            if not delta > 0.0:
                continue
            in_contact[b, i] = True
            dt[0] = d0 - delta * n0
            dt[1] = d1 - delta * n1
            dt[2] = d2 - delta * n2
            t = np.sqrt((dt[0] * dt[0] + dt[2] * dt[2]) + dt[1] * dt[1])
            m = mu[i]
            if t <= m * delta:
                f[b, i, 0] = -k * d0
                f[b, i, 1] = -k * d1
                f[b, i, 2] = -k * d2
                if want_jac:
                    for a in range(3):
                        jac[b, i, a, a] = -k
                continue
            sliding[b, i] = True
            for a in range(3):
                u[a] = dt[a] / t
            md = m * delta
            f[b, i, 0] = -k * (delta * n0 + md * u[0])
            f[b, i, 1] = -k * (delta * n1 + md * u[1])
            f[b, i, 2] = -k * (delta * n2 + md * u[2])
            if want_jac:
                sc = delta / t
                for a in range(3):
                    na = n[i, a]
                    for c in range(3):
                        nc = n[i, c]
                        p_ac = (1.0 if a == c else 0.0) - na * nc
                        jac[b, i, a, c] = -k * (na * nc + m * (u[a] * nc + sc * (p_ac
                                                                               - u[a] * u[c])))
    return f, in_contact, sliding, delta_out, jac


@numba.njit(**_JIT)
def polish_eval(v, a_mat, n, gap, mu, k, j_hand, kp, g_mat, s, wrench, w_scale, conv,
                tau_objective):
    """One point of ``solver.polish_slsqp`` (its docstring has the problem).

    v = z conv = [dq; dx / s] (n_v,); d = A v (Eq. 3 with the scaled dx); f, df/dd from Eqs.
    (3a)-(5) with the gaps ``gap`` (m); df/dz = (df/dd) A conv. Returns
    (obj, dobj, res, dres, tau, dtau):
        tau = J^T f + K_p dq,  res = s (w + G f) / W,  obj = |tau|^2 / W^2 (or |f|^2 / W^2)
    and their derivatives in z, W = ``w_scale``; ``kp`` (L,) the joint stiffness K_p of Eq.
    (2a) (N m/rad), or an empty array for none (then tau = J^T f, Eq. 2, bit for bit).
    """
    n_c = n.shape[0]
    n_v = v.shape[0]
    d = (a_mat @ v).reshape(1, n_c, 3)
    f3, _ic, _sl, _de, jac = contact_forces(d, n, gap, mu, k, True)
    f = f3.reshape(3 * n_c)
    dfdz = np.zeros((3 * n_c, n_v))
    for i in range(n_c):
        for a in range(3):
            row = 3 * i + a
            for e in range(n_v):
                acc = 0.0
                for c in range(3):
                    acc += jac[0, i, a, c] * a_mat[3 * i + c, e]
                dfdz[row, e] = acc * conv
    # the operations and their order as in numpy's formulation (BLAS for the products), so that
    # both give the same numbers
    jt = j_hand.T
    tau = jt @ f
    dtau = jt @ dfdz
    if kp.shape[0] > 0:  # K_p dq (Eq. 2a): dq = v[:L], d dq / dz = conv
        for j in range(kp.shape[0]):
            tau[j] += kp[j] * v[j]
            dtau[j, j] += kp[j] * conv
    gf = g_mat @ f
    res = np.empty(6)
    for a in range(6):
        res[a] = s[a] * (wrench[a] + gf[a]) / w_scale
    dres = g_mat @ dfdz
    for a in range(6):
        for e in range(n_v):
            dres[a, e] = s[a] * dres[a, e] / w_scale
    w2 = w_scale * w_scale
    if tau_objective:
        obj = np.dot(tau, tau)
        dobj = (2.0 * tau) @ dtau
    else:
        obj = np.dot(f, f)
        dobj = (2.0 * f) @ dfdz
    return obj / w2, dobj / w2, res, dres, tau, dtau

