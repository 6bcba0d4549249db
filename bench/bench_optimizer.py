"""Benchmark of the Sec. III torque optimizer on real sampled grasps: default vs paper setting.

Grasps: the fixed grasp set of ``tmd_torque.data.grasp_sets.grasp_set`` (14 procedural objects of
``procedural_family(default_rng(2024))`` + 4 YCB objects, grasp sampler with 64 candidates per
object, 5-40 contacts; cached in ``bench/data/grasp_set_v1.json``, regenerated deterministically
if missing). Per object the grasps whose rigid F_g^max (``convex.convex_fg_max``, per-contact
friction of ``problem_from_grasp``) is at least 0.5 N, up to ``--per-object`` (4) of them evenly
spaced in file order. Per grasp j a gravity magnitude F_g ~ U(0.1 N, min(20 N, 0.9 F_rigid^max))
from ``default_rng([7, j])`` along -z of the object frame. On one core
(run with OMP_NUM_THREADS=1), per grasp:

  * the default ``solver.solve`` (wall time),
  * the reference: CMA-ES at the paper's population 120 (``PAPER_OPTIONS``) for ``--ref-iters``
    iterations (the paper's 2000 at ~20 ms per iteration do not fit a shared 2-core machine),
  * "best known" = the better of default and reference,
  * the rigid lower bound (``convex``): every elastic objective is >= it; equal = certified.

Prints median / worst wall time, the speed-up against the paper's 300 s per grasp, the
distribution of objective(default) / objective(reference), / best known, / rigid bound, and
writes the per-grasp rows as JSON (``--out``, atomic).

    OMP_NUM_THREADS=1 python bench/bench_optimizer.py [--per-object 4] [--ref-iters 200]
"""

from __future__ import annotations

import argparse
import collections
import json
import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from tmd_torque.data.grasp_sets import grasp_set
from tmd_torque.grasps.problem import problem_from_grasp
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.optimizer import convex, solver
from tmd_torque.optimizer.model import gravity_wrench

PAPER_SECONDS_PER_GRASP = 300.0
DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"
MIN_RIGID_FG_N = 0.5


def _ratio(a: float, b: float, eps: float = 1e-12) -> float:
    """a / b with both objectives offset by eps (N^2 m^2): zero-torque grasps give 1."""
    return (a + eps) / (b + eps)


def benchmark_problems(per_object: int, seed: int = 7):
    """[(object spec, grasp index in the set, problem, wrench, F_g, F_rigid^max)], fixed."""
    grasps = grasp_set(DATA)
    kin = HandKinematics()
    by_obj = collections.defaultdict(list)
    for i, g in enumerate(grasps):
        by_obj[g.object_spec].append(i)
    out = []
    for spec, idx in by_obj.items():
        obj = load_object(spec)
        ok = []
        for i in idx:
            pb, g_dir = problem_from_grasp(grasps[i], obj, kin)
            f_max = convex.convex_fg_max(pb, g_dir)
            if f_max >= MIN_RIGID_FG_N:
                ok.append((i, pb, g_dir, f_max))
        if not ok:
            continue
        pick = np.unique(np.linspace(0, len(ok) - 1, min(per_object, len(ok))).round()
                         .astype(int))
        for k in pick:
            i, pb, g_dir, f_max = ok[k]
            rng = np.random.default_rng([seed, len(out)])
            f_g = float(rng.uniform(0.1, min(20.0, 0.9 * f_max)))
            out.append((spec, i, pb, gravity_wrench(f_g, g_dir), f_g, f_max))
    return out


