"""The paper's two heuristic torque baselines (Sec. V-A).

*baseline constant*: the same torques for every object and finger, high enough for heavy objects:
1.6 N m at each second joint (proximal flexion ``j1``) and 0.8 N m at each coupled third/fourth
joint (``j2`` driving ``j2``+``j3``); the abduction joint ``j0`` gets none.

*baseline scaled*: tau_bs = (F_g / 10 N) tau_bc.
"""

from __future__ import annotations

import math

import numpy as np

#: Per-finger constant torques (N m) for (abduction j0, proximal j1, coupled middle j2).
TAU_BC_PER_FINGER_NM = (0.0, 1.6, 0.8)
N_FINGERS = 4
#: The reference force of the scaled baseline (N).
F_REF_SCALED_N = 10.0


def baseline_constant_nm() -> np.ndarray:
    """tau_bc (12,), in ACTUATED_JOINT_NAMES order (finger-major: f1_j0, f1_j1, f1_j2, f2_j0...)."""
    return np.tile(np.asarray(TAU_BC_PER_FINGER_NM, dtype=float), N_FINGERS)


def baseline_scaled_nm(f_g_n: float) -> np.ndarray:
    """tau_bs = (F_g / 10 N) tau_bc (12,); F_g must be finite and >= 0 (N)."""
    f = float(f_g_n)
    if not math.isfinite(f) or f < 0.0:
        raise ValueError(f"f_g_n must be finite and >= 0, got {f_g_n!r}")
    return (f / F_REF_SCALED_N) * baseline_constant_nm()
