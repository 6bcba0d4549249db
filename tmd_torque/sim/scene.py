"""The MuJoCo scene of the evaluation protocol (paper Sec. V-A): table, object, hand.

Composition
-----------
- **table**: a box whose top face is the plane world z = 0, on a *mocap* body, so that
  "removing the table" is moving it ``table_drop_m`` down in ``mjData`` (``mocap_pos``): the
  model is never edited at run time and a saved state (``mj_getState``) restores the table too.
- **object**: a free body whose frame is the object frame of ``tmd_torque.objects`` (bottom
  centre, z up); it starts in its resting pose, the object frame's z = 0 at the table top (plus a
  tiny drop gap). Mass, centre of mass and inertia tensor come from the ``ObjectModel``
  (``<inertial fullinertia>``), the collision geometry from its convex pieces (as MuJoCo meshes)
  or, for ``box``/``sphere``/``cylinder``, from the exact primitive.
- **hand**: ``tmd_torque.hand.mjcf.hand_mjcf_parts`` with a mocap palm, the 12 impedance
  position actuators ``tau = k_p (q_d - q) - k_d qdot`` (Eq. 8) and gravity-compensated links.

Contact filtering (``contype``/``conaffinity`` bits): hand geoms bit 1 (the hand model's
default), table bit 2, object bits 1 and 2. So object-hand and object-table collide, table-hand
never. Priorities: the hand's geoms carry priority 1 and thus set friction, condim, solref and
solimp of all hand-object contacts; the object (priority 0) and the table mix by MuJoCo's rules.

Run-time change to the hand model: ``actuator_ctrllimited`` is cleared. The hand model limits
the set-point ``ctrl = q_d`` to the joint range, but Eq. 8 puts q_d = tau / k_p + q_m beyond the
joint range whenever a finger presses on the object near its limit (e.g. q_m = 80 deg, tau =
1.6 N m, k_p = 5 N m/rad gives q_d = 98 deg > 86 deg); clipping it would silently lower the
commanded torque. The real impedance controller has no such clip; the torque stays limited by
the actuators' ``forcerange`` (the hand's torque limits) and the joints by their ranges.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    FINGER_NAMES,
    JOINT_NAMES,
    HandDescription,
    default_hand,
)
from tmd_torque.hand.mjcf import hand_mjcf_parts
from tmd_torque.objects.model import ObjectModel
from tmd_torque.sim.settings import SimSettings

TABLE_BODY = "table"
TABLE_GEOM = "table_col"
OBJECT_BODY = "object"
OBJECT_JOINT = "object_free"
OBJECT_GEOM_PREFIX = "object_col_"
#: contype/conaffinity bits, see the module docstring
HAND_BIT, TABLE_BIT = 1, 2
OBJECT_BITS = HAND_BIT | TABLE_BIT


def _f(v: float) -> str:
    return f"{float(v):.9g}"


def _v(vs) -> str:
    return " ".join(_f(v) for v in np.ravel(vs))


def _check_object(obj: ObjectModel) -> None:
    if not isinstance(obj, ObjectModel):
        raise ValueError(f"obj must be an ObjectModel, got {type(obj).__name__}")
    if not (np.isfinite(obj.mass_kg) and obj.mass_kg > 0.0):
        raise ValueError(f"object mass must be finite and > 0, got {obj.mass_kg!r}")
    com = np.asarray(obj.com_object_m, dtype=float)
    inertia = np.asarray(obj.inertia_object, dtype=float)
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise ValueError(f"object com must be a finite (3,) vector, got {com!r}")
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)):
        raise ValueError("object inertia must be a finite (3, 3) matrix")
    if not np.allclose(inertia, inertia.T, atol=1e-12 + 1e-9 * np.abs(inertia).max()):
        raise ValueError("object inertia must be symmetric")
    if np.linalg.eigvalsh(inertia).min() <= 0.0:
        raise ValueError("object inertia must be positive definite")
    if obj.primitive is None and not obj.collision_meshes:
        raise ValueError(f"object {obj.name!r} has neither a primitive nor collision meshes")


def _object_xml(obj: ObjectModel, settings: SimSettings) -> tuple[str, str]:
    """(asset xml, geoms xml) of the object's collision geometry in the object frame."""
    assets, geoms = [], []
    prim = obj.primitive
    if prim is not None:
        c = prim.centre_object_m
        if prim.kind == "box":
            size = 0.5 * np.asarray(prim.size_m)
            geoms.append(f'<geom name="{OBJECT_GEOM_PREFIX}0" class="tmd_object" type="box" '
                         f'pos="{_v(c)}" size="{_v(size)}"/>')
        elif prim.kind == "sphere":
            geoms.append(f'<geom name="{OBJECT_GEOM_PREFIX}0" class="tmd_object" type="sphere" '
                         f'pos="{_v(c)}" size="{_f(prim.size_m[0])}"/>')
        elif prim.kind == "cylinder":
            r, h = prim.size_m
            geoms.append(f'<geom name="{OBJECT_GEOM_PREFIX}0" class="tmd_object" '
                         f'type="cylinder" pos="{_v(c)}" size="{_f(r)} {_f(0.5 * h)}"/>')
        else:
            raise ValueError(f"unknown primitive kind {prim.kind!r}")
    else:
        for k, piece in enumerate(obj.collision_meshes):
            verts = np.asarray(piece.vertices, dtype=float)
            faces = np.asarray(piece.faces, dtype=int)
            if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) < 4:
                raise ValueError(f"collision piece {k} of {obj.name!r} has < 4 vertices")
            if not np.all(np.isfinite(verts)):
                raise ValueError(f"collision piece {k} of {obj.name!r} has non-finite vertices")
            assets.append(
                f'<mesh name="object_piece_{k}" inertia="convex" vertex="{_v(verts)}" '
                f'face="{" ".join(str(int(i)) for i in faces.ravel())}"/>'
            )
            geoms.append(f'<geom name="{OBJECT_GEOM_PREFIX}{k}" class="tmd_object" type="mesh" '
                         f'mesh="object_piece_{k}"/>')
    return "\n".join(assets), "\n".join(geoms)


