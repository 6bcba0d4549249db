"""Serving the torque network: ONNX export, inference runtimes, the cached-encoder predictor.

Runtimes (``RUNTIMES``), all batch 1 and float32, one intra-op thread by default (the node shares
the cores with MuJoCo and the executors; ENVIRONMENT.md measured one thread as steadier):

* ``torch``: eager PyTorch;
* ``torch_traced``: ``torch.jit.optimize_for_inference(torch.jit.trace(...))`` (oneDNN kernels);
* ``onnxruntime``: the model exported to ONNX (``torch.onnx.export``, TorchScript exporter) and
  run by onnxruntime's CPU provider;
* ``openvino``: the same ONNX graph compiled by OpenVINO for the CPU in f32.

The default of every face (the node, the simulation, the CLI) is ``serving.DEFAULT_RUNTIME``.
A ``NetworkPredictor`` warms itself up when it is built (``NetworkPredictor.warm_up``), so the
node's first grid and first torque message pay no first-call cost of the runtime.

The network is split in two graphs, encoder E (grid -> 512 features) and head H (features, raw
inputs -> tau): ``NetworkPredictor`` runs E only when it is given a new grid (the voxelizer
republishes only when the hand moved relative to the object) and H for every (h, q, F_g), so the
per-step cost is the head's (by default ``SplitHead``: the head in numpy with its first layer's
grid term also cached per grid, its products reading only the weights of nonzero inputs,
``head_kernels``). The weights are loaded and hash-checked by
``tmd_torque.network.weights``; the ONNX graphs are exported from them in memory at start-up.
"""

from __future__ import annotations

import io
import time
from dataclasses import dataclass

import numpy as np
import torch

from tmd_torque.network.contact_features import JAC_START, N_CONTACT, N_LINKS, N_PER_POINT_ALL
from tmd_torque.network.model import GRID_SHAPE, N_X, TRUNCATION_M, TorqueNet, make_x
from tmd_torque.network.serving import DEFAULT_RUNTIME, WARM_UP_ROUNDS, check_runtime
from tmd_torque.network.serving import RUNTIMES as RUNTIMES  # re-exported: the table


def export_onnx(model: TorqueNet) -> tuple[bytes, bytes]:
    """(encoder, head) ONNX graphs of the model, batch dimension dynamic (the head's inputs: z,
    x and, for a model with contact features, phi)."""
    import warnings

    model.eval()
    sdf = torch.zeros(1, 1, *GRID_SHAPE)
    z = torch.zeros(1, model.cfg.feature_dim)
    x = torch.zeros(1, N_X)
    x[0, -1] = 1.0
    args, names = (z, x), ["z", "x"]
    if model.uses_contacts:
        args, names = (z, x, torch.zeros(1, N_CONTACT)), ["z", "x", "phi"]
    enc, head = io.BytesIO(), io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(model.encoder, (sdf,), enc, dynamo=False, input_names=["sdf"],
                          output_names=["z"], dynamic_axes={"sdf": {0: "b"}, "z": {0: "b"}},
                          opset_version=17)
        torch.onnx.export(model.head, args, head, dynamo=False, input_names=names,
                          output_names=["tau"],
                          dynamic_axes={**{n: {0: "b"} for n in names}, "tau": {0: "b"}},
                          opset_version=17)
    return enc.getvalue(), head.getvalue()


class _Torch:
    def __init__(self, model: TorqueNet, traced: bool):
        self.model = model.eval()
        self.enc, self.head = model.encoder, model.head
        if traced:
            with torch.no_grad():
                sdf = torch.zeros(1, 1, *GRID_SHAPE)
                x = torch.zeros(1, N_X)
                z = model.encoder(sdf)
                args = (z, x, torch.zeros(1, N_CONTACT)) if model.uses_contacts else (z, x)
                self.enc = torch.jit.optimize_for_inference(
                    torch.jit.trace(model.encoder, (sdf,)))
                self.head = torch.jit.optimize_for_inference(torch.jit.trace(model.head, args))

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.enc(torch.from_numpy(sdf)).numpy()

    def run_head(self, z: np.ndarray, x: np.ndarray, phi: np.ndarray | None = None
                 ) -> np.ndarray:
        args = [torch.from_numpy(z), torch.from_numpy(x)]
        if phi is not None:
            args.append(torch.from_numpy(phi))
        with torch.no_grad():
            return self.head(*args).numpy()


