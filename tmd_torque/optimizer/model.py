"""Elastic hand-object contact model of the paper, Sec. III-A, Eqs. (1)-(6), with contact gaps
and (optionally) the joint stiffness of the impedance controller.

Problem. A grasp has N point contacts i with position p_i and OUTWARD object surface normal n_i
(hand frame). The hand exerts the force f_i on the object at p_i. With the grasp matrix
G = [G_1 ... G_N] (6 x 3N), G_i = [I_3; [r_i]x], r_i = p_i - c (c the object's centre of mass),
the object is in static equilibrium under the external wrench w (about c, hand frame) iff

    w = -G f                                                                            (1)

and the joint torques that hold the contact forces are

    tau = J^T f,                                                                        (2)

J (3N x L) being the contact Jacobian (linear velocity of the hand's contact points with respect to
the L actuated joint velocities).

Joint stiffness (``GraspProblem.joint_stiffness_nm_per_rad``, K_p = diag(k_p), N m/rad; None:
the paper's model, Eq. 2). The hand applies a commanded torque tau_c through its joint impedance
controller, q_d = tau_c / k_p + q_m (Eq. 8 of ``control.impedance``, q_m the joint angles of the
grasp, when the torques are applied). In the static equilibrium the joints sit at q_m + dq, so
the motors exert k_p (q_d - q) = tau_c - K_p dq, and that torque balances the contacts:
tau_c - K_p dq = J^T f. The torque to COMMAND is therefore

    tau_c = J^T f + K_p dq,                                                             (2a)

and with joint stiffness the objective (6) and the torque limits apply to tau_c (``tau`` below
means tau_c where K_p is set). A joint displacement now costs torque: closing a gap g with a
lever r costs about k_p g / r. Without K_p the displacements dq are free (Eq. 2).

Springs at the contacts. Small displacements of the object dx = [dv; dw] (m, rad; a twist about c)
and of the joints dq (rad) load the contact springs with

    d = G^T dx - J dq,       d_i = (dv + dw x r_i) - J_i dq,                            (3)

i.e. d_i is the displacement of the OBJECT's material point at contact i minus that of the HAND's
point: the relative displacement of the object against the finger.

Gaps. Contact i may start OPEN, its hand point a distance g_i >= 0 (m) outside the object along
n_i (``GraspProblem.gap_m``; g_i = 0: touching, the paper's model). The spring engages only once
the solution closes the gap; its deformation is

    e_i = d_i - g_i n_i,     delta_i = n_i . e_i = n_i . d_i - g_i,     e_t,i = d_t,i    (3a)

(n_i unit; the tangential part is that of d_i: the gap is closed along the normal).

Sign convention (the paper leaves it implicit; this is the one used everywhere here):

* the penetration of contact i is delta_i (m, Eq. 3a). With n_i outward, delta_i > 0 means the
  finger point has moved INTO the object by more than its gap (e.g. dx = 0, g_i = 0,
  J_i dq = -s n_i, s > 0 gives delta_i = s);
* the spring acts on the object as a restoring force, f_i = -k e_i while sticking, so a pushing
  finger produces a force on the object along -n_i with magnitude f_n,i = k delta_i      (4)
  and a contact with delta_i <= 0 (finger pulled away, or gap not closed) carries no force at
  all (not sticky);
* with d_t,i = d_i - (n_i . d_i) n_i the tangential spring displacement, the tangential force is
  f_t,i = -k d_t,i while ||d_t,i|| <= mu delta_i (sticking) and otherwise slides on the Coulomb
  cone, f_t,i = -k mu delta_i d_t,i / ||d_t,i||, so that ||f_t,i|| <= mu f_n,i always.     (5)

That is, f_i(d_i) = f0_i(d_i - g_i n_i) with f0_i the gap-free law: continuous in d_i AND in g_i
(a gap closing to zero moves the force continuously to that of a touching contact), which is
what makes labels of contacts "within a window, with their gaps" a continuous function of the
grasp (``grasps.contacts``).

Homogeneity. f0 is positively homogeneous of degree one, f0(s e) = s f0(e) for s > 0, so with
the gaps scaled too, (s dq, s dx) holds s w against gaps s g with forces s f:

    solve(w, tau_lim, g) = W solve(w / W, tau_lim / W, g / W).                          (5a)

K_p dq is linear in dq, so Eq. (5a) holds with joint stiffness too. Without gaps (g = 0) and
without K_p the optimal torques therefore do not depend on k (only dq and dx scale with 1/k)
and, without active torque limits, scale linearly with the wrench magnitude. With gaps
they do depend on k: a gap g_i corresponds to a force scale k g_i, the force one would need to
close it by deforming another spring of the same link. The project plans with
``DEFAULT_K_N_PER_M`` = 1000 N/m, the fingertip compliance of silicone tips and of the
simulation: MuJoCo's soft hand-object contacts of the closed grasps of the benchmark set carry
a median 0.41 N at a median depth of 0.54 mm (normal force / depth: median 740 N/m;
docs/GROUND_TRUTH.md section 11), i.e. about 1 mm per N. With K_p the optimal torques depend
on k even without gaps: a contact's spring and the joint's spring are in series, and the K_p dq
of Eq. (2a) holding a force f_i at lever r is about k_p f_i / (k r^2).

Lower bound. The rigid optimum min ||J^T f|| (``convex.solve_convex``) bounds ||J^T f|| of
every elastic solution, but NOT ||tau_c|| of Eq. (2a): K_p dq may cancel part of J^T f (a
joint that the object pushes open, dq against J^T f, is held by the controller's spring as well
as by the command). With joint stiffness the solver therefore never reports a solution as
certified optimal, and the rigid F_g^max only bounds the F_g^max search, not the grasp.

Bounded displacements (``GraspProblem.displacement_bounds``, a ``DisplacementBounds``; None:
the paper's free (dq, dx)). Eqs. (1)-(6) leave the displacements free, so with gaps a plan may
close any gap by moving joints and object far outside the small-displacement model of Eq. (3)
(a gap then costs nothing). With bounds the solution must also satisfy the box

    |dq_j| <= dq_max_j,   |dv_a| <= dv_max,   |dw_a| <= dw_max   (a = x, y, z),           (3b)

linear constraints on v = [dq; dx] that every subproblem carries (the mode SOCPs and the
rigid-match start as rows, SLSQP as variable bounds, the root finder's candidates as a
penalty, every verification as a check). Eq. (5a) holds with the bounds scaled too:
solve(w, tau_lim, g, b) = W solve(w / W, tau_lim / W, g / W, b / W). The rigid optimum stays
a lower bound (the box only shrinks the feasible set), so the certificate is unchanged.

Objective (6): sum_j tau_j^2; alternatives (sum_i ||f_i||^2) are selected by name, see
``OBJECTIVES``.

Everything is vectorised over a batch (population) of B candidates: dq (B, L), dx (B, 6).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

#: Default contact spring stiffness (N/m). Silicone fingertips of a few mm thickness (and the
#: simulation's soft contacts) deflect by about a millimetre under a newton; without gaps the
#: value only scales dq and dx, never the optimal torques (the force law is positively
#: homogeneous); with gaps it sets the force scale k g of a gap (module docstring, Eq. 5a).
DEFAULT_K_N_PER_M = 1000.0
#: Default friction coefficient: a conservative value below silicone on household objects
#: (0.6-1.0); the paper uses "a conservative friction coefficient that covers all our scenarios".
DEFAULT_MU = 0.5

#: Names of the wrench components, [fx fy fz tx ty tz] (N, N m), about the com, hand frame.
WRENCH_FORCE = slice(0, 3)
WRENCH_TORQUE = slice(3, 6)


def _finite_array(name: str, value, shape: tuple) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    arr.setflags(write=False)
    return arr


def validate_joint_stiffness(value, n_joints: int) -> np.ndarray | None:
    """K_p (N m/rad) as None or a read-only (L,) array: a scalar or (L,), finite and > 0, else a
    one-line ``ValueError``."""
    if value is None:
        return None
    try:
        arr = np.array(value, dtype=float, copy=True)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"joint_stiffness_nm_per_rad must be a number or an ({n_joints},) "
                         f"array, got {value!r}") from exc
    if arr.ndim == 0:
        arr = np.full(n_joints, float(arr))
    if arr.shape != (n_joints,):
        raise ValueError(f"joint_stiffness_nm_per_rad must be a scalar or have shape "
                         f"({n_joints},), got {arr.shape}")
    if not (np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
        raise ValueError(f"joint_stiffness_nm_per_rad must be finite and > 0, got {value!r}")
    arr.setflags(write=False)
    return arr


def skew(v: np.ndarray) -> np.ndarray:
    """[v]x for v (..., 3): the matrices with [v]x a = v x a, shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


