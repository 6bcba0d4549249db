"""Compatibility: the optimizer's torque source is ``tmd_torque.torques.optimizer`` (issue 10).

One line per name; new code imports ``tmd_torque.torques.optimizer``.
"""

from tmd_torque.torques.optimizer import (
    CONTACT_MODES,  # noqa: F401
    OptimizerInfeasibleError,  # noqa: F401
    OptimizerTorques,  # noqa: F401
    mujoco_contact_problem,  # noqa: F401
)
