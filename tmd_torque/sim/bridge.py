"""A live MuJoCo simulation of one grasp scenario: the simulated hand behind the sim_bridge node.

``BridgeSim.load(grasp, obj, seed)`` runs the paper's protocol up to the closed grasp (Sec. V-A
steps 1-3: table, approach, closing in the last 2 cm; ``GraspSimulation.close()``, reused as is)
and then hands the scene over to a *live mode* driven from outside, like the real hand:

Joint impedance (Sec. IV-C; Eq. 8 makes its set-point). The 12 position actuators apply

    tau = clip(k_p (q_d - q) - k_d qdot, -tau_max, tau_max),

``q_d`` the latest set-point (``set_position_setpoints``, validated), the clip the actuators'
``forcerange`` = the hand's torque limits (ARCHITECTURE.md). Until the first set-point the hand
holds the closed grasp's light-touch set-point (``q_hold_rad``: touching fingers at
q_measured + tau_touch / k_p on the flexion joints, the protocol's own closing end state).

Time. ``step(dt_s)`` advances whole control periods T = 1 / ``control_hz`` (500 Hz, one 2 ms
physics step each); a remainder below one period is carried to the next call, so n calls of dt
advance floor(n dt / T) periods in total.

Arm model for the gravity-estimate ramp (Sec. V-D). The torque-controlled arm carries the hand
(the hand's own weight is compensated by the arm, the links by ``gravcomp``) and pulls up with
the lifting force F_lift (``set_lift_force``; the node feeds it the ramp's estimate F_g). It can
lift only when F_lift exceeds what it must carry, the object's true weight m g:

    dh/dt = v_lift   if F_lift > m g and h < h_max,     0 otherwise,

h the hand's rise since the closed grasp (``lift_height_m``, clipped to ``max_lift_height_m``);
the arm holds still otherwise (it never pushes down). The object rises with the hand only if the
grasp holds it: it is lifted once the estimate exceeds the true weight AND the grasp's torques
suffice.

How it is simulated: in the *arm's frame*. The palm is a MuJoCo mocap body, and a mocap body
that is moved has zero velocity for MuJoCo's contact solver, so its friction cannot drag the
object along (a teleported palm slides up past a held object). A frame rising at the constant
speed v_lift is inertial (Galilean), so the same motion is simulated with the hand at rest and
the table moving down by h (a mocap body too, but it only pushes along the contact normal,
which is position-based and exact); every pose this class returns is in the world frame,
p_world = p_sim + h e_z. The difference to a real start of the arm is only the start
transient: here the object is already moving with the hand when the lift starts (a quasi-static
lift), and the grasp must hold its weight, exactly the quantity the ramp probes.

Joint state. ``joint_state()`` -> (q16, qdot16, effort16) in JOINT_NAMES order. effort16 holds
the actuator force (N m, after the ``forcerange`` clip) at the 12 actuated joints; the coupled
distal joints ``f{i}_j3`` have no drive of their own and hold 0, so that C^T effort16 (C the
16x12 coupling matrix) gives back the 12 actuator torques: tau_j2_act = tau_j2 + tau_j3 with
tau_j3 = 0 (the actuator torque is the pair's generalized force, ARCHITECTURE.md).

Depth camera (``point_cloud_world``). A pinhole camera at ``camera_pos`` looking at
``look_at`` (world z up in the image), ``width`` x ``height`` pixels, vertical field of view
``fov_deg``; pixel (u, v) casts the ray

    d(u, v) = normalise(f + x r + y u_c),  x = (2 (u + 1/2) / W - 1) tan(fov / 2) W / H,
                                           y = (1 - 2 (v + 1/2) / H) tan(fov / 2),

(f forward, r right, u_c up) through every geom of the scene (``mujoco.mj_multiRay``, no OpenGL),
so hand and table occlude the object as they would for a real camera; only the first hits that
lie on the object's geoms are returned (world frame, m), optionally also those on the table (a
support plane for shape completion). Noise-free.

Contact forces (``contact_forces_hand``). Per finger (and the palm) the sum over its contacts
with the object of the contact force the hand exerts on the object, world frame (N), and the
force-weighted mean contact point (m). MuJoCo's contact frame has its normal from geom1 to
geom2 and a positive normal force pushes geom2 along it, so the force on the object is
+F if the object is geom2 and -F if it is geom1 (F = frame^T f, ``mj_contactForce``).

Determinism. MuJoCo is deterministic and the only randomness is the protocol's seeded object
pose noise (``SimSettings``), so equal (grasp, object, seed) and equal set-point sequences give
bit-identical runs; ray casts and queries never change the simulation state (the ray cast
recomputes only the derived geom poses, ``mj_kinematics``, which every step recomputes anyway).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.bounds import limit_setpoints
from tmd_torque.grasps.format import Grasp
from tmd_torque.hand.description import (
    ACTUATED_JOINT_NAMES,
    FINGER_NAMES,
    JOINT_NAMES,
    N_ACTUATED,
)
from tmd_torque.objects.model import ObjectModel
from tmd_torque.sim.protocol import ClosedGrasp, GraspSimulation, finite_vector
from tmd_torque.sim.settings import SimSettings

#: rows of ``contact_forces_hand``: the four fingers, then the palm
CONTACT_BODIES: tuple[str, ...] = (*FINGER_NAMES, "palm")
#: the 12 actuated joints' positions in the 16-vector of JOINT_NAMES
_ACT_IN_FULL = np.array([JOINT_NAMES.index(n) for n in ACTUATED_JOINT_NAMES])


@dataclass(frozen=True)
class ArmLiftSettings:
    """The arm model of the module docstring (Sec. V-D ramp).

    ``lift_speed_m_s``: hand rise speed while the lifting force exceeds the object's weight;
    ``max_lift_height_m``: the arm stops after this rise (m)."""

    lift_speed_m_s: float = 0.03
    max_lift_height_m: float = 0.10

    def __post_init__(self) -> None:
        for name in ("lift_speed_m_s", "max_lift_height_m"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or v <= 0.0:
                raise ValueError(f"ArmLiftSettings.{name} must be finite and > 0, got {v!r}")


@dataclass
class FingerContactForces:
    """Hand-object contact forces per body of ``CONTACT_BODIES`` (fingers f1..f4, palm).

    ``f_object_world_n`` (5, 3): summed force the body exerts on the object (world, N);
    ``p_world_m`` (5, 3): force-weighted mean contact point (world, m; the plain mean when the
    forces are zero, NaN without contacts); ``n_contacts`` (5,)."""

    names: tuple[str, ...]
    f_object_world_n: np.ndarray
    p_world_m: np.ndarray
    n_contacts: np.ndarray


def _finite_number(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return v


def with_mass(obj: ObjectModel, mass_kg: float) -> ObjectModel:
    """``obj`` with its mass replaced (kg): same geometry and centre of mass, inertia scaled by
    m_new / m_old (a homogeneous solid of another density)."""
    m = _finite_number(mass_kg, "mass_kg")
    if m <= 0.0:
        raise ValueError(f"mass_kg must be > 0, got {mass_kg!r}")
    s = m / float(obj.mass_kg)
    return replace(obj, mass_kg=m, inertia_object=np.asarray(obj.inertia_object) * s,
                   density_kg_m3=float(obj.density_kg_m3) * s, meta=dict(obj.meta))


def camera_rays(camera_pos_m, look_at_m, width: int, height: int, fov_deg: float) -> np.ndarray:
    """(H * W, 3) unit ray directions (world) of the pinhole camera of the module docstring,
    row-major from the top-left pixel."""
    c = finite_vector(camera_pos_m, 3, "camera_pos")
    t = finite_vector(look_at_m, 3, "look_at")
    for name, v in (("width", width), ("height", height)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= 4096:
            raise ValueError(f"{name} must be an integer in 1..4096, got {v!r}")
    fov = _finite_number(fov_deg, "fov_deg")
    if not 0.0 < fov < 179.0:
        raise ValueError(f"fov_deg must be in (0, 179), got {fov_deg!r}")
    fwd = t - c
    dist = float(np.linalg.norm(fwd))
    if dist < 1e-6:
        raise ValueError("camera_pos and look_at coincide")
    fwd /= dist
    up_ref = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.999 else np.array([1.0, 0.0, 0.0])
    right = np.cross(fwd, up_ref)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    tan_h = math.tan(math.radians(fov) / 2.0)
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * tan_h * width / height
    y = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * tan_h
    xx, yy = np.meshgrid(x, y)  # (H, W)
    d = fwd[None, :] + xx.reshape(-1, 1) * right[None, :] + yy.reshape(-1, 1) * up[None, :]
    return d / np.linalg.norm(d, axis=1, keepdims=True)


class BridgeSim:
    """A live simulation of one scenario (module docstring). Call ``load`` first."""

    def __init__(self, settings: SimSettings = SimSettings(),
                 lift: ArmLiftSettings = ArmLiftSettings()):
        if not isinstance(settings, SimSettings):
            raise ValueError(f"settings must be SimSettings, got {type(settings).__name__}")
        if not isinstance(lift, ArmLiftSettings):
            raise ValueError(f"lift must be ArmLiftSettings, got {type(lift).__name__}")
        self.settings, self.lift = settings, lift
        self._sim: GraspSimulation | None = None
        self.closed: ClosedGrasp | None = None

    # --- scenario ------------------------------------------------------------------------
    def load(self, grasp: Grasp, obj: ObjectModel, seed: int = 0) -> ClosedGrasp:
        """Protocol steps 1-3 (``GraspSimulation.close``) for (grasp, obj, seed), then live mode
        from the closed grasp with the light-touch set-point. On any error (ValueError) the
        previous scenario stays loaded, unchanged."""
        sim = GraspSimulation(grasp, obj, seed=seed, settings=self.settings)
        closed = sim.close()
        sc = sim.scene
        self._sim, self.closed = sim, closed
        self.model, self.data, self.scene = sim.model, sim.data, sc
        self.grasp, self.obj, self.seed = grasp, obj, int(seed)
        self.q_hold_rad = self.data.ctrl[sc.actuator_ids].copy()
        self._q_sp = self.q_hold_rad.copy()
        self._n_setpoints = 0
        jids = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in JOINT_NAMES]
        self._full_dof_adr = self.model.jnt_dofadr[jids].astype(int)
        self._object_geom_mask = np.zeros(self.model.ngeom, dtype=bool)
        self._object_geom_mask[sc.object_geom_ids] = True
        self._t0_s = float(self.data.time)
        self._residual_s = 0.0
        self._z_table0_m = float(self.data.mocap_pos[sc.table_mocap_id, 2])
        self._h_m = 0.0
        self._f_lift_n = 0.0
        self._table_removed = False
        return closed

    def _need(self) -> GraspSimulation:
        if self._sim is None:
            raise ValueError("no scenario loaded: call load() first")
        return self._sim

    @property
    def loaded(self) -> bool:
        return self._sim is not None

    @property
    def control_period_s(self) -> float:
        return self.settings.control_steps * self.settings.timestep_s

    @property
    def time_s(self) -> float:
        """Simulated time since the scenario's closed grasp (s)."""
        self._need()
        return float(self.data.time) - self._t0_s

    @property
    def object_weight_n(self) -> float:
        """The object's true weight m g (N)."""
        self._need()
        return self.scene.object_mass_kg * self.settings.gravity_m_s2

    # --- commands ------------------------------------------------------------------------
    def set_position_setpoints(self, q_d_rad) -> None:
        """Set the 12 impedance set-points q_d (rad, ACTUATED_JOINT_NAMES order); they act from
        the next control period on. NaN/inf, wrong length, or more than
        ``bounds.SETPOINT_REJECT_MARGIN_RAD`` outside the joint range -> ValueError, nothing
        changes; within that, clamped into the joint range +- tau_max / k_p
        (``bounds.limit_setpoints``), so that MuJoCo never sees a huge control."""
        self._need()
        q = finite_vector(q_d_rad, N_ACTUATED, "q_d_rad")
        q, _ = limit_setpoints(q, self.settings.k_p_nm_per_rad)
        self._q_sp = q
        self._n_setpoints += 1

    @property
    def q_setpoint_rad(self) -> np.ndarray:
        """The set-point the actuators track now (12,)."""
        self._need()
        return self._q_sp.copy()

    def set_lift_force(self, f_lift_n: float) -> None:
        """The arm's lifting force F_lift (N, >= 0, finite); see the module docstring."""
        self._need()
        f = _finite_number(f_lift_n, "f_lift_n")
        if f < 0.0:
            raise ValueError(f"f_lift_n must be >= 0, got {f_lift_n!r}")
        self._f_lift_n = f

    @property
    def lift_force_n(self) -> float:
        self._need()
        return self._f_lift_n

    @property
    def lift_height_m(self) -> float:
        """h: the hand's rise since the closed grasp (m)."""
        self._need()
        return self._h_m

    def _place_table(self) -> None:
        # arm frame (module docstring): the table sinks by h, and by table_drop_m once removed
        drop = self.settings.table_drop_m if self._table_removed else 0.0
        self.data.mocap_pos[self.scene.table_mocap_id, 2] = self._z_table0_m - self._h_m - drop

    def remove_table(self) -> bool:
        """Move the table ``table_drop_m`` down (protocol step 5). False if already removed."""
        self._need()
        if self._table_removed:
            return False
        self._table_removed = True
        self._place_table()
        return True

    @property
    def table_removed(self) -> bool:
        self._need()
        return self._table_removed

    # --- time ----------------------------------------------------------------------------
    def step(self, dt_s: float) -> int:
        """Advance by dt_s (s, finite, >= 0) in whole control periods (remainder carried);
        returns the number of control periods stepped."""
        self._need()
        dt = _finite_number(dt_s, "dt_s")
        if dt < 0.0:
            raise ValueError(f"dt_s must be >= 0, got {dt_s!r}")
        T = self.control_period_s  # noqa: N806
        total = self._residual_s + dt
        n = int(math.floor(total / T + 1e-9))
        self._residual_s = max(0.0, total - n * T)
        self.step_periods(n)
        return n

    def step_periods(self, n: int) -> None:
        """Advance n >= 0 control periods: per period the arm model moves the hand, the
        set-point is applied and ``control_steps`` physics steps run."""
        self._need()
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be an integer >= 0, got {n!r}")
        sc, m, d = self.scene, self.model, self.data
        T = self.control_period_s  # noqa: N806
        k = self.settings.control_steps
        rising = self._f_lift_n > self.object_weight_n
        h_max = self.lift.max_lift_height_m
        d.ctrl[sc.actuator_ids] = self._q_sp
        for _ in range(int(n)):
            if rising and self._h_m < h_max:
                self._h_m = min(h_max, self._h_m + self.lift.lift_speed_m_s * T)
                self._place_table()
            mujoco.mj_step(m, d, nstep=k)

    # --- state ---------------------------------------------------------------------------
    def joint_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q16 rad, qdot16 rad/s, effort16 N m), JOINT_NAMES order; effort: module docstring."""
        self._need()
        d, sc = self.data, self.scene
        q = d.qpos[sc.full_qpos_adr].copy()
        qd = d.qvel[self._full_dof_adr].copy()
        eff = np.zeros(len(JOINT_NAMES))
        eff[_ACT_IN_FULL] = d.actuator_force[sc.actuator_ids]
        return q, qd, eff

    def actuator_torques_nm(self) -> np.ndarray:
        """(12,) actuator torques of the last physics step (N m), ACTUATED_JOINT_NAMES order."""
        self._need()
        return self.data.actuator_force[self.scene.actuator_ids].copy()

    def object_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_object_m (3,), quat_xyzw_world_object (4,)): the object frame in the world."""
        self._need()
        a = self.scene.object_qpos_adr
        q = self.data.qpos[a + 3:a + 7]
        quat = np.array([q[1], q[2], q[3], q[0]], dtype=float)
        return self._to_world(self.data.qpos[a:a + 3]), quat / np.linalg.norm(quat)

    def _to_world(self, p_sim_m) -> np.ndarray:
        """p_world = p_sim + h e_z (arm frame -> world, module docstring); (3,) or (N, 3)."""
        p = np.array(p_sim_m, dtype=float)
        p[..., 2] += self._h_m
        return p

    def hand_pose_world(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_hand_m, quat_xyzw_world_hand): the palm (hand frame) in the world."""
        self._need()
        i = self.scene.palm_mocap_id
        q = self.data.mocap_quat[i]
        quat = np.array([q[1], q[2], q[3], q[0]], dtype=float)
        return self._to_world(self.data.mocap_pos[i]), quat / np.linalg.norm(quat)

    def hand_pose_in_object(self) -> tuple[np.ndarray, np.ndarray]:
        """T_object_hand = T_world_object^-1 T_world_hand: (p_object_hand_m, quat_xyzw_object_hand)
        (the palm origin and orientation in the object frame, like ``Grasp``):
        p = R_wo^T (p_wh - p_wo), R = R_wo^T R_wh."""
        p_o, q_o = self.object_pose_world()
        p_h, q_h = self.hand_pose_world()
        R_o = Rotation.from_quat(q_o)  # noqa: N806
        p = R_o.inv().apply(p_h - p_o)
        quat = (R_o.inv() * Rotation.from_quat(q_h)).as_quat()
        return p, quat

    # --- sensing -------------------------------------------------------------------------
    def point_cloud_world(self, camera_pos_m, look_at_m, width: int, height: int,
                          fov_deg: float, max_range_m: float = 5.0,
                          include_table: bool = False) -> np.ndarray:
        """(N, 3) points on the object seen by the depth camera (module docstring), world (m);
        with ``include_table`` also the table-top hits (the support plane world z = 0 while
        the table is in place), never the hand's."""
        self._need()
        rng_m = _finite_number(max_range_m, "max_range_m")
        if rng_m <= 0.0:
            raise ValueError(f"max_range_m must be > 0, got {max_range_m!r}")
        dirs = camera_rays(camera_pos_m, look_at_m, width, height, fov_deg)
        c = np.array(camera_pos_m, dtype=float)
        c[2] -= self._h_m  # world -> arm frame: p_sim = p_world - h e_z
        m, d = self.model, self.data
        mujoco.mj_kinematics(m, d)  # geom poses of the current qpos (read-only for the state)
        n = len(dirs)
        geom = np.full(n, -1, dtype=np.int32)
        dist = np.full(n, -1.0)
        mujoco.mj_multiRay(m, d, c, dirs.ravel(), None, True, -1, geom, dist, None, n, rng_m)
        hit = (geom >= 0) & (dist >= 0.0)
        keep = self._object_geom_mask.copy()
        keep[self.scene.table_geom_id] = bool(include_table)
        hit[hit] = keep[geom[hit]]
        return self._to_world(c[None, :] + dist[hit, None] * dirs[hit])

    def contact_forces_hand(self) -> FingerContactForces:
        """Hand-object contact forces per finger and palm (module docstring)."""
        self._need()
        m, d, sc = self.model, self.data, self.scene
        nb = len(CONTACT_BODIES)
        f_sum = np.zeros((nb, 3))
        p_wsum = np.zeros((nb, 3))
        p_sum = np.zeros((nb, 3))
        w_sum = np.zeros(nb)
        cnt = np.zeros(nb, dtype=int)
        f6 = np.zeros(6)
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self._object_geom_mask[g2] and sc.hand_geom_mask[g1]:
                hand_g, sign = g1, 1.0
            elif self._object_geom_mask[g1] and sc.hand_geom_mask[g2]:
                hand_g, sign = g2, -1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, i, f6)
            f_world = sign * (np.asarray(c.frame).reshape(3, 3).T @ f6[:3])
            fi = int(sc.geom_finger[hand_g])
            row = fi if fi >= 0 else nb - 1
            mag = float(np.linalg.norm(f_world))
            f_sum[row] += f_world
            p_c = self._to_world(c.pos)
            p_wsum[row] += mag * p_c
            p_sum[row] += p_c
            w_sum[row] += mag
            cnt[row] += 1
        p = np.full((nb, 3), np.nan)
        for r in range(nb):
            if cnt[r]:
                p[r] = p_wsum[r] / w_sum[r] if w_sum[r] > 1e-12 else p_sum[r] / cnt[r]
        return FingerContactForces(names=CONTACT_BODIES, f_object_world_n=f_sum, p_world_m=p,
                                   n_contacts=cnt)


__all__ = ["CONTACT_BODIES", "ArmLiftSettings", "BridgeSim", "FingerContactForces",
           "camera_rays", "with_mass"]