@dataclass(frozen=True)
class DisplacementBounds:
    """The box (3b) on the displacements of a solution: |dq_j| <= dq_max_rad (rad, a scalar or
    (L,)), |dv_a| <= dv_max_m (m, the object's translation, each hand-frame axis) and
    |dw_a| <= dw_max_rad (rad, its rotation, each axis). Each is finite and > 0 or None (that
    part unbounded); a scalar dq_max_rad applies to every joint. Bad values raise a one-line
    ``ValueError``."""

    dq_max_rad: float | np.ndarray | None = None
    dv_max_m: float | None = None
    dw_max_rad: float | None = None

    def __post_init__(self):
        for name in ("dq_max_rad", "dv_max_m", "dw_max_rad"):
            val = getattr(self, name)
            if val is None:
                continue
            try:
                arr = np.array(val, dtype=float, copy=True)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name} must be a number, got {val!r}") from exc
            if name != "dq_max_rad" and arr.ndim != 0:
                raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
            if arr.ndim > 1:
                raise ValueError(f"{name} must be a scalar or (L,), got shape {arr.shape}")
            if not (arr.size and np.all(np.isfinite(arr)) and np.all(arr > 0.0)):
                raise ValueError(f"{name} must be finite and > 0, got {val!r}")
            if arr.ndim == 0:
                object.__setattr__(self, name, float(arr))
            else:
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    def scaled(self, factor: float) -> "DisplacementBounds":
        """The bounds times ``factor`` > 0 (the unit-load problem of Eq. 5a: factor 1 / W)."""
        f = float(factor)
        if not (np.isfinite(f) and f > 0.0):
            raise ValueError(f"factor must be finite and > 0, got {factor!r}")
        return DisplacementBounds(*(None if b is None else b * f
                                    for b in (self.dq_max_rad, self.dv_max_m, self.dw_max_rad)))

    def v_max(self, n_joints: int) -> np.ndarray:
        """(L + 6,) bound of |v| for v = [dq; dv; dw] (inf where unbounded)."""
        out = np.full(n_joints + 6, np.inf)
        if self.dq_max_rad is not None:
            dq = np.asarray(self.dq_max_rad, dtype=float)
            if dq.ndim == 1 and dq.shape != (n_joints,):
                raise ValueError(f"dq_max_rad must have shape ({n_joints},), got {dq.shape}")
            out[:n_joints] = dq
        if self.dv_max_m is not None:
            out[n_joints:n_joints + 3] = self.dv_max_m
        if self.dw_max_rad is not None:
            out[n_joints + 3:] = self.dw_max_rad
        return out


