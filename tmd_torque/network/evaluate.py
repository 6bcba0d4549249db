"""Judging the network offline: torque accuracy on a split, latency of the runtimes.

``accuracy_table``: per-joint MAE (N m) and relative error ||tau_hat - tau|| / ||tau|| of the
network against the optimizer's labels (status 'optimal', held or not) of a split, on exact and
on observed SDFs, beside the same numbers for the paper's two baselines (Sec. V-A) on the same
labels; also per object family.

``latency_table``: batch-1 latency (p50/p99 over ``n`` calls, ``repeats`` repeats, median of the
repeats) of the full forward pass (encoder + head) and of the head alone for every runtime of
``tmd_torque.network.runtime``, with the max |tau| difference to eager torch fp32 (the baseline
of the ratio column) on the same inputs.

``node_path_table``: the predictor as the node runs it (``runtime.NetworkPredictor``, warmed
up): a step that meets a new grid (encoder + the grid's contact field + the step) and a step on
the cached grid, p50 / p99 per runtime over ``repeats`` x ``n`` steps that alternate the
runtimes step by step (the same load for each), with eager torch as the baseline of the ratio
and the max |tau| difference to it; ``first_calls``: the first steps of a freshly built
predictor (what a node's first messages cost), run in a fresh process per runtime by the
bench.
"""

from __future__ import annotations

import time

import numpy as np


def _baselines(f_g: np.ndarray) -> dict[str, np.ndarray]:
    from tmd_torque.torques.baselines import baseline_constant_nm, baseline_scaled_nm

    bc = baseline_constant_nm()
    return {"baseline_constant": np.tile(bc, (len(f_g), 1)),
            "baseline_scaled": np.stack([baseline_scaled_nm(f) for f in f_g])}


def accuracy_table(ds_dir, split: str = "test", weights=None) -> dict:
    from tmd_torque.network.train import accuracy, load_data, predict
    from tmd_torque.network.weights import load_weights

    model, card = load_weights(weights)
    data = load_data(ds_dir, (split,), held_only=False)
    if model.uses_contacts:
        from tmd_torque.network.train import attach_contact_features

        attach_contact_features(data, progress=False)
    f_g = data.x_raw[:, -1].astype(float)
    preds = {"network_exact": predict(model, data, False),
             "network_observed": predict(model, data, True)}
    from tmd_torque.network.runtime import output_scale

    scale = output_scale(card)
    if scale != 1.0:  # what the predictor serves: the calibrated output (runtime.output_scale)
        preds["network_exact_calibrated"] = scale * preds["network_exact"]
        preds["network_observed_calibrated"] = scale * preds["network_observed"]
    preds.update(_baselines(f_g))
    rows = {name: accuracy(p, data.tau_nm) for name, p in preds.items()}
    fam = {}
    for f in sorted(set(data.family.tolist())):
        m = data.family == f
        fam[f] = {name: accuracy(p[m], data.tau_nm[m])["mae_nm"] for name, p in preds.items()}
        fam[f]["n"] = int(m.sum())
    held = data.held
    summary = {
        "split": split, "n_labels": data.n, "n_objects": int(len(set(data.object_id.tolist()))),
        "n_observed_grids": int(data.has_observed.sum()), "weights_sha256": card["sha256"],
        **{name: {"mae_nm": r["mae_nm"], "rel_err_median": r["rel_err_median"],
                  "mae_per_joint_nm": [round(v, 4) for v in r["mae_per_joint_nm"]]}
           for name, r in rows.items()},
        "held_labels_only": {name: accuracy(p[held], data.tau_nm[held])["mae_nm"]
                             for name, p in preds.items()} if held.any() else None,
    }
    return {"summary": summary, "per_family_mae_nm": fam}


