"""Benchmark of the Sec. III torque optimizer: default setting vs the paper's setting.

Grasps: a fixed synthetic set (``tmd_torque.optimizer.synthetic``: 12 ellipsoid objects, precision
grasps with one contact per finger and power grasps with 5-40 contacts incl. palm contacts),
gravity 5 N in a random direction within 60 deg of -z_hand; seeds fixed. Only grasps whose rigid
problem is feasible are kept. Per grasp, on one core (run with OMP_NUM_THREADS=1):
  * the default ``solver.solve`` (wall time),
  * the reference: CMA-ES at the paper's population 120 (``PAPER_OPTIONS``) with
    ``--ref-iters`` iterations (the paper's 2000 do not fit a shared machine; it says so),
  * the rigid lower bound (``convex``).
Prints median / worst wall time, the speed-up against the paper's 300 s per grasp, and the
distribution of objective(default) / objective(reference) and objective / rigid bound.

    OMP_NUM_THREADS=1 python bench/bench_optimizer.py [--n-grasps 50] [--ref-iters 100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tmd_torque.optimizer import convex, solver
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.synthetic import object_set, random_gravity_dir, synthetic_grasp

PAPER_SECONDS_PER_GRASP = 300.0


def _ratio(a: float, b: float, eps: float = 1e-12) -> float:
    """a / b with both objectives offset by eps (N^2 m^2): zero-torque grasps give 1."""
    return (a + eps) / (b + eps)


def grasp_set(n_grasps: int, seed: int = 2024):
    rng = np.random.default_rng(seed)
    objs = object_set()
    out = []
    i = 0
    while len(out) < n_grasps:
        obj = objs[i % len(objs)]
        kind = "precision" if i % 3 == 0 else "power"
        pb = synthetic_grasp(rng, obj, kind)
        w = gravity_wrench(5.0, random_gravity_dir(rng))
        i += 1
        if convex.solve_convex(pb, w).status == "optimal":
            out.append((obj.name, kind, pb, w))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-grasps", type=int, default=50)
    ap.add_argument("--ref-iters", type=int, default=100,
                    help="reference CMA-ES iterations at population 120 (paper: 2000)")
    args = ap.parse_args(argv)
    grasps = grasp_set(args.n_grasps)
    rows = []
    for j, (name, kind, pb, w) in enumerate(grasps):
        fast = solver.solve(pb, w, np.random.default_rng(j))
        t0 = time.perf_counter()
        ref = solver.solve(pb, w, np.random.default_rng(j), solver.PAPER_OPTIONS,
                           max_iter=args.ref_iters)
        t_ref = time.perf_counter() - t0
        rows.append((name, kind, pb.n_contacts, fast, ref, t_ref))
        print(f"{j:3d} {name:15s} {kind:9s} N={pb.n_contacts:2d} default {fast.status:10s} "
              f"{fast.wall_time_s:6.3f}s obj/rigid "
              f"{_ratio(fast.objective, fast.convex_objective):7.4f}"
              f" | ref {ref.status:10s} {t_ref:6.2f}s obj/rigid "
              f"{_ratio(ref.objective, ref.convex_objective):7.4f}", flush=True)
    t = np.array([r[3].wall_time_s for r in rows])
    ok = [r for r in rows if r[3].status == "optimal" and r[4].status == "optimal"]
    ratio_ref = np.array([_ratio(r[3].objective, r[4].objective) for r in ok])
    ratio_rigid = np.array([_ratio(r[3].objective, r[3].convex_objective) for r in ok])
    t_ref = np.array([r[5] for r in rows])
    n_obj = len({r[0] for r in rows})
    print(f"\n{len(rows)} grasps, {n_obj} objects, contacts {min(r[2] for r in rows)}-"
          f"{max(r[2] for r in rows)}; both optimal on {len(ok)}")
    print(f"default: median {np.median(t):.3f} s, worst {t.max():.3f} s per grasp; "
          f"speed-up vs paper 300 s: median {PAPER_SECONDS_PER_GRASP / np.median(t):.0f}x, "
          f"worst {PAPER_SECONDS_PER_GRASP / t.max():.0f}x")
    print(f"reference (pop 120, {args.ref_iters} iterations): median {np.median(t_ref):.2f} s")
    q = [0, 10, 50, 90, 100]
    print("objective default / reference, percentiles 0 10 50 90 100:",
          np.round(np.percentile(ratio_ref, q), 4),
          f"; within 1 %: {np.mean(ratio_ref <= 1.01) * 100:.0f} %")
    print("objective default / rigid bound, percentiles 0 10 50 90 100:",
          np.round(np.percentile(ratio_rigid, q), 4))
    for kind in ("precision", "power"):
        sel = [_ratio(r[3].objective, r[4].objective) for r in ok if r[1] == kind]
        if sel:
            print(f"  {kind}: n={len(sel)} median default/ref {np.median(sel):.4f} "
                  f"worst {np.max(sel):.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
