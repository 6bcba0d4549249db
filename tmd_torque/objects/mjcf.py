"""MJCF pieces of an object for composing MuJoCo scenes (sampler, simulation of Sec. V-A).

The body frame is the object frame (bottom centre, z up). Inertia is given explicitly from the
``ObjectModel`` (``<inertial pos=com mass fullinertia>``), so MuJoCo's own mesh inertia is not
used. Collision: the exact primitive (box/sphere/cylinder geom, MuJoCo sizes are half extents)
or one mesh geom per convex piece, vertices/faces inline (no files). An optional visual mesh
geom (group 2, no collisions) carries the full surface mesh.

MuJoCo quaternions are (w, x, y, z); the API here takes ROS order (x, y, z, w) and converts.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.objects.model import ObjectModel


def _f(v: float) -> str:
    return f"{float(v):.12g}"


def _v(vs) -> str:
    return " ".join(_f(v) for v in np.asarray(vs, dtype=float).ravel())


def _check_name(name: str) -> None:
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "_-" for c in name):
        raise ValueError(f"MJCF name must be a non-empty [A-Za-z0-9_-] string, got {name!r}")


def object_mjcf_parts(
    obj: ObjectModel,
    name: str = "object",
    *,
    pos_m=(0.0, 0.0, 0.0),
    quat_xyzw=(0.0, 0.0, 0.0, 1.0),
    free: bool = True,
    visual: bool = False,
    friction: float = 0.9,
    rgba: str = "0.8 0.6 0.3 1",
) -> dict[str, str]:
    """``{"asset": ..., "body": ...}``: inner XML of ``<asset>``, a ``<body>`` for ``<worldbody>``.

    Args:
        obj: the object.
        name: body name; geoms are ``{name}_col{k}``, meshes ``{name}_hull{k}``.
        pos_m, quat_xyzw: pose of the object frame in the parent (world) frame.
        free: add a ``<freejoint name="{name}_free"/>``; False: the object is fixed.
        visual: add the surface mesh as a visual geom ``{name}_vis`` (group 2).
        friction: sliding friction of the object geoms (the hand's geoms have priority 1 and
            impose their own friction; this one applies against the table).
        rgba: colour of the collision geoms.
    """
    if not isinstance(obj, ObjectModel):
        raise ValueError(f"obj must be an ObjectModel, got {type(obj).__name__}")
    _check_name(name)
    pos = np.asarray(pos_m, dtype=float)
    quat = np.asarray(quat_xyzw, dtype=float)
    if pos.shape != (3,) or quat.shape != (4,) or not (
        np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))
    ):
        raise ValueError("pos_m must be 3 finite numbers and quat_xyzw 4 finite numbers")
    if abs(np.linalg.norm(quat) - 1.0) > 1e-6:
        raise ValueError(f"quat_xyzw must be a unit quaternion, norm {np.linalg.norm(quat)}")
    if not (np.isfinite(friction) and friction > 0):
        raise ValueError(f"friction must be positive, got {friction}")
    quat_wxyz = np.array([quat[3], quat[0], quat[1], quat[2]])
    inertia = obj.inertia_object
    full = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2],
            inertia[1, 2]]
    assets, geoms = [], []
    common = f'friction="{_f(friction)} 0.005 0.0001" rgba="{rgba}" density="0" group="3"'
    if obj.primitive is not None:
        p = obj.primitive
        c = _v(p.centre_object_m)
        if p.kind == "box":
            size = _v(0.5 * np.asarray(p.size_m))
        elif p.kind == "sphere":
            size = _v(p.size_m)
        else:  # cylinder: radius, half height
            size = _v([p.size_m[0], 0.5 * p.size_m[1]])
        geoms.append(f'<geom name="{name}_col0" type="{p.kind}" pos="{c}" size="{size}" {common}/>')
    else:
        for k, piece in enumerate(obj.collision_meshes):
            assets.append(
                f'<mesh name="{name}_hull{k}" vertex="{_v(piece.vertices)}" '
                f'face="{" ".join(str(int(i)) for i in np.asarray(piece.faces).ravel())}"/>'
            )
            geoms.append(f'<geom name="{name}_col{k}" type="mesh" mesh="{name}_hull{k}" {common}/>')
    if visual:
        assets.append(
            f'<mesh name="{name}_surface" vertex="{_v(obj.mesh.vertices)}" '
            f'face="{" ".join(str(int(i)) for i in np.asarray(obj.mesh.faces).ravel())}" '
            'inertia="shell"/>'
        )
        geoms.append(
            f'<geom name="{name}_vis" type="mesh" mesh="{name}_surface" contype="0" '
            f'conaffinity="0" group="2" density="0" rgba="{rgba}"/>'
        )
    body = [f'<body name="{name}" pos="{_v(pos)}" quat="{_v(quat_wxyz)}">']
    if free:
        body.append(f'  <freejoint name="{name}_free"/>')
    body.append(
        f'  <inertial pos="{_v(obj.com_object_m)}" mass="{_f(obj.mass_kg)}" '
        f'fullinertia="{_v(full)}"/>'
    )
    body.extend("  " + g for g in geoms)
    body.append("</body>")
    return {"asset": "\n".join(assets), "body": "\n".join(body)}
