"""Household object families beyond convex primitives (stand-in for ShapeNet's variety, Sec. IV-B).

Each family builds a closed, watertight surface mesh in the object frame (bottom centre at the
origin, z up; see ``tmd_torque.objects.model``) from its parameters (lengths in metres). The
shapes are what people pick up from a table: blobs and rocks (non-convex, star-shaped), rods and
pens lying down, plates and books, mugs with handles, bowls and tumblers with cavities, tools
(handle + head), T and L brackets and small objects. Non-convex solids are built as solids of
revolution with a cavity or as boolean unions / differences with manifold3d (trimesh's
``engine="manifold"``), both of which return 2-manifold meshes.

Spec bodies (``FAMILY:p1,p2,...``; ``HOUSEHOLD_FAMILIES`` gives the parameter count):

    blob:a,b,c,e1,e2,amp,seed     superellipsoid with semi-axes a, b, c and exponents e1, e2
                                  (see ``superquadric_mesh``), radially displaced by smooth noise
                                  of relative amplitude amp (0..0.4; eq. N below) from ``seed``
    rock:a,b,c,rough,seed         ellipsoid a, b, c displaced by 4 octaves of noise of relative
                                  amplitude rough (0..0.3) and flattened by 3-5 random cut planes
    rod:r,L                       cylinder of radius r, length L, lying along x
    pen:r,L,tip,clip              round body radius r, length L, conical tip of length tip at
                                  +x; clip = 1 adds a pocket clip (a bar united with the body)
    plate:a,b,t,n                 superellipse prism |x/a|^n + |y/b|^n <= 1, thickness t (n >= 2:
                                  2 = elliptic disc, large n -> rounded rectangle)
    book:x,y,t                    box of extents x, y and thickness t (lies flat; the exact
                                  MuJoCo box primitive)
    mug:r,h,wall,hr,ht            cylindrical cup of outer radius r, height h, wall and base
                                  thickness wall, cavity open at the top; a handle (half torus of
                                  centre-line radius hr, tube radius ht) on the +x side
    bowl:R,h,wall                 spherical-cap bowl of rim radius R, height h, wall thickness
                                  wall, on a flat foot of radius 0.45 R
    tumbler:rb,rt,h,wall          frustum cup (bottom radius rb, top radius rt, height h) with a
                                  cavity (wall and base thickness wall)
    tool:hr,hl,hx,hy,hz           hammer-like tool lying down: cylindrical handle (radius hr,
                                  length hl, along x) and a box head of extents hx, hy, hz at +x
    tshape:l1,l2,w,t,kind         two bars of width w and thickness t lying flat: a bar of length
                                  l1 along x and one of length l2 along y, joined at the middle of
                                  the first (kind 0: T) or at its end (kind 1: L)
    small:a,b,c,e,amp,seed        small blob (largest extent 30-50 mm in the draw): a blob with
                                  e1 = e2 = e

Noise (eq. N): for a unit direction u, n(u) = sum_k w_k sin(2 pi f_k (d_k . u) + phi_k) / sum_k w_k
with K random directions d_k, frequencies f_k and phases phi_k from the seed; the surface point
is u rho(u) (1 + amp n(u)), where rho(u) is the base surface's radius along u (star-shaped map,
so the icosphere's connectivity stays a closed 2-manifold for amp < 1).

Ranges the dataset draw uses (``draw_household``; masses from the densities, below 2 kg so that
F_g = m g stays within the paper's 20 N):

    family   sizes (m)                                          density (kg/m^3)
    blob     a,b,c 0.025..0.07, e 0.4..1.6, amp 0.15..0.40        300..900
    rock     a 0.02..0.05, b/a, c/a 0.5..1, rough 0.08..0.25      1200..2700
    rod      r 0.004..0.015 (8-30 mm thick), L 0.10..0.30          300..1200
    pen      r 0.004..0.011, L 0.10..0.17, tip 0.01..0.025        1100..1600
    plate    a, b 0.04..0.12, t 0.005..0.015, n 2..8               500..2500
    book     x 0.10..0.25, y 0.08..0.20, t 0.005..0.040            500..1000
    mug      r 0.035..0.05, h 0.07..0.12, wall 0.004..0.007,      1500..2400
             hr 0.022..0.035, ht 0.005..0.008
    bowl     R 0.05..0.09, h 0.04..0.07, wall 0.004..0.008         800..2400
    tumbler  rb 0.025..0.04, rt rb..rb+0.02, h 0.07..0.14,         800..2000
             wall 0.003..0.006
    tool     hr 0.01..0.018, hl 0.12..0.22, hx 0.025..0.04,         500..1500
             hy 0.06..0.11, hz 0.02..0.035
    tshape   l1, l2 0.08..0.20, w 0.02..0.035, t 0.01..0.025       400..1200
    small    largest extent 0.03..0.05, aspect 0.65..1, e 0.5..1.4, 700..1200
             amp 0.05..0.2

(masses of the draw: 4 g (a thin pen) .. ~1.5 kg (a large book or rock).)
"""

