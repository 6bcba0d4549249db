"""The simulated evaluation protocol of the paper (Sec. V-A) and the F'_g sweep (Sec. V-B).

One run of a grasp (h, q) with a torque source and a gravitational force F_g:

1. **Table.** The object stands on the table in its resting pose (object z up; tiny seeded pose
   noise, see ``tmd_torque.sim.settings``) and settles for ``settle_on_table_s``.
2. **Approach.** The mocap palm starts ``closing_distance_m + approach_clearance_m`` back along
   the grasp's approach direction a (object frame, ``Grasp.approach_dir_object``) from the grasp
   pose and moves along a at ``approach_speed_m_s`` to the grasp pose

       p_hand(s) = p_grasp - (d_close + d_clear - s) a,   s = v t.

3. **Closing (last 2 cm).** The fingers start in a pre-shape opened by ``open_offset_rad`` at the
   flexion joints (j1, j2; abduction j0 at the grasp's value) and close simultaneously: over the
   last d_close of the approach the flexion set-points move linearly to the grasp's q, then on at
   the same joint speed omega = open_offset v / d_close up to ``close_overshoot_rad`` beyond it.
   A finger stops closing when any of its links touches the object: its set-point becomes
   q_measured + tau_touch / k_p on the flexion joints (a light touch). After the last finger
   touched or the overshoot was reached the hand settles (``close_settle_s``) and the measured
   joint angles are the grasp, ``q_closed`` (12). The object pose at this moment, P_0, is the
   reference of all deviations ("before applying the torques").
4. **Torques.** The torque source gives tau (12) for F_g and the closed grasp; the impedance
   set-point is Eq. (8), q_d = clamp(tau) / k_p + q_m with q_m = q_closed
   (``tmd_torque.control.impedance.setpoint_q_d``), and the actuators apply
   tau = k_p (q_d - q) - k_d qdot. The table still carries the object for ``torque_on_table_s``.
5. **Weight.** The table is removed (moved ``table_drop_m`` down) and the object's net weight is
   F (= F_g for ``run_grasp``, F'_g in the sweep): gravity m g plus the constant force
   (m g - F) e_z at the centre of mass (see ``settings``). After ``hold_time_s`` the deviations of
   the object from P_0 are measured:

       translation = |c_1 - c_0| (centre of mass, mm),
       rotation    = angle(R_0^T R_1) = arccos((tr(R_0^T R_1) - 1) / 2) (deg).

   The grasp **breaks** when the centre of mass moves more than ``break_drop_m`` (6 mm) down
   along gravity at any time of the weight phase: drop(t) = e_z . (c_0 - c(t)) > 6 mm
   (with ``stop_at_break`` the phase ends there).

Sweep (Sec. V-B): the torques are computed once for F_g; every F' in {0, step, 2 step, ...}
up to F_g + 10 N re-runs only step 5, from the saved MuJoCo state after step 4
(``mj_getState``/``mj_setState`` with the full integration state, warm start included, so every
weight phase starts from bit-identical state and the result of one F' does not depend on the
others). F'_g is the largest tested F' at which the grasp does not break.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.bounds import finite_vector  # noqa: F401 (re-exported: callers import it here)
from tmd_torque.control.impedance import setpoint_q_d
from tmd_torque.grasps.format import Grasp
from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    FINGER_NAMES,
    N_ACTUATED,
    TAU_MAX_NM,
    TAU_MIN_NM,
    actuated_to_full,
)
from tmd_torque.objects.model import ObjectModel
from tmd_torque.sim.scene import Scene, build_scene
from tmd_torque.sim.settings import SimSettings

log = logging.getLogger(__name__)

_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION
#: indices of the flexion (j1, j2) and abduction (j0) actuated joints
_FLEX = np.array([i for i, n in enumerate(ACTUATED_JOINT_NAMES) if not n.endswith("_j0")])
_ABD = np.array([i for i, n in enumerate(ACTUATED_JOINT_NAMES) if n.endswith("_j0")])
#: finger index (0..3) of each actuated joint
_ACT_FINGER = np.array([FINGER_NAMES.index(n.split("_")[0]) for n in ACTUATED_JOINT_NAMES])


def quat_wxyz_to_matrix(q) -> np.ndarray:
    """Rotation matrix of a MuJoCo quaternion (w, x, y, z), normalised first.

    The arithmetic of ``scipy.spatial.transform.Rotation.from_quat(xyzw).as_matrix()`` term by
    term (the same numbers: test/test_sim.py checks bit equality on random quaternions), on
    scalars: the weight phase calls it after every control step, where SciPy's array
    machinery cost 34 us a call (5 % of a dataset's labelling time)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.array([[x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw)],
                     [2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw)],
                     [2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2]])


