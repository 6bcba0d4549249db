"""The torque network as a torque source of the simulated protocol and as a node predictor.

Simulation (``tmd_torque.sim.torque_sources``, names ``network`` and ``network-observed``): for a
closed grasp the inputs of Eq. (7) are what the robot would have at that moment: q = the measured
q_closed, h = the actual hand pose relative to the object at closing, F_g, and o = the SDF in the
hand frame of either the object's mesh (``network``: exact observation) or the voxelizer's
completion of one synthetic depth view (``network-observed``: the view of
``tmd_torque.data.observations.complete_object``, seeded by the object, computed once per object).

Node (``tmd_torque.control.predictors``, name ``network``): the latest SdfGrid, the hand pose in
the object frame and q from the node's inputs; the encoder runs once per grid (keyed by the grid's
bytes), the head per request.
"""

from __future__ import annotations

import numpy as np

from tmd_torque.network.model import pose_features


def _T_hand_object(p_hand_object_m, quat_xyzw_object_hand) -> np.ndarray:  # noqa: N802
    from scipy.spatial.transform import Rotation

    T_oh = np.eye(4)
    T_oh[:3, :3] = Rotation.from_quat(quat_xyzw_object_hand).as_matrix()
    T_oh[:3, 3] = p_hand_object_m
    return np.linalg.inv(T_oh)


class NetworkTorques:
    """Torque source ``network`` (exact SDF) / ``network-observed`` (completed single view)."""

    def __init__(self, observed: bool = False, weights=None, runtime: str = "onnxruntime"):
        from tmd_torque.network.runtime import NetworkPredictor

        self.observed = bool(observed)
        self.name = "network-observed" if observed else "network"
        self.net = NetworkPredictor(weights, runtime=runtime)
        self._completed: dict[str, object] = {}
        #: compute time (s) of the latest prediction (encoder + head)
        self.last_compute_s = float("nan")

    def sdf_for(self, closed) -> np.ndarray:
        from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object

        T = _T_hand_object(closed.p_hand_object_m, closed.quat_xyzw_object_hand)
        mesh = closed.obj.mesh
        if self.observed:
            key = closed.obj.spec
            if key not in self._completed:
                from tmd_torque.data.observations import complete_object

                oid = closed.grasp.meta.get("object_id") or key
                self._completed[key] = complete_object(mesh, oid)[0]
            mesh = self._completed[key]
        return sdf_for_object(mesh, T, DEFAULT_GRID)

    def __call__(self, closed, f_g_n: float) -> np.ndarray:
        sdf = self.sdf_for(closed)
        pf = pose_features(closed.p_hand_object_m, closed.quat_xyzw_object_hand)
        out = self.net.predict(sdf, pf, closed.q_closed_rad, float(f_g_n))
        self.last_compute_s = out.compute_s
        return out.tau_nm


def network_observed_source() -> NetworkTorques:
    return NetworkTorques(observed=True)


def network_predictor(weights: str | None = None, runtime: str = "onnxruntime",
                      threads: int = 1):
    """A ``control.predictors.Predictor`` named ``network`` (needs hand pose and grid)."""
    from tmd_torque.control.predictors import Predictor
    from tmd_torque.network.runtime import NetworkPredictor

    net = NetworkPredictor(weights or None, runtime=runtime, threads=threads)

    def fn(inp) -> np.ndarray:
        pf = pose_features(inp.p_object_hand_m, inp.quat_xyzw_object_hand)
        return net.predict(inp.sdf, pf, inp.q_rad, inp.f_g_n).tau_nm

    return Predictor("network", fn, needs_hand_pose=True, needs_grid=True,
                     description=f"torque network (Sec. IV), weights sha256 {net.sha256}, "
                                 f"runtime {runtime}")
