"""Torque predictors behind one interface: the mapping F: {o, h, q, F_g} -> tau of paper Eq. (7).

A predictor takes a ``PredictionInput`` (joint angles q, F_g, optionally the hand pose h in the
object frame and the SDF observation o) and returns 12 torques (N m). ``predict_safe`` wraps every
predictor with the guarantees the nodes rely on: inputs validated, a non-finite or wrongly shaped
prediction raises instead of being used, and the result is clamped to the hand's torque limits.

Registered: the paper's two heuristic baselines (Sec. V-A) and the Sec. III optimizer on the
contacts of a known object (``optimizer``, option ``object_spec``), and the learned network of
Sec. IV (``network``, options ``weights`` and ``runtime``; needs the hand pose and the grid).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tmd_torque.control.baselines import baseline_constant_nm, baseline_scaled_nm
from tmd_torque.control.impedance import clamp_torques
from tmd_torque.hand import description as hand


@dataclass(frozen=True)
class PredictionInput:
    """What a prediction needs (Eq. 7). Arrays in ACTUATED_JOINT_NAMES order, SI units.

    Attributes:
        q_rad: (12,) measured joint angles (rad).
        f_g_n: magnitude of the gravitational force (N), finite and >= 0.
        p_object_hand_m: (3,) hand position in the object frame (m), or None.
        quat_xyzw_object_hand: (4,) unit quaternion of the hand in the object frame, or None.
        sdf: (nx, ny, nz) signed distance grid in the hand frame, or None.
    """

    q_rad: np.ndarray
    f_g_n: float
    p_object_hand_m: np.ndarray | None = None
    quat_xyzw_object_hand: np.ndarray | None = None
    sdf: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.q_rad, dtype=float)
        if q.shape != (hand.N_ACTUATED,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q_rad must be {hand.N_ACTUATED} finite values, got {q.shape}")
        object.__setattr__(self, "q_rad", q)
        f = float(self.f_g_n)
        if not math.isfinite(f) or f < 0.0:
            raise ValueError(f"f_g_n must be finite and >= 0, got {self.f_g_n!r}")
        object.__setattr__(self, "f_g_n", f)
        if (self.p_object_hand_m is None) != (self.quat_xyzw_object_hand is None):
            raise ValueError("give both the hand position and orientation, or neither")
        if self.p_object_hand_m is not None:
            p = np.asarray(self.p_object_hand_m, dtype=float)
            quat = np.asarray(self.quat_xyzw_object_hand, dtype=float)
            if p.shape != (3,) or not np.all(np.isfinite(p)):
                raise ValueError("p_object_hand_m must be 3 finite values")
            if quat.shape != (4,) or not np.all(np.isfinite(quat)) \
                    or abs(np.linalg.norm(quat) - 1.0) > 1e-3:
                raise ValueError("quat_xyzw_object_hand must be a unit quaternion (x y z w)")
            object.__setattr__(self, "p_object_hand_m", p)
            object.__setattr__(self, "quat_xyzw_object_hand", quat / np.linalg.norm(quat))
        if self.sdf is not None:
            sdf = np.asarray(self.sdf, dtype=np.float32)
            if sdf.ndim != 3 or not np.all(np.isfinite(sdf)):
                raise ValueError("sdf must be a finite 3-D grid")
            object.__setattr__(self, "sdf", sdf)


@dataclass(frozen=True)
class Predictor:
    """A named torque predictor. ``fn(inp) -> (12,) tau (N m)`` before clamping."""

    name: str
    fn: Callable[[PredictionInput], np.ndarray]
    needs_hand_pose: bool = False
    needs_grid: bool = False
    description: str = ""


@dataclass(frozen=True)
class Prediction:
    tau_nm: np.ndarray        # (12,) clamped to the limits
    clamped: bool             # any element changed by the clamp
    compute_time_s: float     # wall time of the predictor itself
    predictor: str


_REGISTRY: dict[str, Callable[..., Predictor]] = {}


def register(name: str, factory: Callable[..., Predictor]) -> None:
    """Register a predictor factory under ``name`` (``factory(**options) -> Predictor``)."""
    _REGISTRY[name] = factory


def available() -> list[str]:
    return sorted(_REGISTRY)


def make_predictor(name: str, **options) -> Predictor:
    if name not in _REGISTRY:
        raise ValueError(f"unknown predictor {name!r}; available: {available()}")
    try:
        return _REGISTRY[name](**options)
    except TypeError as err:
        raise ValueError(f"predictor {name!r} does not take the options {options}: {err}") \
            from err


def predict_safe(predictor: Predictor, inp: PredictionInput) -> Prediction:
    """Run ``predictor`` with the guarantees the nodes rely on (see the module docstring)."""
    if predictor.needs_hand_pose and inp.p_object_hand_m is None:
        raise ValueError(f"predictor {predictor.name} needs the hand pose")
    if predictor.needs_grid and inp.sdf is None:
        raise ValueError(f"predictor {predictor.name} needs an SDF grid")
    t0 = time.perf_counter()
    raw = np.asarray(predictor.fn(inp), dtype=float)
    dt = time.perf_counter() - t0
    if raw.shape != (hand.N_ACTUATED,) or not np.all(np.isfinite(raw)):
        raise ValueError(f"predictor {predictor.name} returned an invalid torque vector {raw}")
    tau = clamp_torques(raw, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
    return Prediction(tau_nm=tau, clamped=bool(np.any(tau != raw)), compute_time_s=dt,
                      predictor=predictor.name)


register("baseline_constant", lambda: Predictor(
    "baseline_constant", lambda inp: baseline_constant_nm(),
    description="paper Sec. V-A: 1.6 N m at each second joint, 0.8 N m at each coupled joint"))
register("baseline_scaled", lambda: Predictor(
    "baseline_scaled", lambda inp: baseline_scaled_nm(inp.f_g_n),
    description="paper Sec. V-A: (F_g / 10 N) times the constant baseline"))


def _optimizer_factory(**options) -> Predictor:
    """The torque optimizer (Sec. III) on the contacts of a known object: needs ``object_spec``
    and the hand pose in the object frame (imported lazily: it pulls in Pinocchio and clarabel)."""
    from tmd_torque.optimizer.predictor import optimizer_predictor

    return optimizer_predictor(**options)


register("optimizer", _optimizer_factory)


def _network_factory(**options) -> Predictor:
    """The torque network (Sec. IV) from shipped or given weights (``weights``: base path;
    ``runtime``: ``tmd_torque.network.runtime.RUNTIMES``); imported lazily (torch, onnxruntime)."""
    from tmd_torque.network.sources import network_predictor

    return network_predictor(**options)


register("network", _network_factory)
