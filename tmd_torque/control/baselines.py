"""Compatibility: the paper's baselines moved to ``tmd_torque.torques.baselines`` (issue 10)."""

from tmd_torque.torques.baselines import (
    F_REF_SCALED_N,  # noqa: F401
    N_FINGERS,  # noqa: F401
    TAU_BC_PER_FINGER_NM,  # noqa: F401
    baseline_constant_nm,  # noqa: F401
    baseline_scaled_nm,  # noqa: F401
)
