"""Compatibility: the predictor protocol and registry live in ``tmd_torque.torques`` (issue 10).

One line per name; new code imports ``tmd_torque.torques`` (``protocol``, ``registry``).
"""

from tmd_torque.torques.protocol import (
    Prediction,  # noqa: F401
    PredictionInput,  # noqa: F401
    Predictor,  # noqa: F401
    predict_safe,  # noqa: F401
)
from tmd_torque.torques.registry import (
    available,  # noqa: F401
    make_predictor,  # noqa: F401
    register,  # noqa: F401
)
