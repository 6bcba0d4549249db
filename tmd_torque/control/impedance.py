"""Impedance set-point law of the paper, Sec. IV-C, Eq. (8).

The joint-level impedance controller is

    tau = k_p (q_d - q_m) - k_d qdot.

In the static grasp (qdot = 0) it applies a desired torque tau when the set-point is

    q_d = tau / k_p + q_m.                                                     (8)

Before the conversion every torque is clamped into [tau_min, tau_max] (the hand's limits), so that
whatever the torque source says, the controller never commands more than the limit at the current
measured position. Inputs are validated: any non-finite value or wrong length raises ``ValueError``
and nothing is computed.
"""

from __future__ import annotations

import numpy as np

#: Default joint stiffness (N m/rad): the upper end of 3.69-5 N m/rad that the authors' own
#: simulation of this hand used (hand-and-peers-facts.md).
DEFAULT_K_P_NM_PER_RAD = 5.0
#: Default joint damping (N m s/rad), within the authors' 0.25-0.36 N m s/rad.
DEFAULT_K_D_NMS_PER_RAD = 0.3


def _as_vector(name: str, value, n: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} must have length {n}, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf: {arr.tolist()}")
    return arr


def clamp_torques(tau_nm, tau_min_nm, tau_max_nm) -> np.ndarray:
    """Clamp torques element-wise into [tau_min, tau_max] (N m); rejects non-finite input."""
    tau = _as_vector("tau_nm", tau_nm)
    n = tau.shape[0]
    lo = _as_vector("tau_min_nm", tau_min_nm, n)
    hi = _as_vector("tau_max_nm", tau_max_nm, n)
    if np.any(lo > hi):
        raise ValueError("tau_min_nm must not exceed tau_max_nm")
    return np.clip(tau, lo, hi)


def setpoint_q_d(tau_nm, q_m_rad, k_p_nm_per_rad, tau_min_nm, tau_max_nm) -> np.ndarray:
    """Desired joint positions q_d = clamp(tau) / k_p + q_m (rad), Eq. (8).

    Args:
        tau_nm: desired joint torques (N m), length L.
        q_m_rad: measured joint positions (rad), length L.
        k_p_nm_per_rad: joint stiffness (N m/rad), scalar or length L, strictly positive.
        tau_min_nm, tau_max_nm: torque limits (N m), scalar or length L.
    """
    tau = _as_vector("tau_nm", tau_nm)
    n = tau.shape[0]
    q_m = _as_vector("q_m_rad", q_m_rad, n)
    k_p = _as_vector("k_p_nm_per_rad", k_p_nm_per_rad, n)
    if np.any(k_p <= 0.0):
        raise ValueError(f"k_p_nm_per_rad must be > 0, got {k_p.tolist()}")
    tau_c = clamp_torques(tau, tau_min_nm, tau_max_nm)
    return tau_c / k_p + q_m


def torque_from_setpoint(q_d_rad, q_m_rad, k_p_nm_per_rad, qdot_rad_s=0.0,
                         k_d_nms_per_rad=0.0) -> np.ndarray:
    """The impedance law itself, tau = k_p (q_d - q_m) - k_d qdot (N m); the inverse of Eq. (8)."""
    q_d = _as_vector("q_d_rad", q_d_rad)
    n = q_d.shape[0]
    q_m = _as_vector("q_m_rad", q_m_rad, n)
    k_p = _as_vector("k_p_nm_per_rad", k_p_nm_per_rad, n)
    qdot = _as_vector("qdot_rad_s", qdot_rad_s, n)
    k_d = _as_vector("k_d_nms_per_rad", k_d_nms_per_rad, n)
    return k_p * (q_d - q_m) - k_d * qdot
