"""Projected wall time of a dataset of N labelled grasps on a Ray cluster of C cores.

From a dataset's own records (the manifest's per-object CPU times ``times.total_s`` and label
counts): the mean labelled grasps per object g and the per-object task times t_i. Then

    objects   n = ceil(N / g)
    CPU time  W = sum of n task times drawn (with replacement, seed 0) from the t_i, scaled by
              ``--scale`` (the current code's CPU-s per labelled grasp over the manifest's)
    wall      T(C) = the makespan of greedy list scheduling of the n tasks, in the generator's
              order, on C one-core slots (each task starts when a slot frees), plus the driver's
              share: n x ``--driver-ms`` per result if that exceeds it (one driver writes every
              shard), plus ``--startup-s``;

with the ideal W / C and the longest task (the tail no cluster removes) printed beside it.

    scripts/tmd python bench/project_cluster.py [--manifest data/ds_v3/manifest.json]
        [--grasps 280000] [--cores 64 256 1024] [--scale 0.61]
"""

from __future__ import annotations

import argparse
import heapq
import json
import math

import numpy as np


def makespan(times: np.ndarray, cores: int) -> float:
    """Greedy list scheduling of ``times`` in order on ``cores`` slots: the last finish time."""
    slots = [0.0] * min(cores, len(times))
    heapq.heapify(slots)
    for t in times:
        heapq.heappush(slots, heapq.heappop(slots) + float(t))
    return max(slots)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", default="data/ds_v3/manifest.json")
    ap.add_argument("--grasps", type=int, default=280_000, help="labelled grasps wanted")
    ap.add_argument("--cores", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--labels-per-grasp", type=int, default=4)
    ap.add_argument("--scale", type=float, default=1.0,
                    help="factor on the recorded task times (current code vs the manifest's)")
    ap.add_argument("--driver-ms", type=float, default=5.0,
                    help="driver time per result (shard write, bookkeeping), ms")
    ap.add_argument("--startup-s", type=float, default=30.0,
                    help="Ray connect + package upload + first tasks, s")
    args = ap.parse_args()
    doc = json.load(open(args.manifest, encoding="utf-8"))
    recs = [r for r in doc["objects"].values() if r["status"] == "done"]
    t_obj = args.scale * np.array([r["times"]["total_s"] for r in recs])
    g_obj = np.array([r["n_labels"] for r in recs]) / args.labels_per_grasp
    g = float(g_obj.mean())
    cpu_per_grasp = float(t_obj.sum() / g_obj.sum())
    n = math.ceil(args.grasps / g)
    rng = np.random.default_rng(0)
    draw = rng.choice(t_obj, size=n, replace=True)
    work = float(draw.sum())
    print(f"{args.manifest}: {len(recs)} objects, {g:.2f} labelled grasps per object, "
          f"{cpu_per_grasp:.3f} CPU-s per labelled grasp (scale {args.scale}); task time "
          f"q50 {np.median(t_obj):.1f} s, q99 {np.percentile(t_obj, 99):.1f} s, max "
          f"{t_obj.max():.1f} s")
    print(f"{args.grasps} labelled grasps = {n} objects = {work:.0f} CPU-s "
          f"({work / 3600:.1f} CPU-h)")
    for c in args.cores:
        span = makespan(draw, c)
        driver = n * args.driver_ms / 1e3
        total = max(span, driver) + args.startup_s
        print(f"  {c:5d} cores: W/C {work / c / 60:6.1f} min, makespan {span / 60:6.1f} min, "
              f"driver {driver / 60:5.1f} min, + start-up {args.startup_s:.0f} s -> "
              f"{total / 60:6.1f} min")


if __name__ == "__main__":
    main()
