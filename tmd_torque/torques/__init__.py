"""Torque sources: the mapping F: {o, h, q, F_g} -> tau of paper Eq. (7), in one place.

Below both ``tmd_torque.sim`` and ``tmd_torque.control`` (it imports neither):

- ``protocol``: ``PredictionInput``, ``Predictor``, ``Prediction``, ``predict_safe`` (the
  node's face) and the ``TorqueSource`` protocol (the simulation's face);
- ``registry``: the one registry and its naming scheme (underscores; old hyphenated spellings
  accepted as input), ``make_predictor`` / ``get_torque_source`` per name;
- ``adapter``: the one adapter from a predictor to a source of the closed grasp;
- ``baselines``: the paper's two heuristic baselines (Sec. V-A);
- ``optimizer``: the Sec. III optimizer on both faces (lazy: Pinocchio, clarabel);
- ``network``: the Sec. IV network on both faces (lazy: torch and the runtime,
  ``network.serving.DEFAULT_RUNTIME`` on both).

The node takes ``tmd_torque.torques`` as its ``predictors`` module (``available``,
``make_predictor``, ``PredictionInput``, ``predict_safe``, ``Prediction``).
"""

from tmd_torque.torques.adapter import (
    BaselineConstant,
    BaselineScaled,
    FixedTorques,
    PredictorSource,
    ZeroTorques,
)
from tmd_torque.torques.protocol import (
    Prediction,
    PredictionInput,
    Predictor,
    TorqueSource,
    predict_safe,
)
from tmd_torque.torques.registry import (
    available,
    canonical_name,
    get_torque_source,
    make_predictor,
    register,
    register_torque_source,
    results_key,
    torque_source_names,
)

__all__ = [
    "BaselineConstant", "BaselineScaled", "FixedTorques", "Prediction", "PredictionInput",
    "Predictor", "PredictorSource", "TorqueSource", "ZeroTorques", "available",
    "canonical_name", "get_torque_source", "make_predictor", "predict_safe", "register",
    "register_torque_source", "results_key", "torque_source_names",
]