def _digest_update(h, name: str, value) -> None:
    """Feed ``value`` (None, a dataclass, or anything numpy holds as numbers) to the hash ``h``
    with its name and type: the bytes of ``GraspProblem.digest``."""
    from dataclasses import fields, is_dataclass

    if value is None:
        h.update(f"{name}:None;".encode())
    elif is_dataclass(value):
        h.update(f"{name}:{type(value).__name__}{{".encode())
        for f in fields(value):
            _digest_update(h, f.name, getattr(value, f.name))
        h.update(b"}")
    else:
        a = np.asarray(value)
        if a.dtype == object:
            raise TypeError(f"cannot digest the field {name} of type {type(value).__name__}")
        h.update(f"{name}:{type(value).__name__}:{a.dtype.str}:{a.shape};".encode())
        h.update(np.ascontiguousarray(a).tobytes())


@dataclass(frozen=True)
class GraspProblem:
    """One grasp, ROS- and hand-agnostic, everything in the hand frame (SI units).

    Attributes:
        p_contact_hand_m: (N, 3) contact positions (m).
        n_contact_hand: (N, 3) OUTWARD unit object surface normals at the contacts.
        J_hand: (3N, L) contact Jacobian, rows 3i..3i+2 the linear velocity (m/s) of the hand's
            point at contact i per actuated joint velocity (rad/s). L = 12 for the hand.
        com_hand_m: (3,) object centre of mass (m).
        tau_min_nm, tau_max_nm: (L,) joint torque limits (N m), tau_min < 0 < tau_max.
        k_n_per_m: contact spring stiffness k (N/m), > 0.
        mu: Coulomb friction coefficient(s), >= 0: one scalar for all contacts or one per
            contact, shape (N,) (e.g. silicone fingertips vs. hard links, see
            ``grasps.problem.problem_from_grasp``). ``mu_contacts`` is always the (N,) vector.
        gap_m: (N,) gap g_i >= 0 (m) of each contact (Eq. 3a): the distance the hand's point
            must move along -n_i before its spring engages; None (default): zeros, the paper's
            touching contacts (then every result is bit-identical to the gap-free model).
        joint_stiffness_nm_per_rad: K_p (N m/rad) of the joint impedance controller that
            applies the torques, a scalar or (L,), finite and > 0: the commanded torques are
            tau_c = J^T f + K_p dq (Eq. 2a). None (default): the paper's tau = J^T f (Eq. 2),
            bit for bit. Stored as None or a read-only (L,) array.
        displacement_bounds: the box (3b) on (dq, dx), a ``DisplacementBounds`` (at least one
            part set); None (default): free displacements, the paper's model bit for bit.

    N = 0 is allowed (the solver then reports status 'infeasible', reason 'no_contacts').
    Arrays are copied and made read-only; bad input raises ``ValueError``.
    """

    p_contact_hand_m: np.ndarray
    n_contact_hand: np.ndarray
    J_hand: np.ndarray
    com_hand_m: np.ndarray
    tau_min_nm: np.ndarray
    tau_max_nm: np.ndarray
    k_n_per_m: float = DEFAULT_K_N_PER_M
    mu: float | np.ndarray = DEFAULT_MU
    gap_m: np.ndarray | None = None
    joint_stiffness_nm_per_rad: float | np.ndarray | None = None
    displacement_bounds: DisplacementBounds | None = None

    def __post_init__(self):
        p = np.asarray(self.p_contact_hand_m, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"p_contact_hand_m must have shape (N, 3), got {p.shape}")
        n_c = p.shape[0]
        p = _finite_array("p_contact_hand_m", p, (n_c, 3))
        n = _finite_array("n_contact_hand", self.n_contact_hand, (n_c, 3))
        if n_c and np.any(np.abs(np.linalg.norm(n, axis=1) - 1.0) > 1e-6):
            raise ValueError("n_contact_hand must be unit vectors (|n| = 1 within 1e-6)")
        J = np.asarray(self.J_hand, dtype=float)
        if J.ndim != 2 or J.shape[0] != 3 * n_c or J.shape[1] < 1:
            raise ValueError(f"J_hand must have shape (3N, L) = ({3 * n_c}, L), got {J.shape}")
        n_j = J.shape[1]
        J = _finite_array("J_hand", J, (3 * n_c, n_j))
        com = _finite_array("com_hand_m", self.com_hand_m, (3,))
        lo = _finite_array("tau_min_nm", self.tau_min_nm, (n_j,))
        hi = _finite_array("tau_max_nm", self.tau_max_nm, (n_j,))
        if np.any(lo >= 0.0) or np.any(hi <= 0.0):
            raise ValueError("torque limits must satisfy tau_min_nm < 0 < tau_max_nm")
        k = float(self.k_n_per_m)
        if not (np.isfinite(k) and k > 0.0):
            raise ValueError(f"k_n_per_m must be finite and > 0, got {self.k_n_per_m}")
        try:
            mu_arr = np.array(self.mu, dtype=float, copy=True)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"mu must be a number or an (N,) array, got {self.mu!r}") from exc
        if mu_arr.ndim == 0:
            mu = float(mu_arr)
        elif mu_arr.shape == (n_c,):
            mu = mu_arr
            mu.setflags(write=False)
        else:
            raise ValueError(f"mu must be a scalar or have shape ({n_c},), got {mu_arr.shape}")
        if not (np.all(np.isfinite(mu_arr)) and np.all(mu_arr >= 0.0)):
            raise ValueError(f"mu must be finite and >= 0, got {self.mu}")
        if self.gap_m is None:
            gap = np.zeros(n_c)
            gap.setflags(write=False)
        else:
            try:
                gap_arr = np.asarray(self.gap_m, dtype=float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"gap_m must be an (N,) array of numbers, got {self.gap_m!r}"
                                 ) from exc
            if gap_arr.shape != (n_c,):
                raise ValueError(f"gap_m must have shape ({n_c},), got {gap_arr.shape}")
            if not (np.all(np.isfinite(gap_arr)) and np.all(gap_arr >= 0.0)):
                raise ValueError("gap_m must be finite and >= 0 (m)")
            gap = _finite_array("gap_m", gap_arr, (n_c,))
        kp = validate_joint_stiffness(self.joint_stiffness_nm_per_rad, n_j)
        bounds = self.displacement_bounds
        if bounds is not None:
            if not isinstance(bounds, DisplacementBounds):
                raise ValueError(f"displacement_bounds must be a DisplacementBounds or None, "
                                 f"got {bounds!r}")
            if not np.any(np.isfinite(bounds.v_max(n_j))):
                raise ValueError("displacement_bounds must bound dq, dv or dw (all are None)")
        for name, val in (("p_contact_hand_m", p), ("n_contact_hand", n), ("J_hand", J),
                          ("com_hand_m", com), ("tau_min_nm", lo), ("tau_max_nm", hi),
                          ("k_n_per_m", k), ("mu", mu), ("gap_m", gap),
                          ("joint_stiffness_nm_per_rad", kp)):
            object.__setattr__(self, name, val)

    def with_limits(self, tau_min_nm=None, tau_max_nm=None) -> "GraspProblem":
        """The same grasp with other torque limits (N m); both None: +-1e9 N m, i.e. none in
        effect."""
        if tau_min_nm is None and tau_max_nm is None:
            tau_max_nm = np.full(self.n_joints, 1e9)
            tau_min_nm = -tau_max_nm
        return replace(self, tau_min_nm=tau_min_nm, tau_max_nm=tau_max_nm)

    def with_gaps(self, gap_m) -> "GraspProblem":
        """The same grasp with other gaps (N,) (m), e.g. g / W for the unit-load problem of
        Eq. (5a)."""
        return replace(self, gap_m=gap_m)

    def with_joint_stiffness(self, k_p_nm_per_rad) -> "GraspProblem":
        """The same grasp with the joint stiffness K_p (N m/rad, scalar or (L,); None: the
        paper's model) of Eq. (2a)."""
        return replace(self, joint_stiffness_nm_per_rad=k_p_nm_per_rad)

    def with_displacement_bounds(self, bounds: DisplacementBounds | None) -> "GraspProblem":
        """The same grasp with the box (3b) ``bounds`` (None: free displacements)."""
        return replace(self, displacement_bounds=bounds)

    @property
    def has_displacement_bounds(self) -> bool:
        """The solution's (dq, dx) must lie in the box (3b)."""
        return self.displacement_bounds is not None

    @cached_property
    def v_max(self) -> np.ndarray:
        """(L + 6,) read-only bound of |[dq; dv; dw]| of Eq. (3b) (inf where unbounded; all inf
        without bounds)."""
        n_j = self.n_joints
        out = (np.full(n_j + 6, np.inf) if self.displacement_bounds is None
               else self.displacement_bounds.v_max(n_j))
        out.setflags(write=False)
        return out

    @property
    def has_joint_stiffness(self) -> bool:
        """Torques are commanded through K_p: tau_c = J^T f + K_p dq (Eq. 2a)."""
        return self.joint_stiffness_nm_per_rad is not None

    @property
    def has_gaps(self) -> bool:
        """Some contact has a gap g_i > 0 (Eq. 3a); False: the paper's touching contacts."""
        return bool(np.any(self.gap_m > 0.0))

    @property
    def n_contacts(self) -> int:
        return self.p_contact_hand_m.shape[0]

    @cached_property
    def digest(self) -> bytes:
        """BLAKE2b digest of every field (``dataclasses.fields``, nested dataclasses such as
        ``DisplacementBounds`` field by field; each value's type, dtype, shape and bytes):
        equal digests, the same problem to every function of it (``solver.solve_memo``'s
        key)."""
        import hashlib

        h = hashlib.blake2b(digest_size=20)
        _digest_update(h, "GraspProblem", self)
        return h.digest()

    @cached_property
    def mu_contacts(self) -> np.ndarray:
        """(N,) friction coefficient of each contact (the scalar ``mu`` broadcast)."""
        out = np.broadcast_to(np.asarray(self.mu, dtype=float), (self.n_contacts,)).copy()
        out.setflags(write=False)
        return out

    @property
    def n_joints(self) -> int:
        return self.J_hand.shape[1]

    @cached_property
    def r_contact_m(self) -> np.ndarray:
        """(N, 3) lever arms r_i = p_i - c (m)."""
        return self.p_contact_hand_m - self.com_hand_m

    @cached_property
    def G_blocks(self) -> np.ndarray:
        """(N, 6, 3) grasp-matrix blocks G_i = [I_3; [r_i]x] (Eq. 1)."""
        out = np.zeros((self.n_contacts, 6, 3))
        out[:, 0:3, :] = np.eye(3)
        out[:, 3:6, :] = skew(self.r_contact_m)
        return out

    @cached_property
    def G(self) -> np.ndarray:
        """(6, 3N) grasp matrix: G f = sum_i [f_i; r_i x f_i] (Eq. 1)."""
        return np.transpose(self.G_blocks, (1, 0, 2)).reshape(6, 3 * self.n_contacts)

    @cached_property
    def J_blocks(self) -> np.ndarray:
        """(N, 3, L) per-contact Jacobian blocks J_i."""
        return self.J_hand.reshape(self.n_contacts, 3, self.n_joints)

    @cached_property
    def lever_m(self) -> float:
        """Characteristic lever arm (m): RMS of |r_i|, floored at 1 cm. Scales torque rows."""
        if self.n_contacts == 0:
            return 0.01
        return max(float(np.sqrt(np.mean(np.sum(self.r_contact_m**2, axis=1)))), 0.01)