from __future__ import annotations

import numpy as np
import trimesh

from tmd_torque.objects.procedural import superquadric_mesh

#: Parameter counts of the household families.
HOUSEHOLD_FAMILIES: dict[str, int] = {
    "blob": 7,
    "rock": 5,
    "rod": 2,
    "pen": 4,
    "plate": 4,
    "book": 3,
    "mug": 5,
    "bowl": 3,
    "tumbler": 4,
    "tool": 5,
    "tshape": 5,
    "small": 6,
}

#: Accepted range of every length parameter (m): 2 mm .. 30 cm.
LENGTH_RANGE_M = (0.002, 0.30)
_SECTIONS = 64
_NOISE_TERMS = 24


def _lengths(family: str, values) -> None:
    lo, hi = LENGTH_RANGE_M
    for v in values:
        if not (lo <= v <= hi):
            raise ValueError(f"{family}: length {v!r} m outside [{lo}, {hi}] m")


def _seed(family: str, v: float) -> int:
    s = int(v)
    if s != v or s < 0:
        raise ValueError(f"{family}: seed must be a non-negative integer, got {v}")
    return s


def _bottom_centre(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    b = mesh.bounds
    mesh.apply_translation([-(b[0, 0] + b[1, 0]) / 2, -(b[0, 1] + b[1, 1]) / 2, -b[0, 2]])
    return mesh


def _revolve(profile_rz) -> trimesh.Trimesh:
    """Closed solid of revolution about z of a profile (r, z) starting and ending on r = 0."""
    mesh = trimesh.creation.revolve(np.asarray(profile_rz, dtype=float), sections=_SECTIONS)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _noise(u: np.ndarray, seed: int, octaves: int = 1) -> np.ndarray:
    """Smooth noise n(u) in [-1, 1] on unit directions u (eq. N of the module docstring)."""
    g = np.random.default_rng(seed)
    out = np.zeros(len(u))
    total = 0.0
    for o in range(octaves):
        d = g.normal(size=(_NOISE_TERMS, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        f = g.uniform(0.3, 1.2, size=_NOISE_TERMS) * 2.0**o
        phi = g.uniform(0.0, 2.0 * np.pi, size=_NOISE_TERMS)
        w = 0.5**o
        out += w * np.sin(2.0 * np.pi * f * (u @ d.T) + phi).mean(axis=1)
        total += w
    out /= total
    return out / max(np.abs(out).max(), 1e-12)


def blob_mesh(a, b, c, e1, e2, amp, seed, octaves: int = 1) -> trimesh.Trimesh:
    """Superellipsoid radially displaced by noise (eq. N); closed, star-shaped about the centre."""
    base = superquadric_mesh(a, b, c, e1, e2)
    v = np.asarray(base.vertices, dtype=float)
    rho = np.linalg.norm(v, axis=1)
    u = v / rho[:, None]
    v_new = u * (rho * (1.0 + amp * _noise(u, seed, octaves)))[:, None]
    return trimesh.Trimesh(vertices=v_new, faces=base.faces, process=True)


def rock_mesh(a, b, c, rough, seed) -> trimesh.Trimesh:
    """Ellipsoid with 4 octaves of noise, flattened by 3-5 random cut planes (a rough stone)."""
    m = blob_mesh(a, b, c, 1.0, 1.0, rough, seed, octaves=4)
    g = np.random.default_rng([seed, 1])
    v = np.asarray(m.vertices, dtype=float).copy()
    rho = np.linalg.norm(v, axis=1)
    for _ in range(int(g.integers(3, 6))):
        n = g.normal(size=3)
        n /= np.linalg.norm(n)
        # the plane n . x = depth, depth at 75-90 % of the extent along n: vertices beyond it
        # move radially onto it (star-shaped map again, so the mesh stays closed)
        depth = g.uniform(0.75, 0.9) * float((v @ n).max())
        s = v @ n
        over = s > depth
        v[over] *= (depth / s[over])[:, None]
    del rho
    return trimesh.Trimesh(vertices=v, faces=m.faces, process=True)


def _lying_cylinder(r: float, length: float) -> trimesh.Trimesh:
    m = trimesh.creation.cylinder(radius=r, height=length, sections=_SECTIONS)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    return m


def _union(meshes) -> trimesh.Trimesh:
    return trimesh.boolean.union(meshes, engine="manifold")


def _difference(a, b) -> trimesh.Trimesh:
    return trimesh.boolean.difference([a, b], engine="manifold")


def pen_mesh(r, length, tip, clip: bool) -> trimesh.Trimesh:
    """Pen/marker along x: body (revolved, bevelled back end), cone tip, optional clip."""
    body_l = length - tip
    prof = [(0, 0), (0.85 * r, 0), (r, 0.15 * r), (r, body_l), (0.35 * r, length), (0, length)]
    m = _revolve(prof)
    m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    if clip:
        cl = 0.35 * body_l
        bar = trimesh.creation.box(extents=[cl, 0.35 * r + 0.002, 0.0025])
        # along the top of the body near the back end, 1.5 mm proud of the surface
        bar.apply_translation([0.1 * body_l + cl / 2, 0.0, r + 0.0012])
        stem = trimesh.creation.box(extents=[0.004, 0.35 * r + 0.002, 0.004])
        stem.apply_translation([0.1 * body_l + 0.002, 0.0, r - 0.0005])
        m = _union([m, bar, stem])
    return m


def prism_mesh(poly_xy: np.ndarray, t: float) -> trimesh.Trimesh:
    """Closed prism of a convex-or-star polygon (counter-clockwise, about the origin), height t."""
    p = np.asarray(poly_xy, dtype=float)
    n = len(p)
    bot = np.column_stack([p, np.zeros(n)])
    top = np.column_stack([p, np.full(n, t)])
    verts = np.vstack([bot, top, [[0, 0, 0], [0, 0, t]]])
    cb, ct = 2 * n, 2 * n + 1
    faces = []
    for i in range(n):
        j = (i + 1) % n
        faces += [[i, j, n + j], [i, n + j, n + i], [cb, j, i], [ct, n + i, n + j]]
    m = trimesh.Trimesh(vertices=verts, faces=np.asarray(faces), process=True)
    if m.volume < 0:
        m.invert()
    return m


def plate_mesh(a, b, t, n_exp) -> trimesh.Trimesh:
    """Superellipse prism |x/a|^n + |y/b|^n <= 1 of thickness t."""
    th = np.linspace(0.0, 2.0 * np.pi, 96, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    x = a * np.sign(c) * np.abs(c) ** (2.0 / n_exp)
    y = b * np.sign(s) * np.abs(s) ** (2.0 / n_exp)
    return prism_mesh(np.column_stack([x, y]), t)


def mug_mesh(r, h, wall, hr, ht) -> trimesh.Trimesh:
    """(outer cylinder U half-torus handle) minus the cavity cylinder (open at the top)."""
    outer = trimesh.creation.cylinder(radius=r, height=h, sections=_SECTIONS)
    outer.apply_translation([0, 0, h / 2])
    handle = trimesh.creation.torus(major_radius=hr, minor_radius=ht, major_sections=48,
                                    minor_sections=16)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([r, 0, 0.55 * h])
    cavity = trimesh.creation.cylinder(radius=r - wall, height=h, sections=_SECTIONS)
    cavity.apply_translation([0, 0, wall + h / 2 + 1e-4])
    return _difference(_union([outer, handle]), cavity)


def bowl_mesh(big_r, h, wall) -> trimesh.Trimesh:
    """Spherical-cap shell of rim radius R and height h on a foot of radius 0.45 R."""
    # sphere of radius rs through the rim (R, h) with its lowest point at (0, 0): rs = (R^2+h^2)/2h
    rs = (big_r**2 + h**2) / (2.0 * h)
    foot = 0.45 * big_r
    z_foot = rs - np.sqrt(rs**2 - foot**2)
    phis = np.linspace(np.arcsin(foot / rs), np.arcsin(big_r / rs) if h <= rs else np.pi / 2, 24)
    outer = [(rs * np.sin(p), rs - rs * np.cos(p) - z_foot) for p in phis]
    z_top = outer[-1][1]
    ri = rs - wall
    # inner surface: the same sphere shrunk by the wall, from the rim down to the axis
    z_in_bottom = wall
    phis_in = np.linspace(0.0, np.arcsin(min((big_r - wall) / ri, 1.0)), 24)
    inner = [(ri * np.sin(p), z_in_bottom + ri - ri * np.cos(p)) for p in phis_in]
    inner = [(x, z) for x, z in inner if z < z_top - 1e-4]
    prof = [(0, 0), (foot, 0)] + outer + [(inner[-1][0], z_top)] + inner[::-1]
    if prof[-1][0] != 0.0:
        prof.append((0, z_in_bottom))
    return _revolve(prof)


def tumbler_mesh(rb, rt, h, wall) -> trimesh.Trimesh:
    """Frustum cup with a cavity: outer frustum, cavity offset inwards by the wall."""
    ri_b, ri_t = rb - wall, rt - wall
    prof = [(0, 0), (rb, 0), (rt, h), (ri_t, h), (ri_b + (ri_t - ri_b) * wall / h, wall),
            (0, wall)]
    return _revolve(prof)


def tool_mesh(hr, hl, hx, hy, hz) -> trimesh.Trimesh:
    """Handle (lying cylinder along x) U head box at the +x end, head centred on the handle."""
    handle = _lying_cylinder(hr, hl)
    head = trimesh.creation.box(extents=[hx, hy, hz])
    head.apply_translation([hl / 2 - hx / 2 + 0.2 * hx, 0.0, 0.0])
    return _union([handle, head])


def tshape_mesh(l1, l2, w, t, kind: int) -> trimesh.Trimesh:
    """Two flat bars: l1 along x, l2 along y, joined at the middle (T) or the end (L) of bar 1."""
    a = trimesh.creation.box(extents=[l1, w, t])
    b = trimesh.creation.box(extents=[w, l2, t])
    xb = 0.0 if kind == 0 else l1 / 2 - w / 2
    b.apply_translation([xb, l2 / 2 - w / 2, 0.0])
    return _union([a, b])


def build_household_mesh(family: str, params: list[float]):
    """Mesh (object frame) and primitive description of a household family (module docstring).

    Returns (mesh, primitive_or_None) as ``procedural.build_family_mesh`` does.
    """
    if family not in HOUSEHOLD_FAMILIES:
        raise ValueError(
            f"unknown household family {family!r}; known: {sorted(HOUSEHOLD_FAMILIES)}")
    n_expected = HOUSEHOLD_FAMILIES[family]
    if len(params) != n_expected:
        raise ValueError(f"{family}: expected {n_expected} parameters, got {len(params)}")
    if not all(np.isfinite(params)):
        raise ValueError(f"{family}: parameters must be finite, got {params}")
    p = [float(v) for v in params]
    prim = None
    if family in ("blob", "small"):
        if family == "blob":
            a, b, c, e1, e2, amp, sd = p
        else:
            a, b, c, e1, amp, sd = p
            e2 = e1
        _lengths(family, [a, b, c])
        if not (0.2 <= e1 <= 2.0 and 0.2 <= e2 <= 2.0):
            raise ValueError(f"{family}: exponents {e1}, {e2} outside [0.2, 2]")
        if not 0.0 <= amp <= 0.4:
            raise ValueError(f"{family}: noise amplitude {amp} outside [0, 0.4]")
        mesh = blob_mesh(a, b, c, e1, e2, amp, _seed(family, sd))
    elif family == "rock":
        a, b, c, rough, sd = p
        _lengths(family, [a, b, c])
        if not 0.0 <= rough <= 0.3:
            raise ValueError(f"rock: roughness {rough} outside [0, 0.3]")
        mesh = rock_mesh(a, b, c, rough, _seed(family, sd))
    elif family == "rod":
        r, length = p
        _lengths(family, p)
        if length < 4 * r:
            raise ValueError(f"rod: length {length} below 4 radii ({r})")
        mesh = _lying_cylinder(r, length)
    elif family == "pen":
        r, length, tip, clip = p
        _lengths(family, [r, length, tip])
        if clip not in (0.0, 1.0):
            raise ValueError(f"pen: clip must be 0 or 1, got {clip}")
        if tip >= 0.5 * length:
            raise ValueError(f"pen: tip {tip} must be below half the length {length}")
        mesh = pen_mesh(r, length, tip, clip == 1.0)
    elif family == "plate":
        a, b, t, n_exp = p
        _lengths(family, [a, b, t])
        if not 2.0 <= n_exp <= 12.0:
            raise ValueError(f"plate: superellipse exponent {n_exp} outside [2, 12]")
        mesh = plate_mesh(a, b, t, n_exp)
    elif family == "book":
        _lengths(family, p)
        mesh = trimesh.creation.box(extents=p)
        mesh.apply_translation([0, 0, p[2] / 2])
        prim = ("box", tuple(p), (0.0, 0.0, p[2] / 2))
    elif family == "mug":
        r, h, wall, hr, ht = p
        _lengths(family, p)
        if not (wall < 0.5 * r and wall < 0.5 * h and ht < hr and hr + ht < 0.45 * h + r):
            raise ValueError(f"mug: inconsistent sizes {p}")
        mesh = mug_mesh(r, h, wall, hr, ht)
    elif family == "bowl":
        big_r, h, wall = p
        _lengths(family, p)
        if not (h <= big_r and wall < 0.5 * h):
            raise ValueError(f"bowl: need h <= R and wall < h / 2, got {p}")
        mesh = bowl_mesh(big_r, h, wall)
    elif family == "tumbler":
        rb, rt, h, wall = p
        _lengths(family, p)
        if not (wall < 0.5 * min(rb, rt) and wall < 0.5 * h):
            raise ValueError(f"tumbler: wall {wall} too thick for {p}")
        mesh = tumbler_mesh(rb, rt, h, wall)
    elif family == "tool":
        hr, hl, hx, hy, hz = p
        _lengths(family, p)
        if not (hy > 2 * hr and hx < 0.5 * hl):
            raise ValueError(f"tool: head {hx} x {hy} must be wider than the handle and short")
        mesh = tool_mesh(hr, hl, hx, hy, hz)
    else:  # tshape
        l1, l2, w, t, kind = p
        _lengths(family, [l1, l2, w, t])
        if kind not in (0.0, 1.0):
            raise ValueError(f"tshape: kind must be 0 (T) or 1 (L), got {kind}")
        if not (w < 0.5 * min(l1, l2)):
            raise ValueError(f"tshape: width {w} must be below half the bar lengths")
        mesh = tshape_mesh(l1, l2, w, t, int(kind))
    mesh = _bottom_centre(mesh)
    if prim is None and not mesh.is_watertight:
        raise ValueError(f"{family}: the mesh of {p} is not watertight")
    return mesh, prim


def draw_household(rng: np.random.Generator, family: str) -> tuple[str, float]:
    """One random (spec body, density kg/m^3) of a household family (ranges: module docstring)."""
    if family not in HOUSEHOLD_FAMILIES:
        raise ValueError(f"unknown household family {family!r}")
    u = rng.uniform

    def seed() -> int:
        return int(rng.integers(0, 2**31 - 1))

    if family == "blob":
        p = [u(0.025, 0.07), u(0.025, 0.07), u(0.025, 0.07), u(0.4, 1.6), u(0.4, 1.6),
             u(0.15, 0.40), seed()]
        rho = u(300, 900)
    elif family == "rock":
        a = u(0.02, 0.05)
        p = [a, a * u(0.5, 1.0), a * u(0.5, 1.0), u(0.08, 0.25), seed()]
        rho = u(1200, 2700)
    elif family == "rod":
        p = [u(0.004, 0.015), u(0.10, 0.30)]
        rho = u(300, 1200)
    elif family == "pen":
        p = [u(0.004, 0.011), u(0.10, 0.17), u(0.01, 0.025), float(rng.integers(0, 2))]
        rho = u(1100, 1600)
    elif family == "plate":
        p = [u(0.04, 0.12), u(0.04, 0.12), u(0.005, 0.015), u(2.0, 8.0)]
        rho = u(500, 2500)
    elif family == "book":
        p = [u(0.10, 0.25), u(0.08, 0.20), u(0.005, 0.040)]
        rho = u(500, 1000)
    elif family == "mug":
        p = [u(0.035, 0.05), u(0.07, 0.12), u(0.004, 0.007), u(0.022, 0.035), u(0.005, 0.008)]
        rho = u(1500, 2400)
    elif family == "bowl":
        big_r = u(0.05, 0.09)
        p = [big_r, min(u(0.04, 0.07), big_r), u(0.004, 0.008)]
        rho = u(800, 2400)
    elif family == "tumbler":
        rb = u(0.025, 0.04)
        p = [rb, rb + u(0.0, 0.02), u(0.07, 0.14), u(0.003, 0.006)]
        rho = u(800, 2000)
    elif family == "tool":
        p = [u(0.01, 0.018), u(0.12, 0.22), u(0.025, 0.04), u(0.06, 0.11), u(0.02, 0.035)]
        rho = u(500, 1500)
    elif family == "tshape":
        p = [u(0.08, 0.20), u(0.08, 0.20), u(0.02, 0.035), u(0.01, 0.025),
             float(rng.integers(0, 2))]
        rho = u(400, 1200)
    else:  # small
        ext, amp = u(0.03, 0.05), u(0.05, 0.2)
        a = ext / 2 / (1.0 + amp)
        p = [a, a * u(0.65, 1.0), a * u(0.65, 1.0), u(0.5, 1.4), amp, seed()]
        rho = u(700, 1200)
    body = f"{family}:" + ",".join(
        str(int(v)) if float(v).is_integer() and v >= 1 else f"{v:.4f}" for v in p
    )
    return body, float(rho)
