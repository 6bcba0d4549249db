"""Contact features phi(o, q): the SDF as seen from the hand's potential contact points.

A deterministic function of two inputs the network already has (the grid o and the joint angles
q of Eq. (7)), fed to the head beside the encoder's features (``model.NetConfig.contact_dim``):

    p_i(q), i = 1..P       the potential contact points of Fig. 2 (``hand.contact_points``,
                           P = 1027) placed in the hand frame by forward kinematics (Pinocchio)
    d_i   = o(p_i)         trilinear interpolation of the grid, o = d / truncation in [-1, 1]
    n_i   = grad o(p_i) / ||grad o(p_i)||
                           the object's outward normal at the point's nearest surface (hand
                           frame), central differences of the interpolated field with a step of
                           one voxel; 0 where the field is flat (saturated, far from the object)
    w_i   = clip(1 - max(d_i, 0) T / delta, 0, 1)
                           proximity: 1 on or inside the surface, 0 beyond delta = 10 mm
    phi_i = [d_i, w_i, w_i n_i]   (5 numbers per point; points outside the grid: [1, 0, 0, 0, 0])

and per link l of the L = 13 links that carry points (palm, 4 x 3 phalanges), with
W_l = sum_{i in l} w_i and the contact Jacobian J_i = d p_i / d q_12 (3 x 12, Eq. (J), coupling
folded in; ``HandKinematics.contact_jacobian``):

    psi_l = [log(1 + W_l),
             sum_i w_i J_i^T (-n_i) / (max(W_l, 1) ell),     the joint torques (per unit force)
                                                             of pressing the link onto the
                                                             surface there, ell = 0.1 m
             sum_i w_i (p_i - c) / (max(W_l, 1) r),          where (grid centre c, r = 0.12 m)
             sum_i w_i n_i / max(W_l, 1)]                    and with what normal
                                  (19 numbers per link)

and per link the Jacobian at its contact centroid c_l = sum_i w_i p_i / W_l, gated:

    J_l = min(W_l, 1) J(c_l) / ell        (3 x 12; 0 for a link with W_l = 0)

(``model.Head`` with ``force_head`` maps forces f_l it predicts through them: tau = sum_l
J_l^T f_l, the statics of the grasp).

phi = [phi_1 .. phi_P, psi_1 .. psi_L, J_1 .. J_L], 5 P + 19 L + 36 L = 5850 numbers
(``N_CONTACT``); the last 36 L are ``jacobian_block``.

Why: the minimal torques are set by where the links touch the object and with what normal (the
contacts, Sec. III-A: points closer than 1 mm to the surface), i.e. by the SDF AT the finger
links. The paper's network must find that product of "where is the surface" (the grid, through a
global 512-feature code that does not know q) and "where are the links" (q, through the head's
MLP, which would have to learn the hand's forward kinematics) from data; phi hands it over
directly. It adds no information the network did not have: phi is computed from o and q alone,
the same way in training (from the stored grids, ``features_for_grids``) and on the robot (from
the voxelizer's grid, ``ContactFeaturizer``), so exact and observed SDFs are treated alike.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.perception.sdf_grid import DEFAULT_GRID, GridSpec

#: numbers per potential contact point (module docstring)
N_PER_POINT = 5
#: proximity range delta (m) of w_i
PROXIMITY_M = 0.010
#: numbers per link of psi_l, and its length / position scales ell, r (m) (module docstring)
N_PER_LINK = 19
LEVER_SCALE_M = 0.1
POSITION_SCALE_M = 0.12
#: numbers per link of the Jacobian block
N_JAC_PER_LINK = 36
#: the layout of phi, the one place it is written (``model`` and the runtimes import it; a test
#: checks the counts against the hand's point set): P potential contact points, L links that
#: carry them (palm + 4 x 3 phalanges), the per-point part first, the link Jacobians last
N_POINTS = 1027
N_LINKS = 13
N_PER_POINT_ALL = N_PER_POINT * N_POINTS
N_CONTACT = N_PER_POINT_ALL + (N_PER_LINK + N_JAC_PER_LINK) * N_LINKS
JAC_START = N_CONTACT - N_JAC_PER_LINK * N_LINKS


def _corner_weights(u: np.ndarray, shape) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (N, 8) of the eight cell corners of voxel coordinates u (N, 3), each
    clamped to [0, n - 1] (``map_coordinates``' mode 'nearest'), and their trilinear weights."""
    n = np.asarray(shape)
    u = np.clip(u, 0.0, n - 1.0)
    i0 = np.minimum(u.astype(np.int64), n - 2)          # floor: u >= 0 after the clip
    t = u - i0
    sx, sy = n[1] * n[2], n[2]
    corners = np.array([dx * sx + dy * sy + dz for dx in (0, 1) for dy in (0, 1)
                        for dz in (0, 1)])
    idx = (i0 @ np.array([sx, sy, 1]))[:, None] + corners
    tx, ty, tz = t[:, 0:1], t[:, 1:2], t[:, 2:3]
    wx = np.concatenate([1.0 - tx, tx], axis=1)
    wy = np.concatenate([1.0 - ty, ty], axis=1)
    wz = np.concatenate([1.0 - tz, tz], axis=1)
    w = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(-1, 8)
    return idx, w


