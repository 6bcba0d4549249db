"""The object model: mesh, collision pieces and rigid-body mass properties (paper Sec. IV-B, V-A).

Frame. Every object lives in its *object frame*: metres, z up in the resting pose on the table, the
origin at the bottom centre (x, y = centre of the axis-aligned bounding box, z = lowest point, so
the object rests on a table top at object-frame z = 0). Loaders normalise every mesh to this frame.

Mass properties of a homogeneous solid of density rho occupying the volume V:

    m = rho V,   c = (1/V) int_V p dV,   I_c = rho int_V (|r|^2 E - r r^T) dV,  r = p - c,

computed with the divergence theorem over the closed surface (trimesh ``mass_properties``) for
meshes and in closed form for the primitives. When a mass is given instead of a density, the
density is m / V (the inertia scales linearly with it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

#: Default density (kg/m^3) of a household object. Solid objects of 5-20 cm then weigh
#: 0.05-1.5 kg, like the paper's (F_g <= 20 N). Thin-walled objects (bowls, mugs) come out
#: lighter than their real counterparts; give ``;mass=...`` in the spec for those.
DEFAULT_DENSITY_KG_M3 = 500.0

#: Primitive kinds with closed-form signed distance and native MuJoCo collision geometry.
PRIMITIVE_KINDS = ("box", "sphere", "cylinder")


@dataclass(frozen=True)
class Primitive:
    """A primitive solid in the object frame (its centre at ``centre_object_m``, axes aligned).

    ``kind``: ``box`` (``size_m`` = full extents x, y, z), ``sphere`` (``size_m`` = (r,)),
    ``cylinder`` (``size_m`` = (r, h), axis along the object z axis).
    """

    kind: str
    size_m: tuple[float, ...]
    centre_object_m: tuple[float, float, float]


@dataclass
class ObjectModel:
    """A graspable rigid object in its object frame (see the module docstring).

    Attributes:
        name: short name (``box``, ``006_mustard_bottle``, file stem, ...).
        spec: the canonical spec string that ``load_object`` turns back into this object.
        mesh: surface mesh in the object frame (m), for display and voxel/SDF observations.
        mass_kg: mass (kg).
        com_object_m: centre of mass in the object frame (m), shape (3,).
        inertia_object: inertia tensor about the centre of mass, object-frame axes (kg m^2), (3, 3).
        collision_meshes: convex pieces (object frame, m) that the simulator collides with.
        primitive: the exact primitive for ``box``/``sphere``/``cylinder`` (native MuJoCo geometry
            and closed-form distances), else None.
        volume_m3: volume of the solid used for the mass properties (m^3).
        density_kg_m3: density used (kg/m^3).
        mesh_status: how the mass properties were obtained: ``primitive``, ``watertight``,
            ``closed-nonmanifold`` (every edge shared by an even number of faces: the surface
            is closed, the divergence theorem holds), ``repaired`` (holes filled), or
            ``open-hull`` (could not be closed: mass properties of the convex hull).
        source: where the geometry came from.
        licence: licence of the geometry.
    """

    name: str
    spec: str
    mesh: trimesh.Trimesh
    mass_kg: float
    com_object_m: np.ndarray
    inertia_object: np.ndarray
    collision_meshes: list[trimesh.Trimesh]
    primitive: Primitive | None = None
    volume_m3: float = 0.0
    density_kg_m3: float = DEFAULT_DENSITY_KG_M3
    mesh_status: str = "primitive"
    source: str = "procedural (tmd_torque.objects)"
    licence: str = "generated, no licence restrictions"
    meta: dict = field(default_factory=dict)

    @property
    def extents_m(self) -> np.ndarray:
        """Axis-aligned extents of the mesh in the object frame (m), shape (3,)."""
        return np.asarray(self.mesh.extents, dtype=float)

    @property
    def bounds_object_m(self) -> np.ndarray:
        """Axis-aligned bounds [[xmin, ymin, zmin], [xmax, ymax, zmax]] (m)."""
        return np.asarray(self.mesh.bounds, dtype=float)

    @property
    def weight_n(self) -> float:
        """F_g = m g with g = 9.81 m/s^2 (N)."""
        return float(self.mass_kg * 9.81)


def primitive_mass_properties(prim: Primitive, density_kg_m3: float):
    """Closed-form volume (m^3), com (m) and inertia about the com (kg m^2) of a primitive.

    box a x b x c:      V = abc,         I = m/12 diag(b^2+c^2, a^2+c^2, a^2+b^2)
    sphere r:           V = 4/3 pi r^3,  I = 2/5 m r^2 E
    cylinder r, h (z):  V = pi r^2 h,    I = diag(m(3r^2+h^2)/12, same, m r^2/2)
    """
    s = prim.size_m
    if prim.kind == "box":
        a, b, c = s
        vol = a * b * c
        m = density_kg_m3 * vol
        inertia = m / 12.0 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    elif prim.kind == "sphere":
        (r,) = s
        vol = 4.0 / 3.0 * np.pi * r**3
        m = density_kg_m3 * vol
        inertia = 0.4 * m * r * r * np.eye(3)
    elif prim.kind == "cylinder":
        r, h = s
        vol = np.pi * r * r * h
        m = density_kg_m3 * vol
        ixx = m * (3.0 * r * r + h * h) / 12.0
        inertia = np.diag([ixx, ixx, 0.5 * m * r * r])
    else:
        raise ValueError(f"unknown primitive kind {prim.kind!r}; expected one of {PRIMITIVE_KINDS}")
    return float(vol), np.asarray(prim.centre_object_m, dtype=float), inertia


def mesh_closure_status(mesh: trimesh.Trimesh) -> str:
    """``watertight``, ``closed-nonmanifold`` (every edge has an even face count) or ``open``."""
    if mesh.is_watertight:
        return "watertight"
    _, counts = np.unique(
        trimesh.grouping.hashable_rows(mesh.edges_sorted), return_counts=True
    )
    if len(counts) and np.all(counts % 2 == 0) and mesh.is_winding_consistent:
        return "closed-nonmanifold"
    return "open"


def mesh_mass_properties(mesh: trimesh.Trimesh, density_kg_m3: float):
    """Volume (m^3), com (m), inertia about com (kg m^2) and status of a (possibly repaired) mesh.

    A closed surface (watertight, or closed but non-manifold at a few pinched edges as in several
    YCB scans) is integrated directly. An open surface is first repaired (merge vertices, fill
    holes, fix normals); if it stays open, the convex hull's mass properties are used.

    Returns (volume_m3, com_object_m, inertia_object, status, mesh_used) where mesh_used is the
    input mesh, the repaired copy, or the input mesh (hull case).
    """
    status = mesh_closure_status(mesh)
    used = mesh
    if status == "open":
        rep = mesh.copy()
        rep.merge_vertices()
        trimesh.repair.fill_holes(rep)
        trimesh.repair.fix_normals(rep)
        if mesh_closure_status(rep) != "open":
            used, status = rep, "repaired"
    source = used if status != "open" else mesh.convex_hull
    if status == "open":
        status = "open-hull"
    vol = float(source.volume)
    if vol < 0.0:  # inverted winding: same solid, opposite orientation
        source = source.copy()
        source.invert()
        if used is not mesh:
            used = source
        vol = -vol
    if not np.isfinite(vol) or vol <= 1e-9:
        raise ValueError(f"mesh volume {vol:.3g} m^3 is not positive; cannot compute mass")
    props = source.mass_properties
    com = np.asarray(props.center_mass, dtype=float)
    inertia = np.asarray(props.inertia, dtype=float) / float(props.density) * density_kg_m3
    return vol, com, inertia, status, used