def _quat_xyzw_to_wxyz(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return np.array([q[3], q[0], q[1], q[2]])


def _yaw_rad(R) -> float:  # noqa: N803
    """Heading of a rotation: the angle of its x axis projected on the world xy plane (the
    y axis where x is vertical)."""
    R = np.asarray(R, dtype=float)
    v = R[:, 0] if np.hypot(R[0, 0], R[1, 0]) > 1e-6 else R[:, 1]
    return float(math.atan2(v[1], v[0]))


def rotation_angle_deg(R_0, R_1) -> float:  # noqa: N803
    """angle(R_0^T R_1) = arccos((tr(R_0^T R_1) - 1) / 2) in degrees (0..180)."""
    c = (np.trace(np.asarray(R_0).T @ np.asarray(R_1)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


@dataclass
class SimContact:
    """One hand-object contact of MuJoCo at the closed grasp.

    ``p_hand_m``: contact point in the hand (palm) frame (m); ``n_hand``: the object's outward
    surface normal there, hand frame (ARCHITECTURE.md); ``depth_m``: penetration (>= 0);
    ``f_normal_n``: MuJoCo's normal contact force (N); ``finger``: ``f1``..``f4`` or ``palm``."""

    finger: str
    body: str
    geom: str
    p_hand_m: np.ndarray
    n_hand: np.ndarray
    depth_m: float
    f_normal_n: float

    def to_dict(self) -> dict:
        return {"finger": self.finger, "body": self.body, "geom": self.geom,
                "p_hand_m": [float(v) for v in self.p_hand_m],
                "n_hand": [float(v) for v in self.n_hand],
                "depth_m": float(self.depth_m), "f_normal_n": float(self.f_normal_n)}


@dataclass
class ClosedGrasp:
    """The grasp after the fingers closed on the object (protocol step 3).

    Poses: ``p_*_m`` positions (m), ``quat_xyzw_*`` quaternions (ROS order). ``T_object_hand``
    here is the *actual* relative pose at closing (the object may have been nudged by the
    fingers); ``grasp`` is the nominal input grasp."""

    grasp: Grasp
    obj: ObjectModel
    q_closed_rad: np.ndarray  # (12,) ACTUATED_JOINT_NAMES
    q_closed_full_rad: np.ndarray  # (16,) JOINT_NAMES
    p_world_object_m: np.ndarray
    quat_xyzw_world_object: np.ndarray
    p_world_hand_m: np.ndarray
    quat_xyzw_world_hand: np.ndarray
    p_object_hand_m: np.ndarray  # palm origin in the object frame (like Grasp.p_object_hand_m)
    quat_xyzw_object_hand: np.ndarray
    contacts: list[SimContact]
    fingers_touched: tuple[str, ...]  # fingers that stopped closing on contact
    start_penetration_m: float  # deepest hand-object penetration at the approach start
    #: how far the object's centre of mass moved while it settled on the table, before the
    #: approach (m): large for objects that are not stable in their resting pose
    object_settle_drift_m: float
    #: how far the fingers pushed the object's centre of mass while closing (m)
    object_shift_closing_m: float
    sim_time_s: float
    #: how long the object settled on the table before the approach (s)
    object_settle_time_s: float = float("nan")
    #: how far the object tilted while settling (deg; the hand follows translation and yaw only)
    object_settle_tilt_deg: float = float("nan")

    @property
    def fingers_in_contact(self) -> tuple[str, ...]:
        return tuple(f for f in FINGER_NAMES if any(c.finger == f for c in self.contacts))

    def grasp_closed(self, *, actual_pose: bool = True) -> Grasp:
        """The input grasp with q replaced by q_closed (and, with ``actual_pose``, the hand pose
        by the actual pose relative to the object at closing): the grasp the torques act on."""
        g = replace(self.grasp, q_rad=np.array(self.q_closed_rad, dtype=float),
                    meta=dict(self.grasp.meta))
        if actual_pose:
            g = replace(g, p_object_hand_m=np.array(self.p_object_hand_m),
                        quat_xyzw_object_hand=np.array(self.quat_xyzw_object_hand))
        return g

    def summary(self) -> dict:
        return {
            "q_closed_rad": [float(v) for v in self.q_closed_rad],
            "n_contacts": len(self.contacts),
            "fingers_in_contact": list(self.fingers_in_contact),
            "fingers_touched": list(self.fingers_touched),
            "start_penetration_mm": 1e3 * float(self.start_penetration_m),
            "object_settle_drift_mm": 1e3 * float(self.object_settle_drift_m),
            "object_shift_closing_mm": 1e3 * float(self.object_shift_closing_m),
            "object_settle_time_s": float(self.object_settle_time_s),
            "object_settle_tilt_deg": float(self.object_settle_tilt_deg),
            "p_hand_object_m": [float(v) for v in self.p_object_hand_m],
            "quat_xyzw_object_hand": [float(v) for v in self.quat_xyzw_object_hand],
        }


@dataclass
class HoldResult:
    """Outcome of one weight phase (protocol step 5) for the tested net weight ``f_test_n``."""

    f_test_n: float
    broke: bool
    max_drop_mm: float
    translation_mm: float
    rotation_deg: float
    t_break_s: float | None  # time after the table removal at which the drop exceeded 6 mm
    t_hold_s: float  # simulated time of the weight phase
    n_contacts_end: int

    def to_dict(self) -> dict:
        return {"f_test_n": self.f_test_n, "broke": self.broke, "max_drop_mm": self.max_drop_mm,
                "translation_mm": self.translation_mm, "rotation_deg": self.rotation_deg,
                "t_break_s": self.t_break_s, "t_hold_s": self.t_hold_s,
                "n_contacts_end": self.n_contacts_end}


@dataclass
class RunResult:
    """One protocol run (``run_grasp``)."""

    f_g_n: float
    seed: int
    broke: bool
    translation_mm: float
    rotation_deg: float
    max_drop_mm: float
    t_break_s: float | None
    tau_nm: np.ndarray  # (12,) from the torque source
    tau_cmd_nm: np.ndarray  # (12,) after clamping to the limits (what Eq. 8 commands)
    q_d_rad: np.ndarray  # (12,)
    q_closed_rad: np.ndarray  # (12,)
    n_contacts: int
    fingers_in_contact: tuple[str, ...]
    sim_time_s: float
    wall_time_s: float
    closed: ClosedGrasp = field(repr=False)
    hold: HoldResult = field(repr=False)
    warnings: list[str] = field(default_factory=list)  # MuJoCo warnings, "phase: name"

    def to_dict(self) -> dict:
        return {
            "f_g_n": self.f_g_n,
            "seed": self.seed,
            "broke": self.broke,
            "translation_mm": self.translation_mm,
            "rotation_deg": self.rotation_deg,
            "max_drop_mm": self.max_drop_mm,
            "t_break_s": self.t_break_s,
            "joint_names": list(ACTUATED_JOINT_NAMES),
            "tau_nm": [float(v) for v in self.tau_nm],
            "tau_cmd_nm": [float(v) for v in self.tau_cmd_nm],
            "q_d_rad": [float(v) for v in self.q_d_rad],
            "n_contacts": self.n_contacts,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "warnings": list(self.warnings),
            "closed": self.closed.summary(),
        }


@dataclass
class SweepResult:
    """The F'_g sweep of Sec. V-B: torques for F_g, tested at every F' of ``forces_n``."""

    f_g_n: float
    step_n: float
    f_prime_n: float | None  # largest tested F' that did not break (None: all broke)
    held_whole_interval: bool  # no tested F' broke (the paper's "collected at +10 N")
    forces_n: list[float]
    broke: list[bool]
    tau_nm: np.ndarray
    sim_time_s: float
    wall_time_s: float
    closed: ClosedGrasp = field(repr=False)
    holds: list[HoldResult] = field(repr=False)
    warnings: list[str] = field(default_factory=list)  # MuJoCo warnings, "phase: name"

    @property
    def deviation_n(self) -> float | None:
        """F'_g - F_g (N), the quantity of the paper's Fig. 5."""
        return None if self.f_prime_n is None else self.f_prime_n - self.f_g_n

    def to_dict(self) -> dict:
        return {
            "f_g_n": self.f_g_n,
            "step_n": self.step_n,
            "f_prime_n": self.f_prime_n,
            "deviation_n": self.deviation_n,
            "held_whole_interval": self.held_whole_interval,
            "forces_n": self.forces_n,
            "broke": self.broke,
            "joint_names": list(ACTUATED_JOINT_NAMES),
            "tau_nm": [float(v) for v in self.tau_nm],
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "warnings": list(self.warnings),
            "closed": self.closed.summary(),
            "holds": [h.to_dict() for h in self.holds],
        }


def _check_force(name: str, f) -> float:
    if isinstance(f, bool) or not isinstance(f, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number (N), got {f!r}")
    f = float(f)
    if not math.isfinite(f) or f < 0.0:
        raise ValueError(f"{name} must be finite and >= 0 N, got {f!r}")
    return f


def check_torques(tau_nm, what: str = "tau_nm") -> np.ndarray:
    """Validate a torque vector: (12,) finite numbers (N m), ACTUATED_JOINT_NAMES order."""
    return finite_vector(tau_nm, N_ACTUATED, what, " (N m)")


def _check_grasp(grasp: Grasp) -> None:
    if not isinstance(grasp, Grasp):
        raise ValueError(f"grasp must be a tmd_torque.grasps Grasp, got {type(grasp).__name__}")
    for name, n in (("p_object_hand_m", 3), ("quat_xyzw_object_hand", 4), ("q_rad", 12),
                    ("approach_dir_object", 3)):
        v = np.asarray(getattr(grasp, name), dtype=float)
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ValueError(f"grasp.{name} must be {n} finite numbers, got {v!r}")
    if abs(np.linalg.norm(grasp.quat_xyzw_object_hand) - 1.0) > 1e-3:
        raise ValueError("grasp.quat_xyzw_object_hand must be a unit quaternion")
    if abs(np.linalg.norm(grasp.approach_dir_object) - 1.0) > 1e-3:
        raise ValueError("grasp.approach_dir_object must be a unit vector")


class GraspSimulation:
    """The protocol of the module docstring, step by step, on one compiled scene.

    ``close()`` runs steps 1-3 once; ``apply_torques(tau)`` runs step 4 from the closed state;
    ``hold(f)`` runs step 5 from the state after step 4, as often as needed (sweep)."""

    def __init__(self, grasp: Grasp, obj: ObjectModel, *, seed: int = 0,
                 settings: SimSettings = SimSettings(), scene: Scene | None = None):
        _check_grasp(grasp)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        self.grasp, self.obj, self.seed, self.settings = grasp, obj, int(seed), settings
        self.scene = build_scene(obj, settings) if scene is None else scene
        if self.scene.obj is not obj or self.scene.settings != settings:
            raise ValueError("scene was built for another object or other settings")
        self.model = self.scene.model
        # friction without creep (settings docstring); the scene was built for these settings,
        # so setting it on a shared scene's model is idempotent
        self.model.opt.noslip_iterations = int(settings.noslip_iterations)
        self.data = mujoco.MjData(self.model)
        #: geom id -> is an object geom (the contact selection's lookup table)
        self._object_geom_mask = np.zeros(self.model.ngeom, dtype=bool)
        self._object_geom_mask[self.scene.object_geom_ids] = True
        self._state_closed: np.ndarray | None = None
        self._state_torqued: np.ndarray | None = None
        self._tau_applied: np.ndarray | None = None
        self.closed: ClosedGrasp | None = None
        self._com0_world_m: np.ndarray | None = None
        self._R0_world_object: np.ndarray | None = None
        #: MuJoCo warnings seen so far, as "phase: mjWARN_..." (each once per phase)
        self.warnings: list[str] = []

    # --- state helpers -------------------------------------------------------------------
    def _get_state(self) -> np.ndarray:
        s = np.empty(mujoco.mj_stateSize(self.model, _STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, s, _STATE_SPEC)
        return s

    def _set_state(self, s: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, s, _STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)

    def q_measured_rad(self) -> np.ndarray:
        """(12,) measured actuated joint angles (rad)."""
        return self.data.qpos[self.scene.actuated_qpos_adr].copy()

    def _object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        a = self.scene.object_qpos_adr
        p = self.data.qpos[a:a + 3].copy()
        R = quat_wxyz_to_matrix(self.data.qpos[a + 3:a + 7])
        return p, R

    def _object_speed_m_s(self) -> float:
        """Speed of the object's centre of mass (m/s), from its free joint's velocity."""
        a = self.scene.object_dof_adr
        v = self.data.qvel[a:a + 3]
        w = self.data.qvel[a + 3:a + 6]  # body frame angular velocity
        _, R = self._object_pose()
        r = np.asarray(self.obj.com_object_m, dtype=float)
        return float(np.linalg.norm(v + R @ np.cross(w, r)))

    def _object_com_world(self) -> np.ndarray:
        p, R = self._object_pose()
        return p + R @ np.asarray(self.obj.com_object_m, dtype=float)

    def _set_ctrl(self, q_sp_rad: np.ndarray) -> None:
        self.data.ctrl[self.scene.actuator_ids] = q_sp_rad

    def _hand_object_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(contact indices, hand geom of each) of the current hand-object contacts."""
        n = self.data.ncon
        if n == 0:
            return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
        g = self.data.contact.geom[:n]
        is_obj = self._object_geom_mask[g]
        hand = self.scene.hand_geom_mask[g]
        sel1 = is_obj[:, 0] & hand[:, 1]
        sel2 = is_obj[:, 1] & hand[:, 0]
        idx = np.flatnonzero(sel1 | sel2)
        hand_geom = np.where(sel1[idx], g[idx, 1], g[idx, 0])
        return idx, hand_geom

    def _fingers_touching(self) -> np.ndarray:
        _, hg = self._hand_object_contacts()
        touch = np.zeros(len(FINGER_NAMES), dtype=bool)
        f = self.scene.geom_finger[hg]
        touch[f[f >= 0]] = True
        return touch

    def _fingers_pressing_on(self, frozen: np.ndarray) -> np.ndarray:
        """(4,) bool: fingers whose links touch a link of a finger in ``frozen`` (a closing
        finger that runs into a stopped one would push it, and through it the object)."""
        out = np.zeros(len(FINGER_NAMES), dtype=bool)
        n = self.data.ncon
        if n == 0 or not np.any(frozen):
            return out
        g = self.data.contact.geom[:n]
        hand = self.scene.hand_geom_mask[g]
        both = hand[:, 0] & hand[:, 1]
        fa = self.scene.geom_finger[g[both, 0]]
        fb = self.scene.geom_finger[g[both, 1]]
        for a, b in zip(fa, fb, strict=True):
            if a >= 0 and b >= 0 and a != b:
                if frozen[b] and not frozen[a]:
                    out[a] = True
                if frozen[a] and not frozen[b]:
                    out[b] = True
        return out

    def _step(self, n: int) -> None:
        mujoco.mj_step(self.model, self.data, nstep=n)

    def _check_warnings(self, phase: str) -> None:
        w = self.data.warning
        bad = [mujoco.mjtWarning(i).name for i in range(len(w)) if w[i].number > 0]
        if bad:
            log.warning("MuJoCo warnings during %s: %s", phase, bad)
            for b in bad:
                if f"{phase}: {b}" not in self.warnings:
                    self.warnings.append(f"{phase}: {b}")

    # --- step 1-3 --------------------------------------------------------------------------
    def close(self) -> ClosedGrasp:
        """Protocol steps 1-3 (module docstring); returns the closed grasp, saves its state."""
        st, sc, m, d = self.settings, self.scene, self.model, self.data
        mujoco.mj_resetData(m, d)
        # object pose: rest pose + seeded noise (x, y, yaw); a fresh generator per close()
        rng = np.random.default_rng(self.seed)
        dxy = rng.normal(0.0, st.object_xy_noise_m, 2) if st.object_xy_noise_m > 0 \
            else np.zeros(2)
        yaw = float(rng.normal(0.0, st.object_yaw_noise_rad)) \
            if st.object_yaw_noise_rad > 0 else 0.0
        a = sc.object_qpos_adr
        d.qpos[a:a + 3] = sc.object_rest_pos_world_m + np.array(
            [dxy[0], dxy[1], st.object_drop_gap_m])
        d.qpos[a + 3:a + 7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]

        # nominal hand pose in the world: T_world_object(rest) * T_object_hand
        p_wo = sc.object_rest_pos_world_m
        p_grasp = p_wo + self.grasp.p_object_hand_m
        R_wh = Rotation.from_quat(self.grasp.quat_xyzw_object_hand)
        quat_wh = _quat_xyzw_to_wxyz(R_wh.as_quat())
        a_world = np.asarray(self.grasp.approach_dir_object, dtype=float)
        a_world = a_world / np.linalg.norm(a_world)
        d_total = st.closing_distance_m + st.approach_clearance_m
        p_start = p_grasp - d_total * a_world

        q_g = np.clip(self.grasp.q_rad, sc.hand.q_min_rad, sc.hand.q_max_rad)
        q_lo, q_hi = sc.hand.q_min_rad, sc.hand.q_max_rad

        def preshape(u_rad: float) -> np.ndarray:
            q = q_g.copy()
            q[_FLEX] = q_g[_FLEX] - st.open_offset_rad + u_rad
            return np.clip(q, q_lo, q_hi)

        q_open = preshape(0.0)
        d.qpos[sc.full_qpos_adr] = actuated_to_full(q_open)
        self._set_ctrl(q_open)
        d.mocap_pos[sc.palm_mocap_id] = p_start
        d.mocap_quat[sc.palm_mocap_id] = quat_wh
        mujoco.mj_forward(m, d)
        idx, _ = self._hand_object_contacts()
        start_pen = float(max(0.0, -d.contact.dist[idx].min())) if len(idx) else 0.0
        if start_pen > 1e-3:
            log.warning("grasp start pose penetrates the object by %.1f mm", 1e3 * start_pen)

        n_ctrl = st.control_steps
        dt_ctrl = n_ctrl * st.timestep_s
        com_placed = self._object_com_world()
        p_placed, R_placed = self._object_pose()
        # step 1: settle, at least settle_on_table_s and on until the object is at rest
        self._step(max(1, round(st.settle_on_table_s / st.timestep_s)))
        t_settle = st.settle_on_table_s
        n_chunk = max(1, round(0.05 / st.timestep_s))
        while (t_settle < st.settle_on_table_max_s
               and self._object_speed_m_s() > st.settle_speed_m_s):
            self._step(n_chunk)
            t_settle += n_chunk * st.timestep_s
        mujoco.mj_forward(m, d)
        com_rest = self._object_com_world()
        if st.grasp_on_settled_object:
            # the hand follows the object's motion while settling (translation and yaw; a tilt
            # cannot be followed without changing gravity in the object frame): the approach
            # starts from where the object now is
            p_set, R_set = self._object_pose()
            yaw = _yaw_rad(R_set) - _yaw_rad(R_placed)
            R_z = Rotation.from_euler("z", yaw).as_matrix()
            p_grasp = p_set + R_z @ (p_grasp - p_placed)
            a_world = R_z @ a_world
            R_wh = Rotation.from_matrix(R_z) * R_wh
            quat_wh = _quat_xyzw_to_wxyz(R_wh.as_quat())
            p_start = p_grasp - d_total * a_world
            d.mocap_pos[sc.palm_mocap_id] = p_start
            d.mocap_quat[sc.palm_mocap_id] = quat_wh
            mujoco.mj_forward(m, d)
        settle_tilt_deg = rotation_angle_deg(
            Rotation.from_euler("z", _yaw_rad(R_placed)).as_matrix().T @ R_placed,
            Rotation.from_euler("z", _yaw_rad(self._object_pose()[1])).as_matrix().T
            @ self._object_pose()[1])

        # approach + closing, set-points at the control rate
        omega = st.open_offset_rad * st.approach_speed_m_s / st.closing_distance_m
        u_end = st.open_offset_rad + st.close_overshoot_rad
        frozen = np.zeros(len(FINGER_NAMES), dtype=bool)
        q_sp = q_open.copy()
        t = 0.0
        s_arrive_t = d_total / st.approach_speed_m_s
        t_end = s_arrive_t + st.close_overshoot_rad / omega
        while True:
            t += dt_ctrl
            s = min(st.approach_speed_m_s * t, d_total)
            d.mocap_pos[sc.palm_mocap_id] = p_start + s * a_world
            if t >= st.approach_clearance_m / st.approach_speed_m_s:
                u = min(omega * (t - st.approach_clearance_m / st.approach_speed_m_s), u_end)
                touch = self._fingers_touching()
                if st.stop_on_finger_contact:
                    touch |= self._fingers_pressing_on(frozen)
                new = touch & ~frozen
                if np.any(new):
                    q_m = self.q_measured_rad()
                    for f in np.flatnonzero(new):
                        j = np.flatnonzero((_ACT_FINGER == f) & np.isin(np.arange(12), _FLEX))
                        q_sp[j] = q_m[j] + st.touch_torque_nm / st.k_p_nm_per_rad
                    frozen |= new
                free = ~frozen[_ACT_FINGER]
                q_sp[free] = preshape(u)[free]
                self._set_ctrl(q_sp)
            self._step(n_ctrl)
            if s >= d_total and (np.all(frozen) or t >= t_end):
                break
        self._step(max(1, round(st.close_settle_s / st.timestep_s)))
        mujoco.mj_forward(m, d)
        self._check_warnings("closing")

        # the closed grasp
        q_closed = self.q_measured_rad()
        p_o, R_o = self._object_pose()
        p_h = d.mocap_pos[sc.palm_mocap_id].copy()
        R_h = quat_wxyz_to_matrix(d.mocap_quat[sc.palm_mocap_id])
        R_oh = R_o.T @ R_h
        p_oh = R_o.T @ (p_h - p_o)
        contacts = self._contacts_hand_frame(p_h, R_h)
        self.closed = ClosedGrasp(
            grasp=self.grasp,
            obj=self.obj,
            q_closed_rad=q_closed,
            q_closed_full_rad=d.qpos[sc.full_qpos_adr].copy(),
            p_world_object_m=p_o,
            quat_xyzw_world_object=Rotation.from_matrix(R_o).as_quat(),
            p_world_hand_m=p_h,
            quat_xyzw_world_hand=Rotation.from_matrix(R_h).as_quat(),
            p_object_hand_m=p_oh,
            quat_xyzw_object_hand=Rotation.from_matrix(R_oh).as_quat(),
            contacts=contacts,
            fingers_touched=tuple(FINGER_NAMES[i] for i in np.flatnonzero(frozen)),
            start_penetration_m=start_pen,
            object_settle_drift_m=float(np.linalg.norm(com_rest - com_placed)),
            object_shift_closing_m=float(np.linalg.norm(self._object_com_world() - com_rest)),
            sim_time_s=float(d.time),
            object_settle_time_s=float(t_settle),
            object_settle_tilt_deg=float(settle_tilt_deg),
        )
        self._com0_world_m = self._object_com_world()
        self._R0_world_object = R_o
        self._state_closed = self._get_state()
        self._state_torqued, self._tau_applied = None, None
        return self.closed

    def _contacts_hand_frame(self, p_h: np.ndarray, R_h: np.ndarray) -> list[SimContact]:
        m, d, sc = self.model, self.data, self.scene
        idx, hg = self._hand_object_contacts()
        out = []
        f6 = np.zeros(6)
        for i, g in zip(idx, hg, strict=True):
            c = d.contact[int(i)]
            n_12 = np.asarray(c.frame[:3])  # from geom1 to geom2
            # outward object normal: from the object toward the hand
            n_obj_out = n_12 if c.geom2 == g else -n_12
            mujoco.mj_contactForce(m, d, int(i), f6)
            fi = int(sc.geom_finger[g])
            out.append(SimContact(
                finger=FINGER_NAMES[fi] if fi >= 0 else "palm",
                body=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g])),
                geom=mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or str(int(g)),
                p_hand_m=R_h.T @ (np.asarray(c.pos) - p_h),
                n_hand=R_h.T @ n_obj_out,
                depth_m=max(0.0, -float(c.dist)),
                f_normal_n=float(f6[0]),
            ))
        return out

    # --- step 4 ----------------------------------------------------------------------------
    def apply_torques(self, tau_nm) -> tuple[np.ndarray, np.ndarray]:
        """Protocol step 4 from the closed state: q_d by Eq. (8) with q_m = q_closed.

        Returns (tau_cmd_nm, q_d_rad): the clamped torques and the set-points (12 each)."""
        if self._state_closed is None:
            raise ValueError("call close() before apply_torques()")
        tau = check_torques(tau_nm)
        self._set_state(self._state_closed)
        q_m = self.q_measured_rad()
        q_d = setpoint_q_d(tau, q_m, self.settings.k_p_nm_per_rad, TAU_MIN_NM, TAU_MAX_NM)
        tau_cmd = np.clip(tau, TAU_MIN_NM, TAU_MAX_NM)
        self._set_ctrl(q_d)
        self._step(max(0, round(self.settings.torque_on_table_s / self.settings.timestep_s)))
        self._check_warnings("torque application")
        self._state_torqued = self._get_state()
        self._tau_applied = tau
        return tau_cmd, q_d

    # --- step 5 ----------------------------------------------------------------------------
    def hold(self, f_test_n: float) -> HoldResult:
        """Protocol step 5 from the state after ``apply_torques``: net weight ``f_test_n`` (N)."""
        f = _check_force("f_test_n", f_test_n)
        if self._state_torqued is None:
            raise ValueError("call apply_torques() before hold()")
        z0 = float(self._com0_world_m[2])
        g = self.scene.object_mass_kg * self.settings.gravity_m_s2
        return self._hold_phase([0.0, 0.0, g - f, 0.0, 0.0, 0.0],
                                lambda com: z0 - float(com[2]), f, "weight phase")

    def hold_wrench(self, force_world_n, torque_world_nm) -> HoldResult:
        """Protocol step 5 under an arbitrary external wrench instead of a net weight.

        From the state after ``apply_torques``, the table lowered as in ``hold``; the object's
        own weight is cancelled and the wrench (F, T) (world frame, N and N m about the
        centre of mass: MuJoCo applies ``xfrc_applied`` at the body's com) acts for the hold
        time: xfrc = [F + m g e_z, T]. Broken when the com has moved more than
        ``break_drop_m`` from where it was closed, in any direction (the weight test measures
        the drop along gravity; a general wrench pushes anywhere). ``f_test_n`` = |F|,
        ``max_drop_mm`` the largest com displacement."""
        F = np.asarray(force_world_n, dtype=float)  # noqa: N806
        T = np.asarray(torque_world_nm, dtype=float)  # noqa: N806
        if F.shape != (3,) or T.shape != (3,) or not (np.all(np.isfinite(F))
                                                       and np.all(np.isfinite(T))):
            raise ValueError("force_world_n and torque_world_nm must be finite 3-vectors")
        if self._state_torqued is None:
            raise ValueError("call apply_torques() before hold_wrench()")
        g = self.scene.object_mass_kg * self.settings.gravity_m_s2
        com0 = self._com0_world_m
        return self._hold_phase([F[0], F[1], F[2] + g, T[0], T[1], T[2]],
                                lambda com: float(np.linalg.norm(com - com0)),
                                float(np.linalg.norm(F)), "wrench phase")

    def _hold_phase(self, xfrc, displacement, f_test_n: float, phase: str) -> HoldResult:
        """The common body of step 5: from the torqued state, the table lowered, ``xfrc`` (6,)
        on the object body for the hold time; ``displacement(com_world_m)`` (m) of the com is
        tracked each control step, and the grasp breaks when it exceeds ``break_drop_m``."""
        st, sc, m, d = self.settings, self.scene, self.model, self.data
        self._set_state(self._state_torqued)
        d.mocap_pos[sc.table_mocap_id, 2] -= st.table_drop_m
        d.xfrc_applied[sc.object_body_id] = xfrc
        n_total = max(1, round(st.hold_time_s / st.timestep_s))
        com_off = np.asarray(self.obj.com_object_m, dtype=float)
        a = sc.object_qpos_adr
        max_move, t_break = 0.0, None
        chunk = max(1, st.control_steps)
        n_done = 0
        while n_done < n_total:
            k = min(chunk, n_total - n_done)
            self._step(k)
            n_done += k
            R = quat_wxyz_to_matrix(d.qpos[a + 3:a + 7])
            move = displacement(d.qpos[a:a + 3] + R @ com_off)
            max_move = max(max_move, move)
            if t_break is None and move > st.break_drop_m:
                t_break = n_done * st.timestep_s
                if st.stop_at_break:
                    break
        mujoco.mj_forward(m, d)
        self._check_warnings(phase)
        p1, R1 = self._object_pose()
        com1 = p1 + R1 @ com_off
        idx, _ = self._hand_object_contacts()
        return HoldResult(
            f_test_n=f_test_n,
            broke=t_break is not None,
            max_drop_mm=1e3 * max_move,
            translation_mm=1e3 * float(np.linalg.norm(com1 - self._com0_world_m)),
            rotation_deg=rotation_angle_deg(self._R0_world_object, R1),
            t_break_s=t_break,
            t_hold_s=n_done * st.timestep_s,
            n_contacts_end=len(idx),
        )


def _torques_for(torque_source, closed: ClosedGrasp, f_g_n: float) -> np.ndarray:
    if not callable(torque_source):
        raise ValueError(f"torque_source must be callable, got {type(torque_source).__name__}")
    return check_torques(torque_source(closed, f_g_n), "torque source output")


def run_grasp(grasp: Grasp, obj: ObjectModel, torque_source, f_g_n: float, *, seed: int = 0,
              settings: SimSettings = SimSettings()) -> RunResult:
    """One protocol run (module docstring): close, torques for F_g, remove the table, measure.

    ``torque_source(closed, f_g_n) -> tau_nm (12,)`` (``tmd_torque.torques``).
    Deterministic for a seed."""
    f_g = _check_force("f_g_n", f_g_n)
    t_wall = time.perf_counter()
    sim = GraspSimulation(grasp, obj, seed=seed, settings=settings)
    closed = sim.close()
    tau = _torques_for(torque_source, closed, f_g)
    tau_cmd, q_d = sim.apply_torques(tau)
    h = sim.hold(f_g)
    sim_time = closed.sim_time_s + settings.torque_on_table_s + h.t_hold_s
    return RunResult(
        f_g_n=f_g, seed=int(seed), broke=h.broke, translation_mm=h.translation_mm,
        rotation_deg=h.rotation_deg, max_drop_mm=h.max_drop_mm, t_break_s=h.t_break_s,
        tau_nm=tau, tau_cmd_nm=tau_cmd, q_d_rad=q_d, q_closed_rad=closed.q_closed_rad,
        n_contacts=len(closed.contacts), fingers_in_contact=closed.fingers_in_contact,
        sim_time_s=sim_time, wall_time_s=time.perf_counter() - t_wall, closed=closed, hold=h,
        warnings=list(sim.warnings),
    )


def sweep_forces_n(f_g_n: float, step_n: float = 0.5, extra_n: float = 10.0) -> list[float]:
    """The tested forces of Sec. V-B: 0, step, 2 step, ... <= F_g + extra (N)."""
    f_g = _check_force("f_g_n", f_g_n)
    step = _check_force("step_n", step_n)
    extra = _check_force("extra_n", extra_n)
    if step <= 0.0:
        raise ValueError("step_n must be > 0")
    n = int(math.floor((f_g + extra) / step + 1e-9))
    if n > 10_000:
        raise ValueError(f"{n + 1} forces to test; use a larger step")
    return [round(k * step, 10) for k in range(n + 1)]


def sweep(grasp: Grasp, obj: ObjectModel, torque_source, f_g_n: float, step_n: float = 0.5, *,
          seed: int = 0, settings: SimSettings = SimSettings(), extra_n: float = 10.0
          ) -> SweepResult:
    """F'_g of Sec. V-B: the largest F' in [0, F_g + 10 N] (step ``step_n``) the grasp holds.

    The grasp is closed once, the torques are computed once for F_g, and every F' re-runs only
    the weight phase from the saved state after the torques were applied."""
    forces = sweep_forces_n(f_g_n, step_n, extra_n)
    f_g = float(f_g_n)
    t_wall = time.perf_counter()
    sim = GraspSimulation(grasp, obj, seed=seed, settings=settings)
    closed = sim.close()
    tau = _torques_for(torque_source, closed, f_g)
    sim.apply_torques(tau)
    holds = []
    t_log = time.perf_counter()
    for k, f in enumerate(forces):
        holds.append(sim.hold(f))
        if time.perf_counter() - t_log > 10.0:
            log.info("sweep %s: %d/%d forces tested", obj.name, k + 1, len(forces))
            t_log = time.perf_counter()
    ok = [h.f_test_n for h in holds if not h.broke]
    sim_time = closed.sim_time_s + settings.torque_on_table_s + sum(h.t_hold_s for h in holds)
    return SweepResult(
        f_g_n=f_g, step_n=float(step_n), f_prime_n=max(ok) if ok else None,
        held_whole_interval=len(ok) == len(holds), forces_n=forces,
        broke=[h.broke for h in holds], tau_nm=tau, sim_time_s=sim_time,
        wall_time_s=time.perf_counter() - t_wall, closed=closed, holds=holds,
        warnings=list(sim.warnings),
    )


__all__ = [
    "ClosedGrasp", "GraspSimulation", "HoldResult", "RunResult", "SimContact", "SweepResult",
    "check_torques", "rotation_angle_deg", "run_grasp", "sweep", "sweep_forces_n",
]


@dataclass
class BoundedGrasp:
    """A grasp closed in the protocol with the F_g^max of its closed state
    (``close_and_bound``); ``f_g_n`` the drawn load(s), None where F_g^max < F_g,min (or no
    load was drawn)."""

    sim: GraspSimulation
    closed: ClosedGrasp
    problem: object        # tmd_torque.optimizer.model.GraspProblem of the closed grasp
    g_dir_hand: np.ndarray  # (3,) unit gravity direction, hand frame (object's -z)
    fg_max: object         # tmd_torque.optimizer.fg_max.FgMaxResult
    f_g_n: float | np.ndarray | None
    closing_s: float       # CPU time of the closing (s, this process)
    fg_max_s: float        # CPU time of F_g^max (s, this process)

    @property
    def f_g_max_n(self) -> float:
        return float(self.fg_max.f_g_max_n)


def draw_f_g_n(rng: np.random.Generator, f_g_min_n: float, f_g_cap_n: float,
               f_g_max_n: float, size: int | None = None):
    """F_g ~ U(F_g,min, min(F_g,cap, F_g^max)) (paper Sec. IV-B): one float (``size`` None)
    or ``size`` draws, all from ``rng``."""
    hi = min(f_g_cap_n, f_g_max_n)
    if size is None:
        return float(rng.uniform(f_g_min_n, hi))
    return rng.uniform(f_g_min_n, hi, size)


def close_and_bound(grasp: Grasp, obj: ObjectModel, *, seed: int, settings: SimSettings,
                    fg_max_rng: np.random.Generator, f_g_rng: np.random.Generator | None,
                    f_g_min_n: float, f_g_cap_n: float, n_loads: int | None = None,
                    scene: Scene | None = None, kin=None, threshold_m: float | None = None,
                    fg_max_rtol: float | None = None, fg_max_solves: int = 12,
                    fg_max_time_s: float | None = None, solver_options=None,
                    gap_window_m: float | None = None,
                    fg_max_stop_at_n: float | None = None,
                    joint_stiffness_nm_per_rad=None,
                    closed_by: BoundedGrasp | None = None,
                    displacement_bounds=None) -> BoundedGrasp:
    """The step shared by the label generator and the evaluation (paper Sec. IV-B, V-B):

    1. close the grasp in the protocol (``GraspSimulation(grasp, obj, seed).close()``, steps
       1-3 of the module docstring);
    2. the problem of the CLOSED grasp (measured q, actual hand pose; contacts within
       ``threshold_m``, or within ``gap_window_m`` with their gaps where it is set; with
       ``joint_stiffness_nm_per_rad`` K_p set, the commanded torques tau_c = J^T f + K_p dq of
       Eq. 2a of ``optimizer.model``, e.g. ``settings.k_p_nm_per_rad``; with
       ``displacement_bounds`` the box (3b) of ``optimizer.model`` on the solution's (dq, dx);
       ``problem_from_grasp``) and its F_g^max (``optimizer.fg_max`` with ``fg_max_rng``,
       gravity along the object's -z, the solver's ``solver_options``: None for the
       defaults);
    3. if F_g^max >= ``f_g_min_n``: F_g ~ U(F_g,min, min(F_g,cap, F_g^max)) from ``f_g_rng``
       (``draw_f_g_n``; ``n_loads`` draws, or one float for None), else ``f_g_n`` None.

    The grasp sampler's acceptance check runs the same step (``tmd_torque.grasps.sampler``):
    with ``fg_max_stop_at_n`` the F_g^max search stops as soon as a load >= it is verified
    (``fg_max``'s ``stop_at_n``; F_g^max is then that lower bound), and with ``f_g_rng`` None
    no load is drawn (``f_g_n`` None).

    ``closed_by``: an earlier result of this step for the same ``grasp`` object, ``seed``,
    ``settings`` and object (the sampler's check of a grasp it returned): its simulation, in
    its closed state, is taken instead of closing again. Step 1 is deterministic (a fresh
    ``mj_resetData`` and the seed's pose noise, the scene compiled from the same MJCF), so this
    is the closing step 1 would run, bit for bit; steps 2 and 3 run as without it (their own
    threshold, gap window and generators), and ``closing_s`` is 0. The simulation is shared:
    later ``apply_torques`` / ``hold`` calls start from its saved closed state either way.
    ValueError if it was made for another grasp, seed, settings or object.

    Errors of the closing or the optimizer (ValueError, RuntimeError, LinAlgError) propagate.
    """
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.optimizer.fg_max import fg_max

    t = time.process_time()
    if closed_by is None:
        sim = GraspSimulation(grasp, obj, seed=seed, settings=settings, scene=scene)
        closed = sim.close()
    else:
        sim, closed = closed_by.sim, closed_by.closed
        if (sim.grasp is not grasp or sim.obj is not obj or sim.seed != int(seed)
                or sim.settings != settings or closed is None or sim.closed is not closed):
            raise ValueError("closed_by was closed for another grasp, object, seed or settings")
    closing_s = time.process_time() - t if closed_by is None else 0.0
    problem, g_dir = problem_from_grasp(closed.grasp_closed(), obj, kin, threshold_m=threshold_m,
                                        gap_window_m=gap_window_m,
                                        joint_stiffness_nm_per_rad=joint_stiffness_nm_per_rad,
                                        displacement_bounds=displacement_bounds)
    t = time.process_time()
    kw = {} if fg_max_rtol is None else {"rtol": fg_max_rtol}
    fm = fg_max(problem, g_dir, fg_max_rng, solver_options, max_solves=fg_max_solves,
                max_time_s=fg_max_time_s, stop_at_n=fg_max_stop_at_n, **kw)
    fg_max_s = time.process_time() - t
    f_g = (draw_f_g_n(f_g_rng, f_g_min_n, f_g_cap_n, fm.f_g_max_n, n_loads)
           if f_g_rng is not None and fm.f_g_max_n >= f_g_min_n else None)
    return BoundedGrasp(sim, closed, problem, g_dir, fm, f_g, closing_s, fg_max_s)