def gravity_wrench(f_g_n: float, g_dir_hand) -> np.ndarray:
    """External wrench of gravity, w = [F_g g_dir; 0] (N, N m) about the com, hand frame.

    Gravity acts at the centre of mass, so its torque about the com is zero. ``g_dir_hand`` is
    normalised; F_g >= 0 (N).
    """
    f_g = float(f_g_n)
    if not (np.isfinite(f_g) and f_g >= 0.0):
        raise ValueError(f"f_g_n must be finite and >= 0, got {f_g_n}")
    g = np.asarray(g_dir_hand, dtype=float)
    if g.shape != (3,) or not np.all(np.isfinite(g)) or np.linalg.norm(g) < 1e-12:
        raise ValueError(f"g_dir_hand must be a finite non-zero 3-vector, got {g_dir_hand}")
    w = np.zeros(6)
    w[WRENCH_FORCE] = f_g * g / np.linalg.norm(g)
    return w


def validate_wrench(wrench) -> np.ndarray:
    """A finite 6-vector [fx fy fz tx ty tz] (N, N m), or ``ValueError``."""
    w = np.asarray(wrench, dtype=float)
    if w.shape != (6,) or not np.all(np.isfinite(w)):
        raise ValueError(f"wrench must be a finite 6-vector [f; tau], got {wrench}")
    return w.copy()