def _inertial_xml(obj: ObjectModel) -> str:
    i = np.asarray(obj.inertia_object, dtype=float)
    full = (i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2])
    return (f'<inertial pos="{_v(obj.com_object_m)}" mass="{_f(obj.mass_kg)}" '
            f'fullinertia="{_v(full)}"/>')


def object_rest_z_m(obj: ObjectModel) -> float:
    """Height of the object frame origin above the table top when the object rests (m).

    The object frame has z = 0 at the lowest point (``tmd_torque.objects``); the collision
    geometry decides where it touches the table, so the offset is -min z of the collision pieces
    (0 for a well-formed object)."""
    if obj.primitive is not None:
        prim = obj.primitive
        half_z = {"box": 0.5 * prim.size_m[-1], "sphere": prim.size_m[0],
                  "cylinder": 0.5 * prim.size_m[-1]}[prim.kind]
        return float(-(prim.centre_object_m[2] - half_z))
    return float(-min(np.asarray(p.vertices)[:, 2].min() for p in obj.collision_meshes))


def support_box(obj: ObjectModel, settings: SimSettings) -> tuple[np.ndarray, np.ndarray]:
    """The object's support top (object frame of the resting pose, m): (centre_xy (2,),
    half_xy (2,)) of the box whose top face is z = 0. The table (``pedestal_rim_m`` = 0): the
    table's half extents around the origin; a pedestal: the box of the settings' "Support"
    section, centred under the centre of mass, grown by ``PEDESTAL_GROWTH`` until the object
    rests on it (``_rests_on``), or the table (centre 0) where none carries it."""
    hx, hy, _ = settings.table_half_extents_m
    if settings.pedestal_rim_m <= 0.0:
        return np.zeros(2), np.array([hx, hy], dtype=float)
    c = np.asarray(obj.com_object_m, dtype=float)[:2]
    lo, hi = np.asarray(obj.bounds_object_m, dtype=float)[:, :2]
    e = np.minimum(c - lo, hi - c)
    half = np.minimum(settings.pedestal_max_frac * e, e - settings.pedestal_rim_m)
    half = np.minimum(np.maximum(half, settings.pedestal_min_half_m), [hx, hy])
    # the resting pose must hold on the pedestal: grow it until the centre of mass lies over
    # the object's bottom that it carries (else the table)
    bottom = _bottom_points_xy(obj)
    table = np.array([hx, hy], dtype=float)
    while not _rests_on(bottom, c, half):
        if np.all(half >= table):
            return np.zeros(2), table
        half = np.minimum(PEDESTAL_GROWTH * half, table)
    return c, half


#: ``support_box``: the pedestal grows by this factor until the object rests on it
PEDESTAL_GROWTH = 1.5
#: the bottom points: within this height of the lowest point (m); the centre of mass must lie
#: this far inside their convex hull, or on their line and this far inside its ends (m)
BOTTOM_HEIGHT_M = 0.001
REST_MARGIN_M = 0.001


def _bottom_points_xy(obj: ObjectModel) -> np.ndarray:
    """(n, 2) xy of the object's surface points (mesh subdivided to <= 3 mm edges) within
    ``BOTTOM_HEIGHT_M`` of its lowest point: where it touches a flat support."""
    import trimesh

    v, _ = trimesh.remesh.subdivide_to_size(np.asarray(obj.mesh.vertices),
                                            np.asarray(obj.mesh.faces), max_edge=0.003,
                                            max_iter=14)
    v = np.asarray(v, dtype=float)
    return v[v[:, 2] <= v[:, 2].min() + BOTTOM_HEIGHT_M, :2]


