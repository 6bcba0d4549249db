"""The potential contact points of the hand (paper Fig. 2, used in Sec. IV-B).

The paper uses "each potential contact point (see Fig. 2) that is closer than 1 mm to the
object's surface" as the contacts of a grasp. This module places a fixed set of such points ON
the collision geometry of ``description.py``, each with its outward surface normal, both in
the frame of the link that carries it. Target spacing ``s`` (default 8 mm) between neighbours:

- palm: a regular grid over the whole inner (top, +z) face z = 153 mm of the palm box,
  ``ceil(extent / s)`` cells per axis, points at the cell centres, normal +z;
- proximal ``l1`` and middle ``l2`` (capsules of radius r along +x from the joint to the next
  joint): rings on the cylinder at x = (k + 1/2) L / n_x, n_x = ceil(L / s), each ring an arc
  over the inner and side surfaces, angle theta in [-90, 90] deg from the finger's inner side
  (local +z, the side flexion curls toward) to its sides (local +-y), m = ceil(pi r / s) + 1
  points (made odd so that one lies on the inner line theta = 0),
  p = (x, r sin theta, r cos theta), normal n = (0, sin theta, cos theta);
  the joint caps are left out (they overlap the neighbouring link);
- distal ``l3`` = the silicone fingertip (capsule of radius 14 mm, centre of the end sphere at
  x = 40 mm): the same inner/side arcs on the cylinder part, with rings up to x = L, plus the
  whole fingertip hemisphere x >= L: the pole and rings at polar angles phi_k = k 90 deg / n_phi
  (n_phi = ceil(pi r / (2 s))), each ring of ceil(2 pi r sin phi / s) points evenly in azimuth,
  p = c + r u, n = u.

With s = 8 mm the default hand has 399 palm points and 157 per finger (70 proximal, 35
middle, 52 distal of which 17 on the hemisphere): 1027 in total.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tmd_torque.hand.description import HandDescription, LinkSpec, default_hand

DEFAULT_SPACING_M = 0.008


@dataclass(frozen=True)
class ContactPointSet:
    """P potential contact points: ``link_index`` (P,) into ``link_names``; position
    ``p_link_m`` (P, 3, m) and unit outward normal ``n_link`` (P, 3) in that link's frame."""

    link_names: tuple[str, ...]
    link_index: np.ndarray
    p_link_m: np.ndarray
    n_link: np.ndarray
    spacing_m: float

    def __len__(self) -> int:
        return int(self.link_index.shape[0])

    def indices_of_link(self, name: str) -> np.ndarray:
        """Indices of the points carried by link ``name``."""
        if name not in self.link_names:
            raise ValueError(f"no contact points on link {name!r}")
        return np.flatnonzero(self.link_index == self.link_names.index(name))


def _arc(r_m: float, x_m: np.ndarray, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    m = math.ceil(math.pi * r_m / spacing_m) + 1
    m += 1 - m % 2  # odd: one point on the inner line theta = 0
    theta = np.linspace(-0.5 * math.pi, 0.5 * math.pi, m)
    n = np.stack([np.zeros_like(theta), np.sin(theta), np.cos(theta)], axis=1)  # (m, 3)
    n_all = np.tile(n, (len(x_m), 1))
    x_all = np.repeat(x_m, m)
    p_all = r_m * n_all
    p_all[:, 0] = x_all
    return p_all, n_all


def _link_points(link: LinkSpec, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    r, a, b = link.collision_radius_m, link.capsule_from_m, link.capsule_to_m
    L = b - a
    n_x = max(1, math.ceil(L / spacing_m))
    if link.is_fingertip:
        x = a + L * np.arange(1, n_x + 1) / n_x  # rings up to the hemisphere's equator
    else:
        x = a + L * (np.arange(n_x) + 0.5) / n_x
    p, n = _arc(r, x, spacing_m)
    if not link.is_fingertip:
        return p, n
    n_phi = max(1, math.ceil(0.5 * math.pi * r / spacing_m))
    units = [np.array([[1.0, 0.0, 0.0]])]
    for k in range(1, n_phi):  # phi = 90 deg is the equator ring of the cylinder part
        phi = 0.5 * math.pi * k / n_phi
        n_az = max(3, math.ceil(2.0 * math.pi * r * math.sin(phi) / spacing_m))
        az = 2.0 * math.pi * np.arange(n_az) / n_az
        units.append(
            np.stack(
                [np.full(n_az, math.cos(phi)), math.sin(phi) * np.sin(az),
                 math.sin(phi) * np.cos(az)],
                axis=1,
            )
        )
    u = np.concatenate(units)
    centre = np.array([b, 0.0, 0.0])
    return np.concatenate([p, centre + r * u]), np.concatenate([n, u])


def _palm_points(hand: HandDescription, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = np.asarray(hand.palm.box_min_m), np.asarray(hand.palm.box_max_m)
    nx = max(1, math.ceil((hi[0] - lo[0]) / spacing_m))
    ny = max(1, math.ceil((hi[1] - lo[1]) / spacing_m))
    x = lo[0] + (hi[0] - lo[0]) * (np.arange(nx) + 0.5) / nx
    y = lo[1] + (hi[1] - lo[1]) * (np.arange(ny) + 0.5) / ny
    X, Y = np.meshgrid(x, y, indexing="ij")
    p = np.stack([X.ravel(), Y.ravel(), np.full(X.size, hi[2])], axis=1)
    n = np.tile(np.asarray(hand.palm.inner_face_normal, dtype=float), (p.shape[0], 1))
    return p, n


def potential_contact_points(
    hand: HandDescription | None = None, *, spacing_m: float = DEFAULT_SPACING_M
) -> ContactPointSet:
    """The Fig. 2 potential contact points of ``hand`` (see the module docstring)."""
    hand = default_hand() if hand is None else hand
    if not isinstance(hand, HandDescription):
        raise ValueError(f"hand must be a HandDescription, got {type(hand).__name__}")
    if not (isinstance(spacing_m, (int, float)) and math.isfinite(spacing_m)):
        raise ValueError(f"spacing_m must be a finite number, got {spacing_m!r}")
    if not 0.002 <= spacing_m <= 0.05:
        raise ValueError(f"spacing_m must lie in [0.002, 0.05] m, got {spacing_m}")
    names: list[str] = [hand.palm.name]
    ps, ns, idx = [], [], []
    p, n = _palm_points(hand, spacing_m)
    ps.append(p)
    ns.append(n)
    idx.append(np.zeros(len(p), dtype=np.int64))
    for link in hand.links:
        if link.collision_radius_m <= 0.0:
            continue
        p, n = _link_points(link, spacing_m)
        idx.append(np.full(len(p), len(names), dtype=np.int64))
        names.append(link.name)
        ps.append(p)
        ns.append(n)
    p_all, n_all, i_all = np.concatenate(ps), np.concatenate(ns), np.concatenate(idx)
    n_all = n_all / np.linalg.norm(n_all, axis=1, keepdims=True)
    for a in (p_all, n_all, i_all):
        a.setflags(write=False)
    return ContactPointSet(
        link_names=tuple(names), link_index=i_all, p_link_m=p_all, n_link=n_all,
        spacing_m=float(spacing_m),
    )
