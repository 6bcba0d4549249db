"""The one adapter from a predictor to the simulation's torque source (paper Sec. V-A).

A torque source of the simulated protocol is any callable

    source(closed: ClosedGrasp, f_g_n: float) -> tau_nm, shape (12,), ACTUATED_JOINT_NAMES order,

called once per run after the fingers closed (``tmd_torque.sim.protocol``). ``PredictorSource``
turns a ``Predictor`` (``tmd_torque.torques.protocol``) into one: for a closed grasp the inputs
of Eq. (7) are what the robot would have at that moment,

    q   = closed.q_closed_rad (measured after closing),
    h   = closed.p_object_hand_m, closed.quat_xyzw_object_hand (actual pose at closing),
    F_g = f_g_n,
    obj = closed.obj (for predictors on a known object: the optimizer),
    o   = the SDF in the hand frame (only for predictors that need a grid): of the object's
          mesh (``sdf="exact"``) or of the voxelizer's completion of one synthetic depth view
          (``sdf="observed"``: ``tmd_torque.perception.single_view.complete_object``, seeded by the
          object, computed once per object; its grid by ``perception.sdf_grid.sdf_for_observed``,
          the core's ``OBSERVED_SDF_METHOD``).

Sensor noise (``set_sensor_noise``, ``tmd_torque.perception.noise``): for the sources whose
inputs come through the robot's sensors (``perceives``: the predictors that need a grid, i.e.
the network) the evaluation sets a ``SensorNoise`` and the grasp's seed before each grasp; then
q' = q + joint-encoder noise, T_hand_object' = dT T_hand_object (hand-pose calibration error;
the grid and the hand pose both use it) and, for ``sdf="observed"``, the single view is rendered
with the depth-camera and mask noise and completed anew (not cached). The optimizer (the ground
truth, an oracle on the exact state) and the baselines (they read F_g only) are not perturbed.

The raw prediction is returned (not clamped: the protocol validates and applies it). Predictors
that ignore q (``needs_q=False``: the baselines, zero) also accept ``closed=None``.

``closed`` is duck-typed (``tmd_torque.sim.protocol.ClosedGrasp``): this package sits below
``tmd_torque.sim`` and does not import it.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.hand.description import N_ACTUATED
from tmd_torque.torques.baselines import baseline_constant_nm, baseline_scaled_nm
from tmd_torque.torques.protocol import PredictionInput, Predictor

SDF_MODES = (None, "exact", "observed")


def T_hand_object(p_object_hand_m, quat_xyzw_object_hand) -> np.ndarray:  # noqa: N802
    """4x4 pose of the object in the hand frame from the hand pose in the object frame."""
    from scipy.spatial.transform import Rotation

    T_oh = np.eye(4)
    T_oh[:3, :3] = Rotation.from_quat(quat_xyzw_object_hand).as_matrix()
    T_oh[:3, 3] = p_object_hand_m
    return np.linalg.inv(T_oh)


class PredictorSource:
    """Torque source ``source(closed, f_g_n)`` of ``predictor`` (module docstring).

    Args:
        predictor: the node's predictor of the same registry entry.
        sdf: where the grid comes from for predictors that need one: ``"exact"`` (the object's
            mesh) or ``"observed"`` (completed single view); None for predictors without one.
    """

    def __init__(self, predictor: Predictor, sdf: str | None = None):
        if sdf not in SDF_MODES:
            raise ValueError(f"sdf must be one of {SDF_MODES}, got {sdf!r}")
        if predictor.needs_grid and sdf is None:
            raise ValueError(f"predictor {predictor.name} needs a grid: give sdf='exact' or "
                             "'observed'")
        self.predictor = predictor
        self.name = predictor.name
        self.sdf = sdf
        self._completed: dict[str, object] = {}
        #: the sensor noise of the next predictions (``set_sensor_noise``); None: exact inputs
        self.sensor_noise = None
        self._noise_seed: tuple | None = None

    @property
    def perceives(self) -> bool:
        """Whether the inputs come through the robot's sensors (a grid: the network), so that
        the sensor noise applies (module docstring)."""
        return bool(self.predictor.needs_grid)

    def set_sensor_noise(self, noise, seed=()) -> None:
        """Perturb the next predictions' inputs with ``noise`` (a ``SensorNoise``) drawn from
        ``noise.generators(seed)`` (the grasp's seed; the same draws on every call). None, an
        inactive level or a source that does not perceive: exact inputs."""
        on = noise is not None and noise.active and self.perceives
        self.sensor_noise = noise if on else None
        self._noise_seed = tuple(int(v) for v in seed) if on else None

    def sdf_for(self, closed, T_hand_object_m=None, view_rng=None) -> np.ndarray:
        """The SDF grid (DEFAULT_GRID, hand frame, m) of the closed grasp (``self.sdf``), with
        the object at ``T_hand_object_m`` (default: the actual pose) and, with ``view_rng``
        and a sensor noise that perturbs views, the single view rendered noisy."""
        from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object, sdf_for_observed

        T = T_hand_object(closed.p_object_hand_m, closed.quat_xyzw_object_hand) \
            if T_hand_object_m is None else T_hand_object_m
        mesh = closed.obj.mesh
        if self.sdf == "observed":
            from tmd_torque.perception.single_view import complete_object

            key = closed.obj.spec
            oid = closed.grasp.meta.get("object_id") or key
            noise = self.sensor_noise
            if view_rng is not None and noise is not None and noise.perturbs_view:
                return sdf_for_observed(complete_object(
                    mesh, oid, view_noise=lambda v: noise.apply_to_view(v, view_rng))[0],
                    T, DEFAULT_GRID)
            if key not in self._completed:
                self._completed[key] = complete_object(mesh, oid)[0]
            return sdf_for_observed(self._completed[key], T, DEFAULT_GRID)
        return sdf_for_object(mesh, T, DEFAULT_GRID)

    def prediction_input(self, closed, f_g_n: float) -> PredictionInput:
        """The Eq. (7) inputs of the closed grasp (module docstring)."""
        pred = self.predictor
        if closed is None:
            if pred.needs_q or pred.needs_hand_pose or pred.needs_grid or pred.needs_object:
                raise ValueError(f"torque source {self.name} needs the closed grasp")
            return PredictionInput(q_rad=np.zeros(N_ACTUATED), f_g_n=f_g_n)  # q is not read
        if self.sensor_noise is not None:
            return self._noisy_input(closed, f_g_n)
        return PredictionInput(
            q_rad=closed.q_closed_rad, f_g_n=f_g_n, p_object_hand_m=closed.p_object_hand_m,
            quat_xyzw_object_hand=closed.quat_xyzw_object_hand,
            sdf=self.sdf_for(closed) if pred.needs_grid else None, obj=closed.obj)

    def _noisy_input(self, closed, f_g_n: float) -> PredictionInput:
        """The inputs as the sensors give them (module docstring; ``perception.noise``)."""
        from scipy.spatial.transform import Rotation

        noise = self.sensor_noise
        rng = noise.generators(self._noise_seed)
        q = noise.joint_angles(closed.q_closed_rad, rng["joints"])
        T_ho = noise.pose_error(rng["pose"]) @ T_hand_object(closed.p_object_hand_m,
                                                             closed.quat_xyzw_object_hand)
        T_oh = np.linalg.inv(T_ho)
        sdf = self.sdf_for(closed, T_ho, rng["depth"]) if self.predictor.needs_grid else None
        return PredictionInput(
            q_rad=q, f_g_n=f_g_n, p_object_hand_m=T_oh[:3, 3],
            quat_xyzw_object_hand=Rotation.from_matrix(T_oh[:3, :3]).as_quat(), sdf=sdf,
            obj=closed.obj)

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        return np.asarray(self.predictor.fn(self.prediction_input(closed, f_g_n)), dtype=float)


def baseline_constant_predictor() -> Predictor:
    return Predictor(
        "baseline_constant", lambda inp: baseline_constant_nm(), needs_q=False,
        description="paper Sec. V-A: 1.6 N m at each second joint, 0.8 N m at each coupled joint")


def baseline_scaled_predictor() -> Predictor:
    return Predictor(
        "baseline_scaled", lambda inp: baseline_scaled_nm(inp.f_g_n), needs_q=False,
        description="paper Sec. V-A: (F_g / 10 N) times the constant baseline")


def zero_predictor() -> Predictor:
    return Predictor("zero", lambda inp: np.zeros(N_ACTUATED), needs_q=False,
                     description="tau = 0: the set-point equals the measured q (for tests)")


class BaselineConstant(PredictorSource):
    """tau_bc: 1.6 N m at each j1, 0.8 N m at each coupled j2, 0 at j0 (Sec. V-A)."""

    def __init__(self):
        super().__init__(baseline_constant_predictor())


class BaselineScaled(PredictorSource):
    """tau_bs = (F_g / 10 N) tau_bc (Sec. V-A)."""

    def __init__(self):
        super().__init__(baseline_scaled_predictor())


class ZeroTorques(PredictorSource):
    """tau = 0: the impedance set-point equals the measured closed q (Eq. 8 with tau = 0)."""

    def __init__(self):
        super().__init__(zero_predictor())


def _finite_torques(tau_nm, what: str = "tau_nm") -> np.ndarray:
    """``tmd_torque.sim.protocol.check_torques`` (this package does not import the sim)."""
    from tmd_torque.bounds import finite_vector

    return finite_vector(tau_nm, N_ACTUATED, what, " (N m)")


class FixedTorques:
    """A fixed torque vector (12,), N m, whatever the grasp and F_g (e.g. stored predictions);
    a source only (no predictor behind it)."""

    name = "fixed"

    def __init__(self, tau_nm):
        self.tau_nm = _finite_torques(tau_nm)

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        return self.tau_nm.copy()