class _Ort:
    def __init__(self, model: TorqueNet, threads: int):
        import onnxruntime as ort

        enc, head = export_onnx(model)
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        prov = ["CPUExecutionProvider"]
        self.enc = ort.InferenceSession(enc, so, providers=prov)
        self.head = ort.InferenceSession(head, so, providers=prov)

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        return self.enc.run(None, {"sdf": sdf})[0]

    def run_head(self, z: np.ndarray, x: np.ndarray, phi: np.ndarray | None = None
                 ) -> np.ndarray:
        feed = {"z": z, "x": x} if phi is None else {"z": z, "x": x, "phi": phi}
        return self.head.run(None, feed)[0]


class _OpenVino:
    def __init__(self, model: TorqueNet, threads: int):
        import openvino as ov

        enc, head = export_onnx(model)
        core = ov.Core()
        cfg = {"INFERENCE_NUM_THREADS": threads, "INFERENCE_PRECISION_HINT": "f32",
               "PERFORMANCE_HINT": "LATENCY"}
        self.enc = core.compile_model(core.read_model(enc), "CPU", cfg).create_infer_request()
        self.head = core.compile_model(core.read_model(head), "CPU", cfg).create_infer_request()

    def encode(self, sdf: np.ndarray) -> np.ndarray:
        return np.array(self.enc.infer({0: sdf})[0], copy=True)

    def run_head(self, z: np.ndarray, x: np.ndarray, phi: np.ndarray | None = None
                 ) -> np.ndarray:
        feed = {0: z, 1: x} if phi is None else {0: z, 1: x, 2: phi}
        return np.array(self.head.infer(feed)[0], copy=True)


