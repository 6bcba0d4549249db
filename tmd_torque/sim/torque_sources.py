"""Compatibility: the simulation's torque sources live in ``tmd_torque.torques`` (issue 10).

``source(closed: ClosedGrasp, f_g_n) -> tau (12,)``: the one registry is
``tmd_torque.torques.registry`` (names with underscores; ``baseline-constant``,
``baseline-scaled``, ``network-observed`` accepted as input), the adapter from a predictor to a
source is ``tmd_torque.torques.adapter``. One line per name; new code imports
``tmd_torque.torques``.
"""

from tmd_torque.torques.adapter import (
    BaselineConstant,  # noqa: F401
    BaselineScaled,  # noqa: F401
    FixedTorques,  # noqa: F401
    ZeroTorques,  # noqa: F401
)
from tmd_torque.torques.protocol import TorqueSource  # noqa: F401
from tmd_torque.torques.registry import (
    get_torque_source,  # noqa: F401
    register_torque_source,  # noqa: F401
    torque_source_names,  # noqa: F401
)