def latency_table(weights=None, n: int = 300, repeats: int = 3, threads: int = 1) -> dict:
    import torch

    from tmd_torque.network.model import make_x
    from tmd_torque.network.runtime import (
        RUNTIMES,
        SplitHead,
        dummy_grid_m,
        grid_input,
        make_runtime,
    )
    from tmd_torque.network.weights import load_weights

    model, card = load_weights(weights)
    sdf = grid_input(dummy_grid_m())
    q = np.zeros(12) + 0.4
    x = make_x([[0.0, 0.0, -1.0, 0.0, 0.0, 0.12]], q[None], [5.0])
    # with contact features the per-step cost includes phi(o, q) (it depends on q; the grid
    # is bound once per grid, as in NetworkPredictor): timed inside every head call below
    # and alone in ``contact_features``; a full pass (a new grid) also binds the grid
    featurizer = None
    if model.uses_contacts:
        from tmd_torque.network.contact_features import ContactFeaturizer

        featurizer = ContactFeaturizer()
        featurizer.bind(sdf[0, 0])

    def phi_of(new_grid: bool = False):
        if featurizer is None:
            return None
        if new_grid:
            featurizer.bind(sdf[0, 0])
        return featurizer.features(q)[None]

    phi0 = phi_of()
    with torch.no_grad():
        ref = model(torch.from_numpy(sdf), torch.from_numpy(x),
                    None if phi0 is None else torch.from_numpy(phi0)).numpy()
    rows = {}
    for name in RUNTIMES:
        rt = make_runtime(model, name, threads)
        z = rt.encode(sdf)
        out = rt.run_head(z, x, phi0)
        for _ in range(20):
            rt.run_head(rt.encode(sdf), x, phi_of(True))
        full, head = [], []
        for _ in range(repeats):
            tf, th = [], []
            for _ in range(n):
                t0 = time.perf_counter()
                rt.run_head(rt.encode(sdf), x, phi_of(True))
                t1 = time.perf_counter()
                rt.run_head(z, x, phi_of())
                t2 = time.perf_counter()
                tf.append(t1 - t0)
                th.append(t2 - t1)
            full.append((np.percentile(tf, 50), np.percentile(tf, 99)))
            head.append((np.percentile(th, 50), np.percentile(th, 99)))
        full, head = np.asarray(full) * 1e3, np.asarray(head) * 1e3
        rows[name] = {"full_p50_ms": float(np.median(full[:, 0])),
                      "full_p99_ms": float(np.median(full[:, 1])),
                      "full_p99_repeats_ms": [round(float(v), 3) for v in full[:, 1]],
                      "head_p50_ms": float(np.median(head[:, 0])),
                      "head_p99_ms": float(np.median(head[:, 1])),
                      "max_abs_diff_vs_torch_nm": float(np.max(np.abs(out - ref)))}
    # the predictor's default per-step head (runtime.SplitHead: first-layer grid term cached)
    sh = SplitHead(model)
    z = make_runtime(model, "torch", threads).encode(sdf)
    sh.bind(z)

    def step():
        phi = phi_of()
        return sh.run(x[0], None if phi is None else phi[0])

    out = step()
    for _ in range(20):
        step()
    head, feat = [], []
    for _ in range(repeats):
        th, tc = [], []
        for _ in range(n):
            t0 = time.perf_counter()
            step()
            t1 = time.perf_counter()
            phi_of()
            tc.append(time.perf_counter() - t1)
            th.append(t1 - t0)
        head.append((np.percentile(th, 50), np.percentile(th, 99)))
        feat.append((np.percentile(tc, 50), np.percentile(tc, 99)))
    head, feat = np.asarray(head) * 1e3, np.asarray(feat) * 1e3
    split = {"head_p50_ms": float(np.median(head[:, 0])),
             "head_p99_ms": float(np.median(head[:, 1])),
             "head_p99_repeats_ms": [round(float(v), 4) for v in head[:, 1]],
             "max_abs_diff_vs_torch_nm": float(np.max(np.abs(out - ref[0]))),
             "head_p50_speedup_vs_torch_eager_head": rows["torch"]["head_p50_ms"] / float(
                 np.median(head[:, 0]))}
    if featurizer is not None:
        split["contact_features_p50_ms"] = float(np.median(feat[:, 0]))
        split["contact_features_p99_ms"] = float(np.median(feat[:, 1]))
    base = rows["torch"]["full_p50_ms"]
    for r in rows.values():
        r["speedup_p50_vs_torch_eager"] = base / r["full_p50_ms"]
    return {"weights_sha256": card["sha256"], "net": card["config"]["name"], "threads": threads,
            "n": n, "repeats": repeats, "runtimes": rows, "split_head": split}


