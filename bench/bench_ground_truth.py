"""Cost and quality of the ground-truth labels (issue 8 items 2-4): F_g^max and the minimal torques
per grasp, as the data generator computes them.

Per grasp (round-robin over the objects of ``--grasps``, default ``bench/data/grasp_set_v1.json``;
the grasps as stored, planned contacts of ``grasps.problem``):
1. ``fg_max`` (default settings: unit loads 1, 0.5, 2 N, verified bracket, 5 s cap) and the
   independent rigid bound ``rigid_fg_max``; ratio = F_g^max / rigid bound.
2. F_g ~ U(0.1 N, min(20 N, F_g^max)) (seed [seed, index]) and ``solver.solve`` at F_g:
   status, ``certified_optimal``, ``optimality_ratio`` (objective / rigid lower bound).
Printed: quantiles of the wall times (s) of F_g^max, of the solve and of both together, and of
the CPU time of both (the per-grasp label cost, against the paper's 300 s per grasp on one core
for one solve), the ratio F_g^max /
rigid bound, the fraction of grasps whose F_g^max is 0 while the rigid bound is > 0.1 N, and
the fractions solved, certified and within 1 % of the rigid bound.

    OMP_NUM_THREADS=1 python bench/bench_ground_truth.py [--n 40] [--grasps FILE]
        [--fg-max-time-s none|SECONDS]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from tmd_torque.grasps.format import load_grasps
from tmd_torque.grasps.problem import problem_from_grasp
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.optimizer.fg_max import fg_max, rigid_fg_max
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.solver import solve

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"
PAPER_S_PER_GRASP = 300.0


def round_robin(grasps) -> list[int]:
    by_obj: dict[str, list[int]] = {}
    for i, g in enumerate(grasps):
        by_obj.setdefault(g.object_spec, []).append(i)
    lists = list(by_obj.values())
    return [v[k] for k in range(max(map(len, lists), default=0)) for v in lists if k < len(v)]


def qs(values) -> dict:
    v = np.asarray(values, dtype=float)
    if not v.size:
        return {}
    return {k: round(float(np.percentile(v, p)), 3) for k, p in
            (("q10", 10), ("q50", 50), ("q90", 90), ("max", 100))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=Path, default=DATA)
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fg-max-time-s", default="default",
                    help="fg_max's wall-time cap: a number, 'none', or 'default'")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    grasps = load_grasps(args.grasps)
    kin = HandKinematics()
    objs, recs = {}, []
    cap = {} if args.fg_max_time_s == "default" else {
        "max_time_s": None if args.fg_max_time_s == "none" else float(args.fg_max_time_s)}
    for i in round_robin(grasps)[: args.n]:
        g = grasps[i]
        obj = objs.setdefault(g.object_spec, load_object(g.object_spec))
        pb, gd = problem_from_grasp(g, obj, kin)
        rng = np.random.default_rng([args.seed, i])
        t, c = time.perf_counter(), time.process_time()
        fm = fg_max(pb, gd, rng, **cap)
        t_fm, c_fm = time.perf_counter() - t, time.process_time() - c
        rigid = rigid_fg_max(pb, gd)
        rec = {"index": i, "f_g_max_n": float(min(fm.f_g_max_n, 1e9)), "rigid_n": float(rigid),
               "fg_max_s": t_fm, "fg_max_cpu_s": c_fm, "n_solves": fm.n_solves,
               "stopped_by": fm.stopped_by, "solve_s": 0.0, "solve_cpu_s": 0.0}
        if fm.f_g_max_n >= 0.1:
            f_g = float(rng.uniform(0.1, min(20.0, fm.f_g_max_n)))
            t, c = time.perf_counter(), time.process_time()
            sol = solve(pb, gravity_wrench(f_g, gd), rng)
            rec.update(solve_s=time.perf_counter() - t, solve_cpu_s=time.process_time() - c,
                       solved=sol.status == "optimal",
                       certified=bool(sol.certified_optimal),
                       ratio=float(sol.optimality_ratio) if sol.status == "optimal" else None)
        recs.append(rec)
    pos = [r for r in recs if r["rigid_n"] > 0.1 and np.isfinite(r["rigid_n"])]
    lab = [r for r in recs if "solved" in r]
    total = [r["fg_max_s"] + r["solve_s"] for r in recs]
    total_cpu = [r["fg_max_cpu_s"] + r["solve_cpu_s"] for r in recs]
    out = {
        "n_grasps": len(recs), "fg_max_time_cap": args.fg_max_time_s,
        "fg_max_s": qs([r["fg_max_s"] for r in recs]),
        "solve_s": qs([r["solve_s"] for r in lab]),
        "label_s_per_grasp": qs(total),
        "label_cpu_s_per_grasp": qs(total_cpu),
        "paper_s_over_worst_label_s": round(PAPER_S_PER_GRASP / max(total), 1) if total else None,
        "paper_s_over_worst_label_cpu_s": round(PAPER_S_PER_GRASP / max(total_cpu), 1)
        if total_cpu else None,
        "fg_max_over_rigid": qs([r["f_g_max_n"] / r["rigid_n"] for r in pos]),
        "fg_max_zero_with_rigid_gt_0.1_frac": round(float(np.mean(
            [r["f_g_max_n"] == 0.0 for r in pos])), 3) if pos else None,
        "fg_max_stopped_by": {k: sum(r["stopped_by"] == k for r in recs)
                              for k in sorted({r["stopped_by"] for r in recs})},
        "solved_frac": round(float(np.mean([r["solved"] for r in lab])), 3) if lab else None,
        "certified_frac": round(float(np.mean([r["certified"] for r in lab])), 3)
        if lab else None,
        "within_1pct_of_rigid_frac": round(float(np.mean(
            [r["ratio"] is not None and r["ratio"] <= 1.01 for r in lab])), 3) if lab else None,
    }
    print(json.dumps(out, indent=1))
    if args.json:
        args.json.write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
