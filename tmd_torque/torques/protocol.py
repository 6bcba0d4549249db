"""The predictor protocol: the mapping F: {o, h, q, F_g} -> tau of paper Eq. (7).

A predictor takes a ``PredictionInput`` (joint angles q, F_g, optionally the hand pose h in the
object frame, the SDF observation o and, for predictors on a known object, the object model) and
returns 12 torques (N m). ``predict_safe`` wraps every predictor with the guarantees the nodes
rely on: inputs validated, a non-finite or wrongly shaped prediction raises instead of being
used, and the result is clamped to the hand's torque limits.

The simulation's face of the same predictors (``source(closed, F_g) -> tau``) is
``tmd_torque.torques.adapter``; the names are in ``tmd_torque.torques.registry``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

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
        obj: the known object (``tmd_torque.objects.ObjectModel``), or None; given by the
            simulation's adapter (the closed grasp's object) to predictors that need it
            (``Predictor.needs_object``); the node never sets it.
        grid_key: identifies ``sdf`` (the node: a version counter of its latest grid), so that
            a predictor can cache work per grid (the network's encoder); None: the predictor
            identifies the grid by its content.
    """

    q_rad: np.ndarray
    f_g_n: float
    p_object_hand_m: np.ndarray | None = None
    quat_xyzw_object_hand: np.ndarray | None = None
    sdf: np.ndarray | None = None
    obj: Any = None
    grid_key: Any = None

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
    """A named torque predictor. ``fn(inp) -> (12,) tau (N m)`` before clamping.

    ``needs_*`` say which optional inputs ``fn`` reads; ``needs_q=False`` (the baselines, zero)
    means it ignores q, so the simulation's adapter may call it without a closed grasp."""

    name: str
    fn: Callable[[PredictionInput], np.ndarray]
    needs_hand_pose: bool = False
    needs_grid: bool = False
    description: str = ""
    needs_q: bool = True
    needs_object: bool = False
    #: ``prepare(sdf, grid_key) -> bool``, or None: the per-grid work done ahead of the
    #: predictions on that grid (the network's encoder: ``runtime.NetworkPredictor.encode``);
    #: True if it ran. The node calls it when a grid arrives, so a prediction on that grid
    #: (same ``grid_key``) costs only the per-step part.
    prepare: Callable[[np.ndarray, object], bool] | None = None


@dataclass(frozen=True)
class Prediction:
    tau_nm: np.ndarray        # (12,) clamped to the limits
    clamped: bool             # any element changed by the clamp
    compute_time_s: float     # wall time of the predictor itself
    predictor: str


class TorqueSource(Protocol):
    """The simulation's face: ``source(closed: ClosedGrasp, f_g_n) -> (12,) tau (N m)``."""

    def __call__(self, closed, f_g_n: float) -> np.ndarray: ...


def predict_safe(predictor: Predictor, inp: PredictionInput) -> Prediction:
    """Run ``predictor`` with the guarantees the nodes rely on (see the module docstring)."""
    if predictor.needs_hand_pose and inp.p_object_hand_m is None:
        raise ValueError(f"predictor {predictor.name} needs the hand pose")
    if predictor.needs_grid and inp.sdf is None:
        raise ValueError(f"predictor {predictor.name} needs an SDF grid")
    if predictor.needs_object and inp.obj is None:
        raise ValueError(f"predictor {predictor.name} needs the object")
    t0 = time.perf_counter()
    raw = np.asarray(predictor.fn(inp), dtype=float)
    dt = time.perf_counter() - t0
    if raw.shape != (hand.N_ACTUATED,) or not np.all(np.isfinite(raw)):
        raise ValueError(f"predictor {predictor.name} returned an invalid torque vector {raw}")
    # the clamp of tmd_torque.control.impedance.clamp_torques (limits valid by construction)
    tau = np.clip(raw, np.asarray(hand.TAU_MIN_NM, dtype=float),
                  np.asarray(hand.TAU_MAX_NM, dtype=float))
    return Prediction(tau_nm=tau, clamped=bool(np.any(tau != raw)), compute_time_s=dt,
                      predictor=predictor.name)
