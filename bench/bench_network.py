"""Latency of the torque network (Sec. IV, goal: < 2 ms batch-1 forward on this CPU).

For the shipped weights (their config, e.g. ``cpu-contact``) and for the ``paper`` config
(same inputs; its latency does not depend on the weight values, so a seeded random
initialisation is timed when no trained paper weights are given): batch-1 p50/p99 of the full
forward pass (encoder + head) and of the head alone (the per-step cost with the cached
encoder; with contact features it includes computing phi(o, q), which depends on q), for eager
torch (the baseline of the ratio), traced torch, onnxruntime and OpenVINO, all float32 and one
intra-op thread; the max |tau| difference of each runtime to eager torch on the same inputs
(must be <= 1e-3 N m).

    OMP_NUM_THREADS=1 python bench/bench_network.py [--weights BASE] [--paper-weights BASE]
        [-n 300] [--repeats 3] [--threads 1] [--train-steps 5] [--train-threads 2]

Also the cost of one training step (Adam, batch 64) of each config: what bounds the number of
steps a training budget on this CPU allows.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from tmd_torque.network.evaluate import latency_table
from tmd_torque.network.model import CONFIGS, N_CONTACT, TorqueNet, flops_encoder, n_parameters
from tmd_torque.network.weights import save_weights


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default=None, help="weights base path (default: shipped)")
    ap.add_argument("--paper-weights", default=None,
                    help="trained paper-config weights (default: a seeded random init)")
    ap.add_argument("-n", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--train-steps", type=int, default=5)
    ap.add_argument("--train-threads", type=int, default=2)
    args = ap.parse_args(argv)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        paper = args.paper_weights
        if paper is None:
            torch.manual_seed(0)
            m = TorqueNet(CONFIGS["paper"])
            m.set_normalisation(np.zeros(19), np.ones(19))
            paper = str(Path(tmp) / "paper")
            save_weights(m, paper, {"note": "random init, for timing only"})
        for name, w in (("shipped", args.weights), ("paper", paper)):
            doc = latency_table(w, n=args.n, repeats=args.repeats, threads=args.threads)
            if name == "shipped":
                name = f"{doc['net']} (shipped)"
            cfg = CONFIGS[doc["net"]]
            doc["parameters"] = n_parameters(TorqueNet(cfg))
            doc["encoder_gflop"] = flops_encoder(cfg) / 1e9
            out[name] = doc
    print(f"{'net':14s} {'runtime':13s} {'full p50':>9s} {'full p99':>9s} {'head p50':>9s} "
          f"{'head p99':>9s} {'x eager':>8s} {'max|dtau|':>10s}")
    for name, doc in out.items():
        for rt, r in doc["runtimes"].items():
            print(f"{name:14s} {rt:13s} {r['full_p50_ms']:8.3f}ms {r['full_p99_ms']:8.3f}ms "
                  f"{r['head_p50_ms']:8.3f}ms {r['head_p99_ms']:8.3f}ms "
                  f"{r['speedup_p50_vs_torch_eager']:7.2f}x {r['max_abs_diff_vs_torch_nm']:10.2e}")
        sh = doc["split_head"]
        extra = (f", of which contact features p50 {sh['contact_features_p50_ms']:.3f} ms / p99 "
                 f"{sh['contact_features_p99_ms']:.3f} ms" if "contact_features_p50_ms" in sh
                 else "")
        print(f"{name:14s} per-step head (SplitHead, the predictor's default): p50 "
              f"{sh['head_p50_ms']:.3f} ms / p99 {sh['head_p99_ms']:.3f} ms{extra}")
    # the node's path (runtime.NetworkPredictor, as torque_predictor builds it): a step that
    # meets a new grid (encoder + the grid's contact field + the per-step part) and a step on
    # the cached grid (contact features of q + SplitHead), OpenVINO (the node's default)
    from tmd_torque.network.evaluate import _sphere_sdf
    from tmd_torque.network.runtime import NetworkPredictor

    net = NetworkPredictor(args.weights, runtime="openvino", threads=args.threads)
    sdf, pf, q = _sphere_sdf(), np.array([0.0, 0.0, -1.0, 0.0, 0.0, 0.12]), np.full(12, 0.4)
    for i in range(20):
        net.predict(sdf, pf, q, 5.0, grid_key=("warm", i))
    new, same = [], []
    for rep in range(args.repeats):
        tn, ts = [], []
        for i in range(args.n):
            t0 = time.perf_counter()
            net.predict(sdf, pf, q, 5.0, grid_key=(rep, i))
            t1 = time.perf_counter()
            net.predict(sdf, pf, q, 5.0, grid_key=(rep, i))
            tn.append(t1 - t0)
            ts.append(time.perf_counter() - t1)
        new.append(np.percentile(tn, [50, 99]) * 1e3)
        same.append(np.percentile(ts, [50, 99]) * 1e3)
    new, same = np.median(new, axis=0), np.median(same, axis=0)
    key = next(iter(out))
    out[key]["predictor_openvino_new_grid_ms"] = {"p50": float(new[0]), "p99": float(new[1])}
    out[key]["predictor_openvino_cached_grid_ms"] = {"p50": float(same[0]), "p99": float(same[1])}
    print(f"{key}: predictor (node path, openvino) step with a new grid p50 {new[0]:.3f} / p99 "
          f"{new[1]:.3f} ms; step on the cached grid p50 {same[0]:.3f} / p99 {same[1]:.3f} ms")
    # training cost per Adam step at the paper's batch 64 (what bounds the steps in the budget)
    torch.set_num_threads(args.train_threads)
    shipped_key = next(iter(out))
    for key in (shipped_key, "paper"):
        name = out[key]["net"]
        torch.manual_seed(0)
        m = TorqueNet(CONFIGS[name])
        opt = torch.optim.Adam(m.parameters(), 1e-3)
        sdf, x, y = torch.randn(64, 1, 48, 48, 48), torch.randn(64, 19), torch.randn(64, 12)
        phi = torch.rand(64, N_CONTACT) if m.uses_contacts else None
        ts = []
        for _ in range(args.train_steps + 1):
            t0 = time.perf_counter()
            loss = torch.mean((m(sdf, x, phi) - y) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            ts.append(time.perf_counter() - t0)
        out[key]["train_step_batch64_s"] = float(np.median(ts[1:]))
        print(f"{name:6s} Adam step, batch 64, {args.train_threads} threads: "
              f"median {np.median(ts[1:]):.3f} s")
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