class SplitHead:
    """The head H evaluated per step with its first layer's grid term cached (numpy, float32).

    H(z, x) = F_g W_L r(... r(W_1 [z; x_n] + b_1) ...) + F_g b_L with x_n = (x - mu) / sigma and
    r = ReLU (``model.Head``). The first layer splits as W_1 [z; x_n] = W_1z z + W_1x x_n, and z
    only changes with the grid, so ``bind(z)`` computes a_1 = W_1z z + b_1 once per grid and
    ``run(x)`` only r(a_1 + W_1x x_n) and the remaining layers: with the cpu config (512
    features, 19 inputs, 3 x 512) that is 0.28 M multiply-adds per step instead of 0.55 M, as
    three BLAS matrix-vector products without a runtime's dispatch. With contact features
    (``contact_dim`` > 0) the first layer has a third block, W_1c r(W_c phi + b_c), computed per
    step from phi (it depends on q). The result equals the runtime's head up to float32
    rounding of the reassociated sum (a test checks <= 1e-5 N m).

    ``sparse`` (the default): every layer after the first, and a_1's grid term, read only the
    weights of their input's nonzero entries (``head_kernels``: after a ReLU about half of a
    hidden layer, and of z, is zero), and
    the contact layer only those of phi's entries that differ from a point far from the object
    (d_i = 1, w_i = 0, n_i = 0; a link without contact: 0):

        W_c phi + b_c = (b_c + W_c e) + W_c (phi - e),   e = 1 at the d_i entries, else 0,

    with b_c + W_c e precomputed (in float64, rounded once). The step is memory-bound, so
    this halves it (bench/bench_predictor_breakdown.py, docs/EVALUATION.md); same sums in
    another order (within 1e-5 N m of ``sparse=False``, the dense products by blocks).
    """

    def __init__(self, model: TorqueNet, sparse: bool = True):
        # Dropout (a training-time regulariser) is the identity at inference: skipped
        mods = [m for m in model.head.mlp if not isinstance(m, torch.nn.Dropout)]
        lins = [m for m in mods if isinstance(m, torch.nn.Linear)]
        acts = [m for m in mods if not isinstance(m, torch.nn.Linear)]
        if not all(isinstance(a, torch.nn.ReLU) for a in acts) or len(acts) != len(lins) - 1:
            raise ValueError("SplitHead needs Linear-ReLU-...-Linear heads")

        def f32(t):
            return np.ascontiguousarray(t.detach().numpy(), np.float32)

        w1 = f32(lins[0].weight)
        n_c = model.cfg.contact_dim
        self.n_z = w1.shape[1] - N_X - n_c
        self.w1z = w1[:, :self.n_z].copy()
        self.w1x = w1[:, self.n_z:self.n_z + N_X].copy()
        self.b1 = f32(lins[0].bias)
        self.contact = None
        if n_c:
            wc, bc = f32(model.head.contact[0].weight), f32(model.head.contact[0].bias)
            # W_c phi by blocks of phi (contact_features): the distances d_i (every point),
            # [w_i, w_i n_i] (zero unless w_i > 0: gathered per step for the near points only)
            # and the per-link block
            pp = wc[:, :N_PER_POINT_ALL].reshape(len(bc), -1, 5)
            self.contact = (np.ascontiguousarray(pp[:, :, 0]),
                            np.ascontiguousarray(pp[:, :, 1:].transpose(1, 2, 0)),
                            np.ascontiguousarray(wc[:, N_PER_POINT_ALL:]), bc,
                            w1[:, self.n_z + N_X:].copy())
        self.rest = [(f32(m.weight), f32(m.bias)) for m in lins[1:]]
        self.mean, self.std = f32(model.head.x_mean), f32(model.head.x_std)
        self.force_head = bool(model.cfg.force_head)
        self._a1: np.ndarray | None = None
        self.sparse = bool(sparse)
        #: the sparse path's transposed weights (``sparse``; None in the dense one)
        self.rest_t = self.contact_t = self.w1c_t = None
        if self.sparse:
            from tmd_torque.network import head_kernels

            self._kernels = head_kernels
            # the transposed weights (row k: the weights of input k) of the layers after the
            # first and, with contact features, of W_c and W_1c; the dense blocks are dropped
            self.rest_t = [(np.ascontiguousarray(w.T), b) for w, b in self.rest]
            self.rest = None
            self.w1z_t = np.ascontiguousarray(self.w1z.T)   # z = ReLU(...): sparse too
            self.w1z = None
            if n_c:
                wc64 = wc.astype(np.float64)
                self.contact_t = np.ascontiguousarray(wc.T)               # (N_CONTACT, 256)
                self.contact_e = np.zeros(N_CONTACT, np.float32)
                self.contact_e[0:N_PER_POINT_ALL:5] = 1.0                 # the d_i entries
                self.contact_b = (bc.astype(np.float64) + wc64 @ self.contact_e
                                  ).astype(np.float32)
                self.w1c_t = np.ascontiguousarray(w1[:, self.n_z + N_X:].T)  # (256, n_1)
                self.contact = None
            head_kernels.warm_up()

    def bind(self, z: np.ndarray) -> None:
        """Cache a_1 = W_1z z + b_1 for a new grid's features z (1, n_z) or (n_z,)."""
        z = np.asarray(z, np.float32).reshape(-1)
        if z.shape != (self.n_z,):
            raise ValueError(f"features must have {self.n_z} values, got {z.shape}")
        self._a1 = (self._kernels.affine_sparse(self.w1z_t, self.b1, z) if self.sparse
                    else self.w1z @ z + self.b1)

    def run(self, x_raw: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
        """tau (12,) N m for one raw input row x (19,) = [pose features, q, F_g] (and, with
        contact features, phi (N_CONTACT,))."""
        if self._a1 is None:
            raise RuntimeError("SplitHead.run before bind")
        x = np.asarray(x_raw, np.float32).reshape(-1)
        a = self._a1 + self.w1x @ ((x - self.mean) / self.std)
        if self.sparse:
            return self._run_sparse(x, a, phi)
        if self.contact is not None:
            if phi is None:
                raise ValueError("this head needs the contact features phi")
            wd, wnear, wlink, bc, w1c = self.contact
            phi = np.asarray(phi, np.float32).reshape(-1)
            pp = phi[:N_PER_POINT_ALL].reshape(-1, 5)
            c = wd @ pp[:, 0] + wlink @ phi[N_PER_POINT_ALL:] + bc
            near = np.flatnonzero(pp[:, 1] > 0.0)
            if near.size:
                c += wnear[near].reshape(-1, len(bc)).T @ pp[near, 1:].reshape(-1)
            a = a + w1c @ np.maximum(c, 0.0)
        h = np.maximum(a, 0.0)
        for w, b in self.rest[:-1]:
            h = np.maximum(w @ h + b, 0.0)
        w, b = self.rest[-1]
        out = w @ h + b
        if not self.force_head:
            return x[-1] * out
        jac = phi[JAC_START:].reshape(N_LINKS * 3, 12)
        return x[-1] * (out[:12] + out[12:] @ jac)

    def _run_sparse(self, x: np.ndarray, a: np.ndarray, phi: np.ndarray | None) -> np.ndarray:
        """``run`` with the sparse products (class docstring); a = a_1 + W_1x x_n."""
        k = self._kernels
        if self.w1c_t is not None:
            if phi is None:
                raise ValueError("this head needs the contact features phi")
            phi = np.asarray(phi, np.float32).reshape(-1)
            c = k.affine_sparse(self.contact_t, self.contact_b, phi - self.contact_e)
            k.accumulate_rows(self.w1c_t, np.maximum(c, np.float32(0.0)), a)
        h = np.maximum(a, np.float32(0.0))
        for wt, b in self.rest_t[:-1]:
            h = np.maximum(k.affine_sparse(wt, b, h), np.float32(0.0))
        wt, b = self.rest_t[-1]
        out = k.affine_sparse(wt, b, h)
        if not self.force_head:
            return x[-1] * out
        jac = phi[JAC_START:].reshape(N_LINKS * 3, 12)
        return x[-1] * (out[:12] + out[12:] @ jac)


def make_runtime(model: TorqueNet, runtime: str = DEFAULT_RUNTIME, threads: int = 1):
    """An object with ``encode(sdf (B,1,48,48,48) f32) -> z`` and ``run_head(z, x[, phi]) ->
    tau``."""
    check_runtime(runtime)
    if runtime in ("torch", "torch_traced"):
        torch.set_num_threads(threads)
        return _Torch(model, traced=runtime == "torch_traced")
    if runtime == "onnxruntime":
        return _Ort(model, threads)
    return _OpenVino(model, threads)


def grid_input(sdf_m: np.ndarray) -> np.ndarray:
    """(1, 1, 48, 48, 48) float32 network input of an SDF grid in metres (clipped, / trunc)."""
    g = np.asarray(sdf_m, dtype=np.float32)
    if g.shape != GRID_SHAPE:
        raise ValueError(f"SDF grid must have shape {GRID_SHAPE}, got {g.shape}")
    if not np.all(np.isfinite(g)):
        raise ValueError("SDF grid contains NaN/inf")
    return (np.clip(g, -TRUNCATION_M, TRUNCATION_M) / TRUNCATION_M)[None, None]


#: accepted range of the calibrated output scale (``network calibrate``)
OUTPUT_SCALE_RANGE = (0.5, 3.0)


def output_scale(card: dict) -> float:
    """The card's calibrated output scale s (tau = s F_g H; 1.0 without a calibration).

    Calibration (``tmd-torque network calibrate``): the network regresses the MINIMAL torques,
    so about half of its predictions fall below what a grasp needs and the grasp slips. Two
    ways, both on the VALIDATION split only (the test split is never used): ``--from-eval``
    (the shipped card, ``make calibrate``) picks s among simulated scales by outcome
    (``network.cli.choose_scale``: the largest tight-hold share, held at F_g with F'_g <= F_g
    + max(1 N, 0.25 F_g), among the scales holding within a margin of the optimizer);
    ``--data`` sets s to the q-quantile (default 0.75) of ||tau_label|| / ||tau_pred|| over
    the split's labels that held in the simulator."""
    from tmd_torque.network.weights import WeightsError

    cal = card.get("calibration")
    if cal is None:
        return 1.0
    try:
        s = float(cal["output_scale"])
    except (KeyError, TypeError, ValueError) as exc:
        raise WeightsError(f"weights card: bad calibration {cal!r}") from exc
    if not OUTPUT_SCALE_RANGE[0] <= s <= OUTPUT_SCALE_RANGE[1]:
        raise WeightsError(f"weights card: output_scale {s} outside {OUTPUT_SCALE_RANGE}")
    return s


def dummy_grid_m() -> np.ndarray:
    """(48, 48, 48) float32 SDF (m) of a 40 mm sphere in the trained grid, near the palm: a grid
    of the real shape with a surface the contact points reach (the warm-up's and the latency
    benches' input)."""
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    c = DEFAULT_GRID.voxel_centres_m()
    d = np.linalg.norm(c - np.array([0.01, 0.0, 0.14]), axis=-1) - 0.04
    return np.clip(d, -DEFAULT_GRID.truncation_m, DEFAULT_GRID.truncation_m).astype(np.float32)


@dataclass
class NetworkOutput:
    tau_nm: np.ndarray
    compute_s: float
    encoder_ran: bool


class NetworkPredictor:
    """Eq. (7) with a cached encoder: ``predict(sdf, pose features, q, F_g)``.

    ``grid_key`` identifies the grid (e.g. the SdfGrid message stamp); without one the grid's
    bytes are hashed. The encoder runs only when the key changes. Weights with contact features
    (``model.NetConfig.contact_dim``) also get phi(o, q) (``contact_features``) per call, from
    the cached grid of the key and the call's q."""

    def __init__(self, weights=None, runtime: str = DEFAULT_RUNTIME, threads: int = 1,
                 split_head: bool = True, warm_up: int = WARM_UP_ROUNDS):
        """``warm_up``: rounds of ``warm_up`` run here (0: none; the first real grid then pays
        the runtime's first inference)."""
        from tmd_torque.network.weights import load_weights

        check_runtime(runtime)
        self.model, self.card = load_weights(weights)
        self.runtime_name = runtime
        self.rt = make_runtime(self.model, runtime, threads)
        #: the per-step head: ``SplitHead`` (first-layer grid term cached; the default) or,
        #: with split_head=False, the runtime's head graph
        self.split_head = SplitHead(self.model) if split_head else None
        self.sha256 = self.card["sha256"]
        self.output_scale = output_scale(self.card)
        self._key = None
        self._z: np.ndarray | None = None
        self.featurizer = None
        if self.model.uses_contacts:
            from tmd_torque.network.contact_features import ContactFeaturizer

            self.featurizer = ContactFeaturizer()
        #: encoder runs (calls of the runtime's encoder), of them in the warm-up
        self.encoder_runs = 0
        self.warm_up_runs = 0
        if warm_up:
            self.warm_up(warm_up)

    def warm_up(self, rounds: int = WARM_UP_ROUNDS) -> None:
        """Run the node's two paths ``rounds`` times on ``dummy_grid_m`` (a grid of the real
        shape): a new grid (encoder, the contact field's bind, one step) and a step on the
        cached grid, so that the first inferences of the runtime (OpenVINO's and onnxruntime's
        lazy buffer allocation and kernel selection, torch's first dispatch), the first calls of
        the compiled contact kernels with the real argument types and the BLAS calls of
        ``SplitHead`` happen here, not in the first control steps. Then the cache is emptied:
        the first real grid runs the encoder, and no warm-up state is ever used for a real
        prediction."""
        g = dummy_grid_m()
        pf = np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.12])
        for i in range(int(rounds)):
            q = np.full(12, 0.4) + 0.01 * (i % 5)
            self.predict(g, pf, q, 5.0, grid_key=("warm-up", i))
            self.predict(g, pf, q + 0.005, 5.0, grid_key=("warm-up", i))
        self.warm_up_runs += int(rounds)
        self.forget_grid()

    def forget_grid(self) -> None:
        """Drop the cached grid (its features z, the head's a_1, the featurizer's copy): the
        next ``predict`` runs the encoder whatever its key."""
        self._key, self._z = None, None
        if self.split_head is not None:
            self.split_head._a1 = None
        if self.featurizer is not None:
            self.featurizer._grid = None

    def encode(self, sdf_m: np.ndarray, grid_key=None) -> bool:
        """Run the encoder if the grid changed; True if it ran."""
        if grid_key is None:
            import hashlib

            grid_key = hashlib.sha1(np.ascontiguousarray(sdf_m, np.float32).tobytes()
                                    ).hexdigest()
        if self._z is not None and grid_key == self._key:
            return False
        g = grid_input(sdf_m)
        z = self.rt.encode(g)
        self.encoder_runs += 1
        self._z, self._key = np.ascontiguousarray(z, np.float32), grid_key
        if self.featurizer is not None:
            self.featurizer.bind(g[0, 0])
        if self.split_head is not None:
            self.split_head.bind(self._z)
        return True

    def predict(self, sdf_m: np.ndarray, pose_feat, q_rad, f_g_n: float, grid_key=None
                ) -> NetworkOutput:
        t0 = time.perf_counter()
        ran = self.encode(sdf_m, grid_key)
        x = make_x(pose_feat, q_rad, [f_g_n])
        if not np.all(np.isfinite(x)):
            raise ValueError("network input (pose, q, F_g) contains NaN/inf")
        phi = (None if self.featurizer is None
               else self.featurizer.features(x[0, 6:18].astype(np.float64)))
        if self.split_head is not None:
            head = self.split_head.run(x[0], phi)
        else:
            head = self.rt.run_head(self._z, x, None if phi is None else phi[None])[0]
        tau = self.output_scale * head.astype(float)
        if not np.all(np.isfinite(tau)):
            raise ValueError("network output contains NaN/inf")
        return NetworkOutput(tau, time.perf_counter() - t0, ran)