def _write_json(path: Path, doc) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        json.dump(doc, fh, indent=1)
    os.replace(tmp, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-object", type=int, default=4)
    ap.add_argument("--ref-iters", type=int, default=200,
                    help="reference CMA-ES iterations at population 120 (paper: 2000)")
    ap.add_argument("--out", type=Path, default=None, help="per-grasp rows as JSON")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    problems = benchmark_problems(args.per_object)
    rows = []
    for j, (spec, gi, pb, w, f_g, f_max) in enumerate(problems):
        fast = solver.solve(pb, w, np.random.default_rng(j))
        t0 = time.perf_counter()
        ref = solver.solve(pb, w, np.random.default_rng(j), solver.PAPER_OPTIONS,
                           max_iter=args.ref_iters)
        t_ref = time.perf_counter() - t0
        objs = [s.objective for s in (fast, ref) if s.status == "optimal"]
        best = min(objs) if objs else float("nan")
        rows.append({"object": spec, "grasp": gi, "n_contacts": pb.n_contacts, "f_g_n": f_g,
                     "rigid_fg_max_n": f_max, "default_status": fast.status,
                     "default_objective": fast.objective, "default_time_s": fast.wall_time_s,
                     "ref_status": ref.status, "ref_objective": ref.objective,
                     "ref_time_s": t_ref, "rigid_objective": fast.convex_objective,
                     "best_known": best})
        print(f"{j:3d} {spec[:28]:28s} N={pb.n_contacts:2d} F_g={f_g:5.2f} N default "
              f"{fast.status:10s} {fast.wall_time_s:6.3f}s obj/rigid "
              f"{_ratio(fast.objective, fast.convex_objective):7.4f} | ref {ref.status:10s} "
              f"{t_ref:6.2f}s obj/rigid {_ratio(ref.objective, ref.convex_objective):7.4f}",
              flush=True)
    t = np.array([r["default_time_s"] for r in rows])
    both = [r for r in rows if r["default_status"] == r["ref_status"] == "optimal"]
    feas = [r for r in rows if r["default_status"] == "optimal"]
    r_ref = np.array([_ratio(r["default_objective"], r["ref_objective"]) for r in both])
    r_best = np.array([_ratio(r["default_objective"], r["best_known"]) for r in feas])
    r_rigid = np.array([_ratio(r["default_objective"], r["rigid_objective"]) for r in feas])
    n_obj = len({r["object"] for r in rows})
    n_ref_only = sum(r["ref_status"] == "optimal" and r["default_status"] != "optimal"
                     for r in rows)
    q = [0, 10, 50, 90, 100]
    print(f"\n{len(rows)} grasps, {n_obj} objects, contacts "
          f"{min(r['n_contacts'] for r in rows)}-{max(r['n_contacts'] for r in rows)}; "
          f"default optimal on {len(feas)}, reference optimal on "
          f"{sum(r['ref_status'] == 'optimal' for r in rows)}, both on {len(both)}; "
          f"reference optimal where default infeasible: {n_ref_only}")
    print(f"default: median {np.median(t):.3f} s, worst {t.max():.3f} s per grasp (one core); "
          f"speed-up vs paper 300 s: median {PAPER_SECONDS_PER_GRASP / np.median(t):.0f}x, "
          f"worst {PAPER_SECONDS_PER_GRASP / t.max():.0f}x")
    t_ref = np.array([r["ref_time_s"] for r in rows])
    print(f"reference (pop 120, {args.ref_iters} iterations): median {np.median(t_ref):.2f} s, "
          f"worst {t_ref.max():.2f} s")
    print("objective default / reference, percentiles 0 10 50 90 100:",
          np.round(np.percentile(r_ref, q), 4),
          f"; within 1 %: {np.mean(r_ref <= 1.01) * 100:.0f} % of {len(r_ref)}")
    print("objective default / best known, percentiles 0 10 50 90 100:",
          np.round(np.percentile(r_best, q), 4),
          f"; within 1 %: {np.mean(r_best <= 1.01) * 100:.0f} % of {len(r_best)}")
    print("objective default / rigid bound, percentiles 0 10 50 90 100:",
          np.round(np.percentile(r_rigid, q), 4),
          f"; at the bound (certified optimal, <= 1 + 1e-6): "
          f"{np.mean(r_rigid <= 1 + 1e-6) * 100:.0f} %")
    if args.out is not None:
        _write_json(args.out, {"ref_iters": args.ref_iters, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
