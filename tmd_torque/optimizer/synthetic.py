"""Synthetic, physically sensible grasp problems for tests and benchmarks (no hand model needed).

Object: an ellipsoid x^T diag(a,b,c)^-2 x = 1 (centre o, semi-axes a, b, c in m) with its centre of
mass at o + offset. Outward normal at surface point x: n ∝ diag(a,b,c)^-2 (x - o).

Hand: four serial fingers of the DLR-Hand-II layout (abduction j0 and proximal flexion j1 with
intersecting axes, middle flexion j2, distal flexion j3 coupled 1:1 to j2), fingers 1-3 side by
side, finger 4 opposing. Each finger wraps the object in a plane through o spanned by its base
direction e_f and the hand z axis: the object surface point at wrap angle theta lies along
dir(theta) = cos(theta) e_f + sin(theta) z. Joints sit h outside the surface at the link ends; a
flexion joint rotates about +-a_f (a_f = e_f x z, sign chosen so positive flexion presses the next
contact into the object), abduction about the radial direction at the finger base. For a contact at
p on a link, the Jacobian column of a revolute joint (axis a, origin o_j) upstream of it is
a x (p - o_j); the coupled actuator j2 gets the sum of the j2 and j3 columns. Palm contacts (power
grasps) have zero Jacobian rows. Torque limits: the shared contract (1.0, 2.0, 1.2) N m per finger.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, DEFAULT_MU, GraspProblem

#: Torque limits (N m) per finger (abduction, proximal flexion, coupled middle), ARCHITECTURE.md.
FINGER_TAU_MAX_NM = np.array([1.0, 2.0, 1.2])
N_FINGERS = 4
JOINTS_PER_FINGER = 3


@dataclass(frozen=True)
class SyntheticObject:
    """Ellipsoid: centre (m, hand frame), semi-axes (m), com offset from the centre (m)."""

    name: str
    centre_m: np.ndarray
    semi_axes_m: np.ndarray
    com_offset_m: np.ndarray

    def surface_point(self, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface point along the ray from the centre and its outward unit normal."""
        d = direction / np.linalg.norm(direction)
        s = 1.0 / np.sqrt(np.sum((d / self.semi_axes_m) ** 2))
        p = self.centre_m + s * d
        n = (p - self.centre_m) / self.semi_axes_m**2
        return p, n / np.linalg.norm(n)


def object_set() -> list[SyntheticObject]:
    """A fixed set of 12 objects (spheres, ellipsoids, off-centre mass)."""
    specs = [
        ("sphere_30", (0.030, 0.030, 0.030), (0, 0, 0)),
        ("sphere_40", (0.040, 0.040, 0.040), (0, 0, 0)),
        ("sphere_55", (0.055, 0.055, 0.055), (0, 0, 0)),
        ("ellipsoid_flat", (0.050, 0.035, 0.025), (0, 0, 0)),
        ("ellipsoid_tall", (0.030, 0.030, 0.060), (0, 0, 0.01)),
        ("ellipsoid_long", (0.060, 0.032, 0.035), (0.01, 0, 0)),
        ("egg", (0.035, 0.035, 0.045), (0, 0, -0.008)),
        ("ball_offset", (0.040, 0.040, 0.040), (0.008, -0.006, 0.004)),
        ("can_like", (0.033, 0.033, 0.050), (0, 0, 0)),
        ("box_like", (0.045, 0.040, 0.030), (0, 0.004, 0)),
        ("small_egg", (0.025, 0.025, 0.032), (0.002, 0, 0)),
        ("melon", (0.065, 0.060, 0.060), (0, 0, 0.006)),
    ]
    return [SyntheticObject(name, np.array([0.0, 0.0, 0.10]), np.array(ax, dtype=float),
                            np.array(off, dtype=float)) for name, ax, off in specs]


def _finger_frames(rng: np.random.Generator) -> list[np.ndarray]:
    """Base directions e_f (horizontal unit vectors): fingers 1-3 side by side, 4 opposing."""
    azimuths = np.deg2rad(np.array([150.0, 180.0, 210.0, 0.0]) + rng.uniform(-10, 10, 4))
    return [np.array([np.cos(a), np.sin(a), 0.0]) for a in azimuths]