def _batch(name: str, value, width: int) -> tuple[np.ndarray, bool]:
    arr = np.asarray(value, dtype=float)
    single = arr.ndim == 1
    arr = np.atleast_2d(arr)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise ValueError(f"{name} must have shape ({width},) or (B, {width}), got {arr.shape}")
    return arr, single


def displacements(problem: GraspProblem, dq, dx) -> np.ndarray:
    """Spring displacements d = G^T dx - J dq (Eq. 3), shape (B, N, 3) (m).

    dq (B, L) rad, dx (B, 6) = [dv (m); dw (rad)]; 1-D inputs are a batch of one.
    """
    dq2, _ = _batch("dq", dq, problem.n_joints)
    dx2, _ = _batch("dx", dx, 6)
    return _displacements(problem, dq2, dx2)


def _displacements(problem: GraspProblem, dq: np.ndarray, dx: np.ndarray) -> np.ndarray:
    # G_i^T dx = dv + dw x r_i, written as one matrix product for speed
    d = dx @ problem.G - dq @ problem.J_hand.T
    return d.reshape(d.shape[0], problem.n_contacts, 3)


@dataclass(frozen=True)
class ContactState:
    """Forces on the object and contact modes for a batch: f (B, N, 3) N; masks (B, N)."""

    f_n: np.ndarray          # (B, N, 3) force the hand exerts on the object (N)
    in_contact: np.ndarray   # (B, N) delta > 0
    sliding: np.ndarray      # (B, N) in contact and on the friction cone boundary
    penetration_m: np.ndarray  # (B, N) delta = n . d
    dfdd: np.ndarray | None  # (B, N, 3, 3) Jacobian df_i/dd_i (N/m), if requested