#: the node-path benches' inputs: pose features [g_hand, p_O_hand], joint angles (rad), F_g (N)
_POSE_FEATURES = (0.0, 0.0, -1.0, 0.0, 0.0, 0.12)
_F_G_N = 5.0


def node_path_table(weights=None, runtimes=("torch", "torch_traced", "onnxruntime", "openvino"),
                    n: int = 200, repeats: int = 3, threads: int = 1) -> dict:
    """Module docstring. ``runtimes[0]`` is the baseline of the ratios."""
    from tmd_torque.network.runtime import NetworkPredictor, dummy_grid_m

    sdf, pf = dummy_grid_m(), np.array(_POSE_FEATURES)
    preds = {rt: NetworkPredictor(weights, runtime=rt, threads=threads) for rt in runtimes}
    qs = [np.full(12, 0.4) + 0.02 * k for k in range(5)]
    ref = [preds[runtimes[0]].predict(sdf, pf, q, _F_G_N, grid_key=("ref", k)).tau_nm
           for k, q in enumerate(qs)]
    samples = {rt: {"new": [], "cached": []} for rt in runtimes}
    for rep in range(repeats):
        for i in range(n):
            q = qs[i % len(qs)]
            for rt, net in preds.items():  # alternating step by step: the same load for each
                samples[rt]["new"].append(
                    net.predict(sdf, pf, q, _F_G_N, grid_key=(rep, i)).compute_s)
                samples[rt]["cached"].append(
                    net.predict(sdf, pf, q + 0.003, _F_G_N, grid_key=(rep, i)).compute_s)
    rows = {}
    for rt, net in preds.items():
        diff = max(float(np.max(np.abs(
            net.predict(sdf, pf, q, _F_G_N, grid_key=("cmp", k)).tau_nm - ref[k])))
            for k, q in enumerate(qs))
        row = {"max_abs_diff_vs_baseline_nm": diff}
        for kind in ("new", "cached"):
            p50, p99 = np.percentile(samples[rt][kind], [50, 99]) * 1e3
            row[f"{kind}_grid_p50_ms"], row[f"{kind}_grid_p99_ms"] = float(p50), float(p99)
        rows[rt] = row
    base = rows[runtimes[0]]
    for row in rows.values():
        for kind in ("new", "cached"):
            row[f"{kind}_grid_p99_ratio_vs_baseline"] = (row[f"{kind}_grid_p99_ms"]
                                                         / base[f"{kind}_grid_p99_ms"])
            row[f"{kind}_grid_p50_ratio_vs_baseline"] = (row[f"{kind}_grid_p50_ms"]
                                                         / base[f"{kind}_grid_p50_ms"])
    return {"baseline": runtimes[0], "n": n, "repeats": repeats, "threads": threads,
            "runtimes": rows}


def first_calls(weights=None, runtime: str | None = None, warm_up: bool = True,
                steps: int = 5, threads: int = 1) -> dict:
    """The first ``steps`` new-grid steps and steps on the cached grid (ms) of a predictor built
    now (``warm_up``: as it is built by default; False: without the warm-up), and the build
    time (s)."""
    from tmd_torque.network.runtime import WARM_UP_ROUNDS, NetworkPredictor, dummy_grid_m
    from tmd_torque.network.serving import DEFAULT_RUNTIME

    runtime = runtime or DEFAULT_RUNTIME
    t0 = time.perf_counter()
    net = NetworkPredictor(weights, runtime=runtime, threads=threads,
                           warm_up=WARM_UP_ROUNDS if warm_up else 0)
    build_s = time.perf_counter() - t0
    sdf, pf = dummy_grid_m(), np.array(_POSE_FEATURES)
    new, cached = [], []
    for i in range(steps):
        q = np.full(12, 0.41) + 0.01 * i
        new.append(net.predict(sdf, pf, q, _F_G_N, grid_key=("first", i)).compute_s * 1e3)
        cached.append(net.predict(sdf, pf, q + 0.003, _F_G_N,
                                  grid_key=("first", i)).compute_s * 1e3)
    return {"runtime": runtime, "warm_up": bool(warm_up), "build_s": build_s,
            "new_grid_ms": new, "cached_grid_ms": cached}