def synthetic_grasp(rng: np.random.Generator, obj: SyntheticObject, kind: str = "precision",
                    n_contacts: int | None = None, k_n_per_m: float = DEFAULT_K_N_PER_M,
                    mu: float = DEFAULT_MU) -> GraspProblem:
    """A random grasp of ``obj``: 'precision' (one distal contact per finger) or 'power'.

    A power grasp has ``n_contacts`` (5-40, random if None) contacts spread over all links of all
    fingers, and on the palm (bottom of the object) for larger counts.
    """
    if kind not in ("precision", "power"):
        raise ValueError(f"kind must be 'precision' or 'power', got {kind!r}")
    z = np.array([0.0, 0.0, 1.0])
    frames = _finger_frames(rng)
    h = 0.012  # joint offset outside the surface (m)
    if kind == "power":
        if n_contacts is None:
            n_contacts = int(rng.integers(5, 41))
        if not 5 <= n_contacts <= 40:
            raise ValueError(f"power grasps have 5-40 contacts, got {n_contacts}")
    # link end angles along the wrap (rad): j1 at th[0], j2 at th[1], j3 at th[2], tip at th[3]
    wraps = []
    for _ in range(N_FINGERS):
        th0 = np.deg2rad(rng.uniform(-75, -45))
        spans = np.deg2rad(rng.uniform([35, 30, 25], [50, 40, 35]))
        wraps.append(th0 + np.concatenate([[0.0], np.cumsum(spans)]))
    # contacts: (finger, link, theta, lateral offset); link 0 proximal, 1 middle, 2 distal
    specs: list[tuple[int, int, float, float]] = []
    n_palm = 0
    if kind == "precision":
        for f in range(N_FINGERS):
            # fingertip near the equator; the finger's links end there
            theta = np.deg2rad(rng.uniform(-25, 15))
            th2 = theta - np.deg2rad(rng.uniform(8, 20))
            th1 = th2 - np.deg2rad(rng.uniform(30, 40))
            wraps[f] = np.array([th1 - np.deg2rad(rng.uniform(35, 50)), th1, th2,
                                 theta + np.deg2rad(5.0)])
            specs.append((f, 2, theta, 0.0))
    else:
        n_palm = 0 if n_contacts < 12 else int(rng.integers(1, 5))
        n_finger = n_contacts - n_palm
        for c in range(n_finger):
            f = c % N_FINGERS if c < 2 * N_FINGERS else int(rng.integers(N_FINGERS))
            link = 2 if c < N_FINGERS else int(rng.integers(3))
            th = wraps[f]
            specs.append((f, link, rng.uniform(th[link] + 0.15 * (th[link + 1] - th[link]),
                                               th[link + 1]), rng.uniform(-0.15, 0.15)))
    n_total = len(specs) + n_palm
    p = np.zeros((n_total, 3))
    n = np.zeros((n_total, 3))
    J = np.zeros((3 * n_total, N_FINGERS * JOINTS_PER_FINGER))
    for i, (f, link, theta, lateral) in enumerate(specs):
        e_f = frames[f]
        a_f = np.cross(e_f, z)
        a_f /= np.linalg.norm(a_f)
        direction = np.cos(theta) * e_f + np.sin(theta) * z + lateral * a_f
        p[i], n[i] = obj.surface_point(direction)
        th = wraps[f]
        origins = []
        for k in range(3):  # j1, j2, j3 origins at the link starts, h outside the surface
            q_pt, q_n = obj.surface_point(np.cos(th[k]) * e_f + np.sin(th[k]) * z)
            origins.append(q_pt + h * q_n)
        cols = np.zeros((3, JOINTS_PER_FINGER))
        base_radial = origins[0] - obj.centre_m
        base_radial /= np.linalg.norm(base_radial)
        cols[:, 0] = np.cross(base_radial, p[i] - origins[0])        # abduction j0
        for k in range(link + 1):                                      # flexion j1, j2, j3
            v = np.cross(a_f, p[i] - origins[k])
            if v @ n[i] > 0:  # positive flexion must press the contact into the object (-n)
                v = -v
            cols[:, min(k + 1, 2)] += v                                # j3 coupled onto j2
        J[3 * i:3 * i + 3, JOINTS_PER_FINGER * f:JOINTS_PER_FINGER * (f + 1)] = cols
    for j in range(n_palm):  # palm contacts: bottom of the object, zero Jacobian rows
        ang = rng.uniform(0, 2 * np.pi)
        tilt = rng.uniform(0.0, 0.5)
        direction = np.array([tilt * np.cos(ang), tilt * np.sin(ang), -1.0])
        p[len(specs) + j], n[len(specs) + j] = obj.surface_point(direction)
    tau_max = np.tile(FINGER_TAU_MAX_NM, N_FINGERS)
    return GraspProblem(p, n, J, obj.centre_m + obj.com_offset_m, -tau_max, tau_max,
                        k_n_per_m, mu)


def random_gravity_dir(rng: np.random.Generator, max_tilt_deg: float = 60.0) -> np.ndarray:
    """A unit gravity direction (hand frame), uniform on the cap of half-angle max_tilt_deg
    around -z_hand (the object held above the palm region, tilted)."""
    cos_max = np.cos(np.deg2rad(max_tilt_deg))
    cz = rng.uniform(cos_max, 1.0)
    phi = rng.uniform(0, 2 * np.pi)
    s = np.sqrt(1.0 - cz**2)
    return np.array([s * np.cos(phi), s * np.sin(phi), -cz])
