"""Procedural household-like objects (stand-in for the paper's ShapeNet objects, Sec. IV-B).

Each family builds a closed surface mesh in the object frame (bottom centre at the origin, z up;
see ``tmd_torque.objects.model``) from a few sizes in metres:

    box:x,y,z                   full extents
    cylinder:r,h                radius, height (axis z)
    sphere:r                    radius
    ellipsoid:a,b,c             semi-axes
    superquadric:a,b,c,e1,e2    semi-axes and shape exponents (0.2..2: convex, 1 = ellipsoid,
                                -> 0.2 boxy); surface
                                (|x/a|^(2/e2) + |y/b|^(2/e2))^(e2/e1) + |z/c|^(2/e1) = 1
    bottle:R,H,r,hn             body radius R, body height H, neck radius r < R, neck height hn;
                                a 45-degree shoulder joins body and neck
    cup:rb,rt,h                 solid frustum, bottom radius rb, top radius rt, height h
                                (a cup's convex hull: the simulator collides with the hull anyway)
    can:r,h                     cylinder with 45-degree bevelled rims (0.12 r)
    hull:seed                   convex hull of 20 Gaussian points drawn from the seed,
                                anisotropic, scaled to a largest extent of 6-13 cm

Superquadric and ellipsoid meshes map an icosphere radially onto the surface: for the unit
direction u the inside-outside function F is homogeneous, F(s u) = s^(2/e1) F(u), so the surface
point is u F(u)^(-e1/2) (the surfaces are star-shaped about the centre, so the map is a bijection
and the mesh stays closed).
"""

from __future__ import annotations

import numpy as np
import trimesh

#: Accepted range of every size parameter (m): 1 cm .. 40 cm.
SIZE_RANGE_M = (0.01, 0.40)
#: Accepted range of the superquadric exponents.
EXPONENT_RANGE = (0.2, 2.0)

_SECTIONS = 64
_ICO_SUBDIV = 4

FAMILIES: dict[str, int] = {
    "box": 3,
    "cylinder": 2,
    "sphere": 1,
    "ellipsoid": 3,
    "superquadric": 5,
    "bottle": 4,
    "cup": 3,
    "can": 2,
    "hull": 1,
}


def _check_sizes(family: str, sizes) -> None:
    lo, hi = SIZE_RANGE_M
    for s in sizes:
        if not (lo <= s <= hi):
            raise ValueError(
                f"{family}: size {s!r} m outside the graspable range [{lo}, {hi}] m"
            )


