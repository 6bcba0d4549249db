"""Compatibility: the optimizer's node predictor is ``tmd_torque.torques.optimizer`` (issue 10).

One line per name; new code imports ``tmd_torque.torques.optimizer``.
"""

from tmd_torque.torques.optimizer import optimizer_predictor  # noqa: F401
