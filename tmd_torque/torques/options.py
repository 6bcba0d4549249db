"""What a predictor is built with, from the settings a node (or any front end) holds, and the
grid the torque network accepts.

``predictor_options`` maps the settings to ``make_predictor``'s options: the network
predictors (``network``, ``network_observed``) take ``weights`` (a base path; None: the shipped
weights), ``runtime`` (default ``network.serving.DEFAULT_RUNTIME``, the simulation's too) and,
when not the default ``serving.WARM_UP_ROUNDS``, ``warm_up``; the others take ``object_spec``
where one is given (the optimizer needs it). ``check_trained_grid`` accepts only the grid the
network was trained on (Sec. IV-A: ``perception.sdf_grid.DEFAULT_GRID``), to 1e-6 in
resolution, truncation and centre.
"""

from __future__ import annotations

from tmd_torque.network.serving import DEFAULT_RUNTIME, WARM_UP_ROUNDS, check_runtime
from tmd_torque.perception.sdf_grid import DEFAULT_GRID, GridSpec
from tmd_torque.torques.registry import canonical_name

#: the predictors that are the torque network (take weights and a runtime)
NETWORK_PREDICTORS = ("network", "network_observed")
#: tolerance of the trained-grid comparison (m)
GRID_TOLERANCE_M = 1e-6


def predictor_options(name: str, *, object_spec: str = "", network_weights: str = "",
                      network_runtime: str = DEFAULT_RUNTIME,
                      network_warm_up_rounds: int = WARM_UP_ROUNDS) -> dict:
    """``make_predictor(name, **options)``'s options (module docstring); an unknown runtime is a
    ValueError naming the choices."""
    if canonical_name(name) in NETWORK_PREDICTORS:
        options = {"weights": network_weights or None, "runtime": check_runtime(network_runtime)}
        if network_warm_up_rounds != WARM_UP_ROUNDS:
            options["warm_up"] = int(network_warm_up_rounds)
        return options
    return {"object_spec": object_spec} if object_spec else {}


def check_trained_grid(spec: GridSpec, trained: GridSpec = DEFAULT_GRID) -> None:
    """ValueError unless ``spec`` is the grid the network was trained on (module docstring)."""
    same = spec.shape == trained.shape and all(
        abs(a - b) <= GRID_TOLERANCE_M for a, b in zip(
            (spec.resolution_m, spec.truncation_m, *spec.centre_hand_m),
            (trained.resolution_m, trained.truncation_m, *trained.centre_hand_m), strict=True))
    if not same:
        raise ValueError(
            f"sdf_grid is not the grid the predictor was trained on: shape {spec.shape}, "
            f"resolution {spec.resolution_m} m, truncation {spec.truncation_m} m, centre "
            f"{tuple(round(v, 4) for v in spec.centre_hand_m)} m; expected "
            f"{trained.shape}, {trained.resolution_m}, {trained.truncation_m}, "
            f"{trained.centre_hand_m}")