def _to_bottom_centre(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    b = mesh.bounds
    mesh.apply_translation([-(b[0, 0] + b[1, 0]) / 2, -(b[0, 1] + b[1, 1]) / 2, -b[0, 2]])
    return mesh


def _revolve(profile_rz) -> trimesh.Trimesh:
    """Closed solid of revolution about z from a profile (r, z) starting and ending on the axis."""
    prof = np.asarray(profile_rz, dtype=float)
    mesh = trimesh.creation.revolve(prof, sections=_SECTIONS)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def superquadric_mesh(a, b, c, e1, e2) -> trimesh.Trimesh:
    """Closed superquadric mesh centred at the origin (see the module docstring)."""
    ico = trimesh.creation.icosphere(subdivisions=_ICO_SUBDIV)
    u = np.asarray(ico.vertices, dtype=float)
    x, y, z = np.abs(u[:, 0]) / a, np.abs(u[:, 1]) / b, np.abs(u[:, 2]) / c
    f = (x ** (2.0 / e2) + y ** (2.0 / e2)) ** (e2 / e1) + z ** (2.0 / e1)
    s = f ** (-e1 / 2.0)
    return trimesh.Trimesh(vertices=u * s[:, None], faces=ico.faces, process=True)


def build_family_mesh(family: str, params: list[float], hull_seed: int | None = None):
    """Mesh (object frame) and primitive description for a procedural family.

    Returns (mesh, primitive_or_None) where the primitive is (kind, size_m, centre_object_m).
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown object family {family!r}; known: {sorted(FAMILIES)}")
    n_expected = FAMILIES[family]
    if len(params) != n_expected:
        raise ValueError(f"{family}: expected {n_expected} parameters, got {len(params)}")
    if not all(np.isfinite(params)):
        raise ValueError(f"{family}: parameters must be finite, got {params}")
    prim = None
    if family == "box":
        _check_sizes(family, params)
        mesh = trimesh.creation.box(extents=params)
        mesh.apply_translation([0, 0, params[2] / 2])
        prim = ("box", tuple(params), (0.0, 0.0, params[2] / 2))
    elif family == "cylinder":
        _check_sizes(family, params)
        r, h = params
        mesh = trimesh.creation.cylinder(radius=r, height=h, sections=_SECTIONS)
        mesh.apply_translation([0, 0, h / 2])
        prim = ("cylinder", (r, h), (0.0, 0.0, h / 2))
    elif family == "sphere":
        _check_sizes(family, params)
        (r,) = params
        mesh = trimesh.creation.icosphere(subdivisions=_ICO_SUBDIV, radius=r)
        mesh.apply_translation([0, 0, r])
        prim = ("sphere", (r,), (0.0, 0.0, r))
    elif family in ("ellipsoid", "superquadric"):
        a, b, c = params[:3]
        _check_sizes(family, [a, b, c])
        e1, e2 = params[3:] if family == "superquadric" else (1.0, 1.0)
        lo, hi = EXPONENT_RANGE
        if not (lo <= e1 <= hi and lo <= e2 <= hi):
            raise ValueError(f"{family}: exponents {e1}, {e2} outside [{lo}, {hi}]")
        mesh = _to_bottom_centre(superquadric_mesh(a, b, c, e1, e2))
    elif family == "bottle":
        big_r, big_h, r, hn = params
        _check_sizes(family, params)
        if r >= big_r:
            raise ValueError(f"bottle: neck radius {r} must be below body radius {big_r}")
        bev = 0.1 * big_r
        z_sh = big_h + (big_r - r)
        prof = [
            (0, 0), (big_r - bev, 0), (big_r, bev), (big_r, big_h), (r, z_sh),
            (r, z_sh + hn), (0, z_sh + hn),
        ]
        mesh = _revolve(prof)
    elif family == "cup":
        rb, rt, h = params
        _check_sizes(family, params)
        mesh = _revolve([(0, 0), (rb, 0), (rt, h), (0, h)])
    elif family == "can":
        r, h = params
        _check_sizes(family, params)
        bev = 0.12 * r
        if 2 * bev >= h:
            raise ValueError(f"can: height {h} too small for radius {r}")
        mesh = _revolve([(0, 0), (r - bev, 0), (r, bev), (r, h - bev), (r - bev, h), (0, h)])
    else:  # hull
        seed = int(params[0])
        if seed != params[0] or seed < 0:
            raise ValueError(f"hull: seed must be a non-negative integer, got {params[0]}")
        mesh = hull_mesh(seed)
    return mesh, prim


def hull_mesh(seed: int) -> trimesh.Trimesh:
    """Convex hull of 20 anisotropic Gaussian points; largest extent 6-13 cm, smallest >= 3 cm."""
    g = np.random.default_rng(seed)
    scales = g.uniform(0.4, 1.0, size=3)
    pts = g.normal(size=(20, 3)) * scales
    ext = np.ptp(pts, axis=0)
    target_max = g.uniform(0.06, 0.13)
    ext_target = np.maximum(ext / ext.max() * target_max, 0.03)
    pts = (pts - pts.mean(axis=0)) * (ext_target / ext)
    return _to_bottom_centre(trimesh.convex.convex_hull(pts))


def procedural_family(rng: np.random.Generator, n: int) -> list[str]:
    """Draw ``n`` random specs of household-like procedural objects (for dataset generation).

    Sizes are drawn so the objects fit the hand (largest extent ~5-22 cm, graspable width
    ~3.5-10 cm); families are drawn uniformly.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError("rng must be a numpy.random.Generator")
    if n < 0:
        raise ValueError(f"n must be non-negative, got {n}")
    names = list(FAMILIES)
    out = []
    for _ in range(n):
        fam = names[int(rng.integers(len(names)))]
        out.append(draw_family_spec(rng, fam))
    return out


def draw_family_spec(rng: np.random.Generator, fam: str) -> str:
    """One random spec of the family ``fam`` (the sizes ``procedural_family`` draws)."""
    if fam not in FAMILIES:
        raise ValueError(f"unknown object family {fam!r}; known: {sorted(FAMILIES)}")
    u = rng.uniform
    if fam == "box":
        p = [u(0.035, 0.10), u(0.05, 0.14), u(0.05, 0.22)]
    elif fam == "cylinder":
        p = [u(0.02, 0.045), u(0.05, 0.22)]
    elif fam == "sphere":
        p = [u(0.025, 0.06)]
    elif fam == "ellipsoid":
        p = [u(0.02, 0.06), u(0.025, 0.07), u(0.025, 0.10)]
    elif fam == "superquadric":
        p = [u(0.02, 0.05), u(0.025, 0.06), u(0.03, 0.10), u(0.3, 1.5), u(0.3, 1.5)]
    elif fam == "bottle":
        big_r = u(0.025, 0.045)
        p = [big_r, u(0.08, 0.16), u(0.012, 0.8 * big_r), u(0.02, 0.05)]
    elif fam == "cup":
        rb = u(0.025, 0.04)
        p = [rb, rb + u(0.0, 0.015), u(0.07, 0.12)]
    elif fam == "can":
        p = [u(0.025, 0.045), u(0.05, 0.16)]
    else:
        p = [int(rng.integers(0, 2**31 - 1))]
    if fam == "hull":
        return f"hull:{p[0]}"
    return f"{fam}:" + ",".join(f"{v:.4f}" for v in p)
