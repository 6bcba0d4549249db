"""Signed distance, closest surface point and outward normal of an object (paper Sec. IV-B).

For a point p and a solid S with boundary dS:

    d(p)  = +min_{c in dS} |p - c|   if p is outside S,   -min_{c in dS} |p - c|   inside,
    c(p)  = argmin_{c in dS} |p - c|,
    n(p)  = (p - c) / d   for |d| > eps  (the gradient of d: the outward normal at c),
            face normal at c otherwise (p on the surface).

Which surface. ``surface="collision"`` (default) uses the geometry the simulator collides with,
so that the contacts found after closing the fingers in MuJoCo are the contacts the optimizer
sees: the exact primitive (closed forms below) or the union of the convex collision pieces
(d = min over pieces, exact outside the union; inside it is the deepest piece's depth).
``surface="mesh"`` uses the object's surface mesh (sign from ray containment).

Closed forms (c0 the centre, h the half extents, r the radius):
    sphere:   d = |p - c0| - r
    box:      q = |p - c0| - h;  d = |max(q, 0)| + min(max_k q_k, 0)
    cylinder: q = (rho - r, |z - z0| - h/2);  same combination in 2-D.
Convex piece: inside, d = max_j (n_j . (p - v_j)) over the face planes (exact for convex solids);
outside, the distance to the nearest triangle (trimesh.proximity.closest_point, whose r-tree
search can return a triangle up to a few micrometres farther than the nearest one; immaterial
at the 1 mm contact threshold).
"""

from __future__ import annotations

import numpy as np
import trimesh

from tmd_torque.objects.model import ObjectModel, Primitive

_EPS_M = 1e-9


def _as_points(points_object_m) -> np.ndarray:
    p = np.asarray(points_object_m, dtype=float)
    if p.ndim == 1 and p.shape == (3,):
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3); got {np.shape(points_object_m)}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or inf")
    return p


def _box(prim: Primitive, p: np.ndarray):
    c0 = np.asarray(prim.centre_object_m)
    h = 0.5 * np.asarray(prim.size_m)
    r = p - c0
    q = np.abs(r) - h
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    d = outside + inside
    sgn = np.where(r >= 0.0, 1.0, -1.0)
    closest = np.clip(r, -h, h)
    # points inside (or on the surface): project onto the nearest face (largest q)
    k = np.argmax(q, axis=1)
    inn = d <= 0.0
    rows = np.nonzero(inn)[0]
    closest[rows, k[rows]] = sgn[rows, k[rows]] * h[k[rows]]
    face_n = np.zeros_like(p)
    face_n[np.arange(len(p)), k] = sgn[np.arange(len(p)), k]
    return d, closest + c0, face_n


def _sphere(prim: Primitive, p: np.ndarray):
    c0 = np.asarray(prim.centre_object_m)
    (rad,) = prim.size_m
    r = p - c0
    rho = np.linalg.norm(r, axis=1)
    u = np.where(rho[:, None] > _EPS_M, r / np.maximum(rho, _EPS_M)[:, None], [0.0, 0.0, 1.0])
    return rho - rad, c0 + rad * u, u


def _cylinder(prim: Primitive, p: np.ndarray):
    c0 = np.asarray(prim.centre_object_m)
    rad, height = prim.size_m
    hh = 0.5 * height
    r = p - c0
    rho = np.linalg.norm(r[:, :2], axis=1)
    u = np.where(
        rho[:, None] > _EPS_M, r[:, :2] / np.maximum(rho, _EPS_M)[:, None], [1.0, 0.0]
    )
    sz = np.where(r[:, 2] >= 0.0, 1.0, -1.0)
    q = np.stack([rho - rad, np.abs(r[:, 2]) - hh], axis=1)
    d = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
    rho_c = np.minimum(rho, rad)
    z_c = np.clip(r[:, 2], -hh, hh)
    inn = d <= 0.0
    side = q[:, 0] >= q[:, 1]
    rho_c = np.where(inn & side, rad, rho_c)
    z_c = np.where(inn & ~side, sz * hh, z_c)
    closest = np.column_stack([rho_c * u[:, 0], rho_c * u[:, 1], z_c]) + c0
    face_n = np.where(
        side[:, None],
        np.column_stack([u, np.zeros(len(p))]),
        np.column_stack([np.zeros((len(p), 2)), sz]),
    )
    return d, closest, face_n