def _rests_on(bottom_xy: np.ndarray, c_xy: np.ndarray, half_xy: np.ndarray) -> bool:
    """Does the centre of mass c lie at least ``REST_MARGIN_M`` inside the convex hull of the
    bottom points over the pedestal top |p - c| <= half (its support polygon)?"""
    from scipy.spatial import ConvexHull, QhullError

    p = bottom_xy[np.all(np.abs(bottom_xy - c_xy) <= half_xy, axis=1)]
    if len(p) < 2:
        return False
    # a line contact (a rod or a pen lying: rolling is neutral): c on the line, inside its
    # ends by the margin
    m = p.mean(axis=0)
    _, sv, vt = np.linalg.svd(p - m, full_matrices=False)
    across = (p - m) @ vt[-1]
    if np.ptp(across) < REST_MARGIN_M:
        along = (p - m) @ vt[0]
        t = (c_xy - m) @ vt[0]
        return bool(abs((c_xy - m) @ vt[-1]) <= REST_MARGIN_M
                    and along.min() + REST_MARGIN_M <= t <= along.max() - REST_MARGIN_M)
    try:
        hull = ConvexHull(p)
    except (QhullError, ValueError):
        return False
    # hull.equations: n . x + offset <= 0 inside; the distance of c inside each facet
    return bool(np.all(-(hull.equations[:, :2] @ c_xy + hull.equations[:, 2])
                       >= REST_MARGIN_M))


def scene_xml(obj: ObjectModel, settings: SimSettings = SimSettings(),
              hand: HandDescription | None = None) -> str:
    """The MJCF text of the scene (see the module docstring)."""
    _check_object(obj)
    if not isinstance(settings, SimSettings):
        raise ValueError(f"settings must be SimSettings, got {type(settings).__name__}")
    hand = default_hand() if hand is None else hand
    parts = hand_mjcf_parts(hand, mocap_base=True, kp=float(settings.k_p_nm_per_rad),
                            kd=float(settings.k_d_nms_per_rad), gravcomp=True)
    obj_assets, obj_geoms = _object_xml(obj, settings)
    _, _, hz = settings.table_half_extents_m
    (cx, cy), (hx, hy) = support_box(obj, settings)
    z0 = object_rest_z_m(obj) + settings.object_drop_gap_m
    return f"""<mujoco model="tmd_sim_{obj.name}">
{parts["compiler"]}
<option timestep="{_f(settings.timestep_s)}" integrator="implicitfast" cone="elliptic"
        impratio="10" gravity="0 0 {_f(-settings.gravity_m_s2)}"/>
<default>
{parts["default"]}
<default class="tmd_object">
  <geom contype="{OBJECT_BITS}" conaffinity="{OBJECT_BITS}" condim="3" group="3" density="0"
        friction="{_f(settings.object_friction)} 0.005 0.0001" rgba="0.3 0.7 0.3 0.6"/>
</default>
<default class="tmd_table">
  <geom contype="{TABLE_BIT}" conaffinity="{TABLE_BIT}" condim="3" group="3"
        friction="{_f(settings.table_friction)} 0.005 0.0001" rgba="0.6 0.5 0.4 1"/>
</default>
</default>
<asset>
{parts["asset"]}
{obj_assets}
</asset>
<worldbody>
<light name="scene_light" pos="0 0 1.5" dir="0 0 -1"/>
<body name="{TABLE_BODY}" mocap="true" pos="0 0 {_f(-hz)}">
  <geom name="{TABLE_GEOM}" class="tmd_table" type="box" size="{_f(hx)} {_f(hy)} {_f(hz)}"{
      "" if settings.pedestal_rim_m <= 0.0 else f' pos="{_f(cx)} {_f(cy)} 0"'}/>
</body>
<body name="{OBJECT_BODY}" pos="0 0 {_f(z0)}">
  <freejoint name="{OBJECT_JOINT}"/>
  {_inertial_xml(obj)}
  {obj_geoms}
</body>
{parts["worldbody"]}
</worldbody>
<contact>
{parts["contact"]}
</contact>
<equality>
{parts["equality"]}
</equality>
<actuator>
{parts["actuator"]}
</actuator>
<sensor>
{parts["sensor"]}
</sensor>
</mujoco>
"""


