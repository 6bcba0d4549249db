"""Compatibility: the network's predictor and torque sources are ``tmd_torque.torques.network``
(issue 10). One line per name; new code imports ``tmd_torque.torques``.
"""

from tmd_torque.torques.adapter import T_hand_object as _T_hand_object  # noqa: F401
from tmd_torque.torques.network import (
    NetworkTorques,  # noqa: F401
    network_observed_source,  # noqa: F401
    network_predictor,  # noqa: F401
)
