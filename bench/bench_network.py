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
    OMP_NUM_THREADS=1 python bench/bench_network.py --node-path [-n 200] [--fresh 2]

The node's path (``--node-path`` alone, or after the tables): ``runtime.NetworkPredictor`` as
torque_predictor builds it, warmed up, per runtime alternating step by step (eager torch the
baseline of the ratio): a step that meets a new grid and a step on the cached grid, p50 / p99,
and the max |tau| difference; then the first steps of a predictor built in a fresh process, with
and without its warm-up (what the node's first messages cost). It chooses
``serving.DEFAULT_RUNTIME``.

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

NODE_RUNTIMES = ("torch", "torch_traced", "onnxruntime", "openvino")
FIRST = ("import json, sys; from tmd_torque.network.evaluate import first_calls; "
         "print(json.dumps(first_calls(sys.argv[1] or None, sys.argv[2], sys.argv[3] == '1', "
         "threads=int(sys.argv[4]))))")


def _node_path(args, out: dict) -> None:
    """The node's path (runtime.NetworkPredictor as torque_predictor builds it, warmed up) per
    runtime, alternating, eager torch the baseline; then the first steps of a predictor built
    in a fresh process, with and without the warm-up."""
    import subprocess
    import sys

    from tmd_torque.network.evaluate import node_path_table
    from tmd_torque.network.serving import DEFAULT_RUNTIME

    doc = node_path_table(args.weights, NODE_RUNTIMES, n=args.n, repeats=args.repeats,
                          threads=args.threads)
    print(f"node path (NetworkPredictor, warmed up; {args.repeats} x {args.n} steps per "
          f"runtime, alternating step by step), default {DEFAULT_RUNTIME}:")
    print(f"  {'runtime':12s} {'new p50':>8s} {'new p99':>8s} {'cached p50':>10s} "
          f"{'cached p99':>10s} {'new p99 / torch':>15s} {'max|dtau|':>10s}")
    for rt, r in doc["runtimes"].items():
        print(f"  {rt:12s} {r['new_grid_p50_ms']:7.3f}ms {r['new_grid_p99_ms']:7.3f}ms "
              f"{r['cached_grid_p50_ms']:9.3f}ms {r['cached_grid_p99_ms']:9.3f}ms "
              f"{r['new_grid_p99_ratio_vs_baseline']:14.2f}x "
              f"{r['max_abs_diff_vs_baseline_nm']:10.2e}")
    first = {}
    for rt in NODE_RUNTIMES[1:]:
        for warm in (False, True):
            runs = []
            for _ in range(args.fresh):
                res = subprocess.run([sys.executable, "-c", FIRST, args.weights or "", rt,
                                      "1" if warm else "0", str(args.threads)],
                                     capture_output=True, text=True, check=True)
                runs.append(json.loads(res.stdout.strip().splitlines()[-1]))
            key = f"{rt}_{'warm' if warm else 'cold'}"
            first[key] = runs
            print(f"  fresh process, {rt:11s} {'with' if warm else 'without'} warm-up: "
                  + "; ".join(f"first new grid {r['new_grid_ms'][0]:.2f} ms, then "
                              f"{np.median(r['new_grid_ms'][1:]):.2f}; first cached "
                              f"{r['cached_grid_ms'][0]:.3f} ms, then "
                              f"{np.median(r['cached_grid_ms'][1:]):.3f}; build "
                              f"{r['build_s']:.2f} s" for r in runs))
    doc["first_calls"] = first
    out["node_path"] = doc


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
    ap.add_argument("--node-path", action="store_true",
                    help="only the node's path per runtime and the first calls (the choice of "
                         "serving.DEFAULT_RUNTIME)")
    ap.add_argument("--fresh", type=int, default=2,
                    help="fresh processes per runtime and warm-up setting for the first calls")
    args = ap.parse_args(argv)
    out = {}
    if args.node_path:
        _node_path(args, out)
        print(json.dumps(out, indent=1))
        return 0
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
    _node_path(args, out)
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
