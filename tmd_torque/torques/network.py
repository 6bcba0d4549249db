"""The torque network of Sec. IV behind both faces (weights: ``tmd_torque.network.weights``).

- Node face (``network_predictor``, registry name ``network``): the latest SdfGrid, the hand
  pose in the object frame and q from the node's inputs; the encoder runs once per grid (keyed
  by the grid's bytes), the head per request.
- Simulation face (``NetworkTorques``, names ``network`` / ``network_observed``): the shared
  adapter (``tmd_torque.torques.adapter``) gives q_closed, the actual hand pose at closing, F_g
  and the SDF in the hand frame of the object's mesh (``network``: exact observation) or of the
  voxelizer's completion of one synthetic depth view (``network_observed``). ``last_compute_s``
  is the network's own compute time (encoder + head) of the latest prediction.

Both faces serve ``network.serving.DEFAULT_RUNTIME`` by default (the node's ``network_runtime``
default is the same constant), so the simulation evaluates the runtime the node serves.
torch / onnxruntime / openvino are imported when a predictor is built, not with the registry.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.network.serving import DEFAULT_RUNTIME, WARM_UP_ROUNDS
from tmd_torque.torques.adapter import PredictorSource
from tmd_torque.torques.protocol import Predictor


class _NetworkFn:
    """``fn(inp) -> tau`` of the network; keeps the compute time of the latest prediction."""

    def __init__(self, net):
        self.net = net
        self.last_compute_s = float("nan")
        #: whether the latest prediction had to run the encoder (a grid not prepared before)
        self.last_encoder_ran: bool | None = None

    def __call__(self, inp) -> np.ndarray:
        from tmd_torque.network.model import pose_features_one

        pf = pose_features_one(inp.p_object_hand_m, inp.quat_xyzw_object_hand)
        out = self.net.predict(inp.sdf, pf, inp.q_rad, inp.f_g_n, grid_key=inp.grid_key)
        self.last_compute_s = out.compute_s
        self.last_encoder_ran = out.encoder_ran
        return out.tau_nm

    def warm_up(self) -> None:
        """One call through this face on the predictor's dummy grid, then the cache emptied
        (``NetworkPredictor.warm_up`` warmed the runtime when it was built)."""
        from tmd_torque.network.runtime import dummy_grid_m
        from tmd_torque.torques.protocol import PredictionInput

        self(PredictionInput(q_rad=np.full(12, 0.4), f_g_n=5.0,
                             p_object_hand_m=np.array([0.0, 0.0, 0.12]),
                             quat_xyzw_object_hand=np.array([0.0, 0.0, 0.0, 1.0]),
                             sdf=dummy_grid_m(), grid_key=("warm-up", "face")))
        self.net.forget_grid()
        self.last_compute_s, self.last_encoder_ran = float("nan"), None


def network_predictor(weights: str | None = None, runtime: str = DEFAULT_RUNTIME,
                      threads: int = 1, warm_up: int = WARM_UP_ROUNDS) -> Predictor:
    """A ``Predictor`` named ``network`` (needs hand pose and grid); refuses missing, corrupt or
    mismatched weights (``tmd_torque.network.weights``). ``warm_up``: rounds of
    ``NetworkPredictor.warm_up`` and one call through this face, before it is returned (0:
    none)."""
    from tmd_torque.network.runtime import NetworkPredictor

    net = NetworkPredictor(weights or None, runtime=runtime, threads=threads, warm_up=warm_up)
    fn = _NetworkFn(net)
    if warm_up:
        fn.warm_up()
    return Predictor("network", fn, needs_hand_pose=True, needs_grid=True,
                     description=f"torque network (Sec. IV), weights sha256 {net.sha256}, "
                                 f"runtime {runtime}", prepare=net.encode)


class NetworkTorques(PredictorSource):
    """Torque source ``network`` (exact SDF) / ``network_observed`` (completed single view)."""

    def __init__(self, observed: bool = False, weights=None, runtime: str = DEFAULT_RUNTIME,
                 output_scale: float | None = None, name: str | None = None):
        """``output_scale``: instead of the card's calibrated one (the registry's
        ``network_x<s>`` sources; within ``runtime.OUTPUT_SCALE_RANGE``)."""
        if output_scale is not None:
            from tmd_torque.network.runtime import OUTPUT_SCALE_RANGE

            output_scale = float(output_scale)
            if not OUTPUT_SCALE_RANGE[0] <= output_scale <= OUTPUT_SCALE_RANGE[1]:
                raise ValueError(f"output_scale {output_scale} outside {OUTPUT_SCALE_RANGE}")
        super().__init__(network_predictor(weights, runtime=runtime),
                         sdf="observed" if observed else "exact")
        self.observed = bool(observed)
        self.name = name or ("network_observed" if observed else "network")
        self.net = self.predictor.fn.net
        if output_scale is not None:
            self.net.output_scale = output_scale

    @property
    def identity(self) -> str:
        """What the results depend on beyond the name (``sim.results.source_identity``): the
        weights' SHA-256 and the calibrated output scale (a card change, not a weights one)."""
        return f"weights sha256 {self.net.sha256}, output scale {self.net.output_scale!r}"

    @property
    def last_compute_s(self) -> float:
        """Compute time (s) of the latest prediction (encoder + head); NaN before the first."""
        return self.predictor.fn.last_compute_s


def network_observed_source() -> NetworkTorques:
    return NetworkTorques(observed=True)


#: error factors a of the what-if sources ``network_err<a>``
ERROR_FACTOR_RANGE = (0.0, 2.0)


class NetworkErrorScaled:
    """Simulation-only what-if ``network_err<a>``: how good must the regression be?

        tau_a = tau_opt + a (tau_net - tau_opt)

    with tau_opt the optimizer's torques (the labels' ground truth, ``optimizer`` source) and
    tau_net the shipped network's on the exact SDF (``network`` source, its calibrated output
    scale), on the same closed grasp and F_g. a = 1 is the network, a = 0 the optimizer; a = 0.5
    is a network whose every torque error is halved (same direction). It answers how the
    simulated goal numbers move with the size of the network's error, without training a
    better network. Both endpoints are within the torque limits, so every tau_a with
    0 <= a <= 1 is too (the limits are a box); the simulation clamps the others."""

    def __init__(self, factor: float, name: str | None = None):
        factor = float(factor)
        if not ERROR_FACTOR_RANGE[0] <= factor <= ERROR_FACTOR_RANGE[1]:
            raise ValueError(f"error factor {factor} outside {ERROR_FACTOR_RANGE}")
        from tmd_torque.torques.optimizer import OptimizerTorques

        self.factor = factor
        self.name = name or f"network_err{factor:.2f}"
        self.optimizer = OptimizerTorques()
        self.network = NetworkTorques()

    @property
    def identity(self) -> str:
        return f"{self.network.identity}, error factor {self.factor!r}"

    def set_sensor_noise(self, noise, seed=()) -> None:
        """The sensor noise reaches the network part only (the optimizer is the oracle)."""
        self.network.set_sensor_noise(noise, seed)

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        tau_opt = np.asarray(self.optimizer(closed, f_g_n), dtype=float)
        tau_net = np.asarray(self.network(closed, f_g_n), dtype=float)
        return tau_opt + self.factor * (tau_net - tau_opt)