def trilinear(grid: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Trilinear interpolation of ``grid`` (nx, ny, nz) or of a stack of fields (nx, ny, nz,
    K) at voxel coordinates u (N, 3), each clamped to [0, n - 1]: the values of
    ``scipy.ndimage.map_coordinates(grid, u.T, order=1, mode='nearest')`` (a test checks it).
    The numpy reference of the compiled per-step pass (``contact_kernels``), which does the
    same arithmetic per point."""
    idx, w = _corner_weights(u, grid.shape[:3])
    k = grid.shape[3] if grid.ndim == 4 else 1
    vals = grid.reshape(-1, k)[idx]                                  # (N, 8, K)
    out = np.einsum("nc,nck->nk", w, vals)
    return out if grid.ndim == 4 else out[:, 0]


def field_of(grid_n: np.ndarray, spec: GridSpec = DEFAULT_GRID) -> np.ndarray:
    """(nx, ny, nz, 4) float32 [o, D_x o, D_y o, D_z o] of a normalised grid, with the central
    difference D_k o[i] = (o[min(i + 1, n - 1)] - o[max(i - 1, 0)]) / 2 (per voxel).

    Trilinear interpolation is linear in the grid values and a shift by one voxel only shifts
    the corner indices, so trilinear(D_k o, u) = (o~(u + e_k) - o~(u - e_k)) / 2 with o~ the
    interpolated field and clamped coordinates: the normal's central difference of the module
    docstring, from ONE gather per point (a test checks it against the six samples)."""
    g = np.asarray(grid_n, dtype=np.float32)
    if g.shape != spec.shape:
        raise ValueError(f"grid must have shape {spec.shape}, got {g.shape}")
    out = np.empty(g.shape + (4,), np.float32)
    out[..., 0] = g
    pad = np.pad(g, 1, mode="edge")
    c = (slice(1, -1),) * 3
    for k in range(3):
        hi, lo = list(c), list(c)
        hi[k], lo[k] = slice(2, None), slice(None, -2)
        out[..., 1 + k] = 0.5 * (pad[tuple(hi)] - pad[tuple(lo)])
    return out


def sample_field(field: np.ndarray, p_hand_m: np.ndarray, spec: GridSpec = DEFAULT_GRID
                 ) -> np.ndarray:
    """(P, 5) phi of points ``p_hand_m`` (P, 3) in a grid's ``field_of`` (module docstring)."""
    p = np.asarray(p_hand_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be (P, 3), got {p.shape}")
    u = (p - spec.origin_m) / spec.resolution_m                      # (P, 3) voxel coords
    hi = np.asarray(spec.shape, dtype=float) - 1.0
    inside = np.all((u >= 0.0) & (u <= hi), axis=1)
    v = trilinear(field, u)                                          # (P, 4)
    d, grad = v[:, 0], v[:, 1:]
    w = np.clip(1.0 - np.maximum(d, 0.0) * spec.truncation_m / PROXIMITY_M, 0.0, 1.0)
    w[~inside] = 0.0
    norm = np.linalg.norm(grad, axis=1)
    n = np.where((norm > 1e-6)[:, None], grad / np.maximum(norm, 1e-12)[:, None], 0.0)
    out = np.concatenate([d[:, None], w[:, None], w[:, None] * n], axis=1)
    out[~inside] = (1.0, 0.0, 0.0, 0.0, 0.0)
    return out.astype(np.float32)


def sample_points(grid_n: np.ndarray, p_hand_m: np.ndarray, spec: GridSpec = DEFAULT_GRID
                  ) -> np.ndarray:
    """(P, 5) phi of points ``p_hand_m`` (P, 3) in the normalised grid ``grid_n`` (48^3, d/T):
    ``sample_field(field_of(grid_n), ...)``."""
    return sample_field(field_of(grid_n, spec), p_hand_m, spec)


class ContactFeaturizer:
    """phi(o, q) (module docstring): ``bind(grid_n)`` once per grid (keeps a copy), then
    ``features(q12)`` -> (dim,) per step; ``__call__(grid_n, q12)`` does both.

    Holds one ``HandKinematics`` (Pinocchio data), so one instance per thread."""

    def __init__(self, spec: GridSpec = DEFAULT_GRID):
        from tmd_torque.hand.kinematics import HandKinematics

        self.spec = spec
        self.kin = HandKinematics()
        cp = self.kin.contact_points
        self.n_points = len(cp)
        self.n_links = len(cp.link_names)
        self._link_index = cp.link_index
        self._centre = np.asarray(spec.centre_hand_m)
        self._grid: np.ndarray | None = None
        from tmd_torque.network.contact_kernels import (
            link_features_kernel,
            points_and_sums_kernel,
        )

        self._kernel = points_and_sums_kernel
        self._link_kernel = link_features_kernel
        self._origin = np.asarray(spec.origin_m, dtype=np.float64)
        self._p_link = np.ascontiguousarray(cp.p_link_m, dtype=np.float64)
        # compile (or load from numba's cache) now, not in the first control step
        self.bind(np.ones(spec.shape, np.float32))
        self.features(np.zeros(12))
        self._grid = None

    @property
    def dim(self) -> int:
        return N_PER_POINT * self.n_points + (N_PER_LINK + N_JAC_PER_LINK) * self.n_links

    @staticmethod
    def _check_q(q12) -> np.ndarray:
        q = np.asarray(q12, dtype=np.float64)
        if q.shape != (12,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be 12 finite joint angles, got shape {q.shape}")
        return q

    def bind(self, grid_n: np.ndarray) -> None:
        """Keep (a copy of) a new grid; ``features`` reads its values and, at the near points,
        its central differences (``field_of``) from it."""
        g = np.array(grid_n, dtype=np.float32, order="C", copy=True)
        if g.shape != self.spec.shape:
            raise ValueError(f"grid must have shape {self.spec.shape}, got {g.shape}")
        self._grid = g

    def __call__(self, grid_n: np.ndarray, q12) -> np.ndarray:
        self._check_q(q12)
        self.bind(grid_n)
        return self.features(q12)

    def features(self, q12) -> np.ndarray:
        """phi (dim,) float32 at q for the bound grid."""
        if self._grid is None:
            raise RuntimeError("ContactFeaturizer.features before bind")
        q = self._check_q(q12)
        R, t, J6 = self.kin.contact_link_jacobians(q)               # one Pinocchio pass
        # compiled (contact_kernels): the points by Eq. (FK), their phi_i (= sample_field) and
        # the per-link sums of w, w p, w n and w (p - p_l) x n
        per, sums = self._kernel(self._grid, np.ascontiguousarray(R),
                                    np.ascontiguousarray(t), self._link_index, self._p_link,
                                    self._origin, 1.0 / self.spec.resolution_m,
                                    self.spec.truncation_m / PROXIMITY_M)
        psi, jac = self._link_kernel(sums, np.ascontiguousarray(t), np.ascontiguousarray(J6),
                                     self._centre, LEVER_SCALE_M, POSITION_SCALE_M)
        return np.concatenate([per.reshape(-1), psi.reshape(-1).astype(np.float32),
                               jac.reshape(-1).astype(np.float32)])


def jacobian_block(phi):
    """The (..., L, 3, 12) gated link Jacobians J_l at the end of phi (module docstring; the
    same slice as ``model.Head``'s force head)."""
    return phi[..., JAC_START:].reshape(*phi.shape[:-1], N_LINKS, 3, 12)


def features_for_grids(codes: np.ndarray, q12: np.ndarray, *, progress: bool = False
                       ) -> np.ndarray:
    """(G, N_CONTACT) float16 phi of G stored grids (uint8 codes, ``training.grids_to_tensor``'s
    encoding o = code / 127.5 - 1) at their grasps' joint angles q12 (G, 12)."""
    from tqdm import tqdm

    codes = np.asarray(codes)
    q12 = np.asarray(q12, dtype=np.float64)
    if codes.ndim != 4 or q12.shape != (len(codes), 12):
        raise ValueError(f"need (G, 48, 48, 48) codes and (G, 12) q, got {codes.shape}, "
                         f"{q12.shape}")
    f = ContactFeaturizer()
    out = np.empty((len(codes), f.dim), np.float16)
    for k in tqdm(range(len(codes)), desc="contact features", disable=not progress,
                  mininterval=5.0):
        grid = codes[k].astype(np.float32) / 127.5 - 1.0
        out[k] = f(grid, q12[k])
    return out