def contact_forces(problem: GraspProblem, d: np.ndarray, jacobian: bool = False, *,
                   reference: bool = False) -> ContactState:
    """Contact forces on the object from the spring displacements, Eqs. (3a)-(5) (the formulas of
    ``contact_forces_reference``), computed by the compiled ``kernels.contact_forces``;
    ``reference``: by ``contact_forces_reference`` (numpy) instead, the same numbers."""
    from tmd_torque.optimizer import kernels

    if reference:
        return contact_forces_reference(problem, d, jacobian)
    d = np.ascontiguousarray(d, dtype=float)
    if d.ndim != 3 or d.shape[1:] != (problem.n_contacts, 3):
        raise ValueError(f"d must have shape (B, {problem.n_contacts}, 3), got {d.shape}")
    f, in_contact, sliding, delta, dfdd = kernels.contact_forces(
        d, problem.n_contact_hand, problem.gap_m, problem.mu_contacts, float(problem.k_n_per_m),
        bool(jacobian))
    return ContactState(f, in_contact, sliding, delta, dfdd if jacobian else None)


def contact_forces_reference(problem: GraspProblem, d: np.ndarray,
                             jacobian: bool = False) -> ContactState:
    """Contact forces on the object from the spring displacements, Eqs. (3a)-(5), in numpy (the
    reference the compiled kernel is tested against; ``contact_forces`` is the one to call).

    f_i = -k e_i                                   if delta_i > 0, ||d_t,i|| <= mu delta_i
    f_i = -k (delta_i n_i + mu delta_i u_i)        if delta_i > 0, ||d_t,i|| >  mu delta_i
    f_i = 0                                        if delta_i <= 0
    with e_i = d_i - g_i n_i (Eq. 3a; e_i = d_i where the gap g_i is 0), delta_i = n_i . e_i,
    d_t,i = e_i - delta_i n_i, u_i = d_t,i / ||d_t,i|| and mu = mu_i, the contact's own friction
    coefficient (``GraspProblem.mu_contacts``).

    With ``jacobian`` also df_i/dd_i: -k I (stick); -k [n n^T + mu (u n^T + delta (P - u u^T) /
    ||d_t||)] with P = I - n n^T (slide); 0 (no contact).
    """
    k = problem.k_n_per_m
    mu = problem.mu_contacts[None, :]          # (1, N): per-contact friction
    n = problem.n_contact_hand
    d = np.asarray(d, dtype=float)
    gap = problem.gap_m
    if np.any(gap != 0.0):  # e = d - g n (Eq. 3a); without gaps d itself, bit for bit
        d = d - gap[None, :, None] * n[None, :, :]
    delta = np.einsum("bnk,nk->bn", d, n)
    d_t = d - delta[..., None] * n
    t_norm = np.sqrt(np.einsum("bnk,bnk->bn", d_t, d_t))
    in_contact = delta > 0.0
    stick = in_contact & (t_norm <= mu * delta)
    slide = in_contact & ~stick
    safe_t = np.where(slide, t_norm, 1.0)
    u = d_t / safe_t[..., None]
    f_slide = -k * (delta[..., None] * n + (mu * delta)[..., None] * u)
    f = np.where(stick[..., None], -k * d, np.where(slide[..., None], f_slide, 0.0))
    dfdd = None
    if jacobian:
        eye = np.eye(3)
        nn = np.einsum("ni,nj->nij", n, n)
        un = np.einsum("bni,nj->bnij", u, n)
        uu = np.einsum("bni,bnj->bnij", u, u)
        p_mat = eye - nn
        scale = (delta / safe_t)[..., None, None]
        j_slide = -k * (nn[None] + mu[..., None, None] * (un + scale * (p_mat[None] - uu)))
        dfdd = np.where(stick[..., None, None], -k * eye,
                        np.where(slide[..., None, None], j_slide, 0.0))
    return ContactState(f, in_contact, slide, delta, dfdd)


