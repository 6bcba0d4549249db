"""Judging the network offline: torque accuracy on a split, latency of the runtimes.

``accuracy_table``: per-joint MAE (N m) and relative error ||tau_hat - tau|| / ||tau|| of the
network against the optimizer's labels (status 'optimal', held or not) of a split, on exact and
on observed SDFs, beside the same numbers for the paper's two baselines (Sec. V-A) on the same
labels; also per object family.

``latency_table``: batch-1 latency (p50/p99 over ``n`` calls, ``repeats`` repeats, median of the
repeats) of the full forward pass (encoder + head) and of the head alone for every runtime of
``tmd_torque.network.runtime``, with the max |tau| difference to eager torch fp32 (the baseline
of the ratio column) on the same inputs.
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


def _sphere_sdf() -> np.ndarray:
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    c = DEFAULT_GRID.voxel_centres_m()
    d = np.linalg.norm(c - np.array([0.01, 0.0, 0.14]), axis=-1) - 0.04
    return np.clip(d, -DEFAULT_GRID.truncation_m, DEFAULT_GRID.truncation_m).astype(np.float32)


def latency_table(weights=None, n: int = 300, repeats: int = 3, threads: int = 1) -> dict:
    import torch

    from tmd_torque.network.model import make_x
    from tmd_torque.network.runtime import RUNTIMES, SplitHead, grid_input, make_runtime
    from tmd_torque.network.weights import load_weights

    model, card = load_weights(weights)
    sdf = grid_input(_sphere_sdf())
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