_PRIMITIVE_FNS = {"box": _box, "sphere": _sphere, "cylinder": _cylinder}


def _convex_piece(piece: trimesh.Trimesh, p: np.ndarray, chunk: int = 4096):
    """Signed distance, closest point and face normal for a convex piece."""
    n_f = np.asarray(piece.face_normals)
    v_f = np.asarray(piece.triangles[:, 0, :])
    off = np.einsum("ij,ij->i", n_f, v_f)
    plane = np.empty(len(p))
    j_plane = np.empty(len(p), dtype=np.int64)
    for s in range(0, len(p), chunk):
        h = p[s : s + chunk] @ n_f.T - off
        j_plane[s : s + chunk] = np.argmax(h, axis=1)
        plane[s : s + chunk] = h[np.arange(len(h)), j_plane[s : s + chunk]]
    closest, dist, tri = trimesh.proximity.closest_point(piece, p)
    closest, face_n = np.array(closest), n_f[tri]
    inside = plane < 0.0
    # inside a convex solid the foot point on the nearest face plane lies on that face
    closest[inside] = p[inside] - plane[inside, None] * n_f[j_plane[inside]]
    face_n[inside] = n_f[j_plane[inside]]
    d = np.where(inside, plane, dist)
    return d, closest, face_n


def _mesh_surface(mesh: trimesh.Trimesh, p: np.ndarray):
    closest, dist, tri = trimesh.proximity.closest_point(mesh, p)
    inside = mesh.contains(p)
    d = np.where(inside, -dist, dist)
    return d, np.asarray(closest), np.asarray(mesh.face_normals)[tri]


def _query(obj: ObjectModel, p: np.ndarray, surface: str):
    if surface == "mesh":
        return _mesh_surface(obj.mesh, p)
    if surface != "collision":
        raise ValueError(f"surface must be 'collision' or 'mesh'; got {surface!r}")
    if obj.primitive is not None:
        return _PRIMITIVE_FNS[obj.primitive.kind](obj.primitive, p)
    if not obj.collision_meshes:
        raise ValueError(f"object {obj.name!r} has no collision meshes")
    best = None
    for piece in obj.collision_meshes:
        res = _convex_piece(piece, p)
        if best is None:
            best = res
            continue
        take = res[0] < best[0]
        best = tuple(np.where(take[:, None] if b.ndim == 2 else take, r, b)
                     for r, b in zip(res, best, strict=True))
    return best


def closest_point_and_normal(obj: ObjectModel, points_object_m, surface: str = "collision"):
    """Closest surface point, outward normal and signed distance (object frame, m).

    Args:
        obj: the object.
        points_object_m: query points (N, 3) in the object frame (m).
        surface: ``collision`` (what the simulator collides with; default) or ``mesh``.

    Returns:
        closest_object_m (N, 3), n_object (N, 3) unit outward normals, d_m (N,) signed distance
        (positive outside). The normal is the gradient of d, (p - c) / d, where |d| > 1e-7 m and
        the face normal at c on the surface.
    """
    p = _as_points(points_object_m)
    d, closest, face_n = _query(obj, p, surface)
    diff = p - closest
    use_grad = np.abs(d) > 1e-7
    n = np.where(use_grad[:, None], diff / np.where(use_grad, d, 1.0)[:, None], face_n)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    return closest, n, d


def signed_distance(obj: ObjectModel, points_object_m, surface: str = "collision") -> np.ndarray:
    """Signed distance d(p) (m) of points (N, 3) in the object frame; positive outside."""
    p = _as_points(points_object_m)
    return _query(obj, p, surface)[0]