def object_wrench(problem: GraspProblem, f: np.ndarray) -> np.ndarray:
    """G f: the wrench (B, 6) [N, N m] of the contact forces f (B, N, 3) about the com."""
    return f.reshape(f.shape[0], -1) @ problem.G.T


def equilibrium_residual(problem: GraspProblem, f: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """w + G f (B, 6): zero iff Eq. (1) w = -G f holds."""
    return wrench[None, :] + object_wrench(problem, f)


def joint_torques(problem: GraspProblem, f: np.ndarray) -> np.ndarray:
    """tau = J^T f (Eq. 2), (B, L) N m, for forces f (B, N, 3): the torque the contacts load
    the joints with (without joint stiffness also the commanded torque)."""
    return f.reshape(f.shape[0], -1) @ problem.J_hand


def commanded_torques(problem: GraspProblem, f: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """The torques to command, (B, L) N m, for forces f (B, N, 3) at joint displacements dq
    (B, L) rad: tau_c = J^T f + K_p dq (Eq. 2a) with joint stiffness, else J^T f (Eq. 2), bit
    for bit."""
    tau = joint_torques(problem, f)
    kp = problem.joint_stiffness_nm_per_rad
    if kp is not None:
        tau = tau + np.asarray(dq, dtype=float).reshape(tau.shape) * kp[None, :]
    return tau


#: relative tolerance of the box (3b) in checks of a solution (round-off of the scaled solves)
BOUND_RTOL = 1e-9


def displacement_violation(problem: GraspProblem, dq, dx) -> np.ndarray:
    """(B,) relative violation of the box (3b), sum_c max(|v_c| / v_max_c - 1 - BOUND_RTOL, 0)
    over v = [dq; dx] (B, L + 6); zero inside the box and without bounds."""
    dq2, _ = _batch("dq", dq, problem.n_joints)
    dx2, _ = _batch("dx", dx, 6)
    if not problem.has_displacement_bounds:
        return np.zeros(dq2.shape[0])
    v = np.hstack([dq2, dx2])
    vmax = problem.v_max
    fin = np.isfinite(vmax)
    return np.sum(np.maximum(np.abs(v[:, fin]) / vmax[fin] - 1.0 - BOUND_RTOL, 0.0), axis=1)


def objective_tau_sq(tau_nm: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Eq. (6): sum_j tau_j^2 (N^2 m^2)."""
    return np.sum(tau_nm**2, axis=-1)


def objective_force_sq(tau_nm: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Alternative objective: sum_i ||f_i||^2 (N^2)."""
    return np.sum(f.reshape(f.shape[0], -1) ** 2, axis=-1)


#: Pluggable objectives: name -> function(tau (B, L), f (B, N, 3)) -> (B,).
OBJECTIVES = {"tau_sq": objective_tau_sq, "force_sq": objective_force_sq}


#: contraction orders of ``np.einsum(..., optimize=True)`` by (subscripts, operand shapes): the
#: order depends on the shapes alone, so it is computed once per shape (``np.einsum_path``, the
#: search ``optimize=True`` runs on every call) and reused: the same contractions, the same
#: numbers, without the search's cost (it was 10 % of the solver's time)
_EINSUM_PATHS: dict = {}


def _einsum_greedy(subscripts: str, *operands, reference: bool = False) -> np.ndarray:
    """``np.einsum(subscripts, *operands, optimize=True)`` with the contraction order cached per
    shape; ``reference``: the plain call (the path searched on every call)."""
    if reference:
        return np.einsum(subscripts, *operands, optimize=True)
    key = (subscripts,) + tuple(op.shape for op in operands)
    path = _EINSUM_PATHS.get(key)
    if path is None:
        if len(_EINSUM_PATHS) > 4096:
            _EINSUM_PATHS.clear()
        path = np.einsum_path(subscripts, *operands, optimize="greedy")[0]
        _EINSUM_PATHS[key] = path
    return np.einsum(subscripts, *operands, optimize=path)


def residual_jacobian_dx(problem: GraspProblem, dfdd: np.ndarray, *,
                         reference: bool = False) -> np.ndarray:
    """d(w + G f)/d dx = sum_i G_i (df_i/dd_i) G_i^T, shape (B, 6, 6)."""
    gb = problem.G_blocks
    return _einsum_greedy("iac,bicd,ied->bae", gb, dfdd, gb, reference=reference)


def residual_jacobian_dq(problem: GraspProblem, dfdd: np.ndarray, *,
                         reference: bool = False) -> np.ndarray:
    """d(w + G f)/d dq = -sum_i G_i (df_i/dd_i) J_i, shape (B, 6, L)."""
    return -_einsum_greedy("iac,bicd,idl->bal", problem.G_blocks, dfdd, problem.J_blocks,
                           reference=reference)