@dataclass
class Scene:
    """A compiled scene and the indices the protocol needs (MuJoCo ids and addresses)."""

    model: mujoco.MjModel
    xml: str
    obj: ObjectModel
    settings: SimSettings
    hand: HandDescription
    object_body_id: int
    object_qpos_adr: int  # 7 entries: position (3), quaternion wxyz (4)
    object_dof_adr: int  # 6 entries
    object_geom_ids: np.ndarray
    table_mocap_id: int
    table_geom_id: int
    palm_mocap_id: int
    palm_body_id: int
    #: (12,) actuator ids in ACTUATED_JOINT_NAMES order
    actuator_ids: np.ndarray
    #: (12,) qpos / dof addresses of the actuated joints; (16,) of all hand joints
    actuated_qpos_adr: np.ndarray
    actuated_dof_adr: np.ndarray
    full_qpos_adr: np.ndarray
    #: geom id -> finger index 0..3 (-1 for the palm and non-hand geoms), for all geoms
    geom_finger: np.ndarray
    #: True for the hand's collision geoms
    hand_geom_mask: np.ndarray
    object_rest_pos_world_m: np.ndarray  # (3,) object frame origin at rest (before noise)

    @property
    def object_mass_kg(self) -> float:
        return float(self.model.body_mass[self.object_body_id])


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"scene has no {kind.name} named {name!r}")
    return int(i)


def build_scene(obj: ObjectModel, settings: SimSettings = SimSettings(),
                hand: HandDescription | None = None) -> Scene:
    """Compile the scene of ``obj`` (see the module docstring) and look up its indices."""
    hand = default_hand() if hand is None else hand
    xml = scene_xml(obj, settings, hand)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ValueError(f"the scene of object {obj.name!r} does not compile: {exc}") from exc
    model.actuator_ctrllimited[:] = 0  # see the module docstring

    ob = mujoco.mjtObj
    object_body = _id(model, ob.mjOBJ_BODY, OBJECT_BODY)
    jnt = _id(model, ob.mjOBJ_JOINT, OBJECT_JOINT)
    table_body = _id(model, ob.mjOBJ_BODY, TABLE_BODY)
    palm_body = _id(model, ob.mjOBJ_BODY, hand.palm.name)
    act = np.array([_id(model, ob.mjOBJ_ACTUATOR, n) for n in ACTUATED_JOINT_NAMES])
    jids = np.array([_id(model, ob.mjOBJ_JOINT, n) for n in JOINT_NAMES])
    act_jids = np.array([_id(model, ob.mjOBJ_JOINT, n) for n in ACTUATED_JOINT_NAMES])
    for a, j in zip(act, act_jids, strict=True):
        if model.actuator_trnid[a, 0] != j:
            raise ValueError(f"actuator {mujoco.mj_id2name(model, ob.mjOBJ_ACTUATOR, a)} does "
                             "not drive its joint")
    object_geoms = np.flatnonzero(model.geom_bodyid == object_body)

    # finger of each geom: walk up the body tree to a body whose joint is f{i}_j0
    finger_of_body = np.full(model.nbody, -1, dtype=int)
    root_joint = {_id(model, ob.mjOBJ_JOINT, f"{f}_j0"): i for i, f in enumerate(FINGER_NAMES)}
    for b in range(model.nbody):
        c = b
        while c > 0:
            j0, nj = model.body_jntadr[c], model.body_jntnum[c]
            hit = [root_joint[j] for j in range(j0, j0 + nj) if j in root_joint]
            if hit:
                finger_of_body[b] = hit[0]
                break
            c = model.body_parentid[c]
    geom_finger = finger_of_body[model.geom_bodyid]
    hand_bodies = np.zeros(model.nbody, dtype=bool)
    hand_bodies[palm_body] = True
    hand_bodies[finger_of_body >= 0] = True
    hand_geom_mask = hand_bodies[model.geom_bodyid] & (
        (model.geom_contype != 0) | (model.geom_conaffinity != 0))
    if np.any((model.geom_contype[hand_geom_mask] | model.geom_conaffinity[hand_geom_mask])
              & TABLE_BIT):
        raise ValueError("hand collision geoms use the table's contact bit; the table would "
                         "collide with the hand")

    return Scene(
        model=model,
        xml=xml,
        obj=obj,
        settings=settings,
        hand=hand,
        object_body_id=object_body,
        object_qpos_adr=int(model.jnt_qposadr[jnt]),
        object_dof_adr=int(model.jnt_dofadr[jnt]),
        object_geom_ids=object_geoms,
        table_mocap_id=int(model.body_mocapid[table_body]),
        table_geom_id=_id(model, ob.mjOBJ_GEOM, TABLE_GEOM),
        palm_mocap_id=int(model.body_mocapid[palm_body]),
        palm_body_id=palm_body,
        actuator_ids=act,
        actuated_qpos_adr=model.jnt_qposadr[act_jids].astype(int),
        actuated_dof_adr=model.jnt_dofadr[act_jids].astype(int),
        full_qpos_adr=model.jnt_qposadr[jids].astype(int),
        geom_finger=geom_finger.astype(int),
        hand_geom_mask=hand_geom_mask,
        object_rest_pos_world_m=np.array([0.0, 0.0, object_rest_z_m(obj)]),
    )
