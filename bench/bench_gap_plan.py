"""Where the continuous contact model puts its force: the plans of ``optimizer_gap`` on the closed
grasps of a ``sim evaluate`` run (docs/GROUND_TRUTH.md section 11).

For the first ``--n`` evaluated grasps of ``--eval-dir`` (a run with ``--methods ...
optimizer_gap``): the grasp closed again in the protocol (the run's seed + index), the gap
model's solution at the run's F_g, and per grasp: the window's contacts, the loaded ones
(f_n > 1 uN), those of them with a gap > 0.25 mm (outside today's threshold), the share of the
planned normal force on them, max |dq| (deg) and whether the run's hold at F_g broke.

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_gap_plan.py --eval-dir out/eval_gap --n 12

``--kp``: the plans of ``optimizer_gap_kp`` instead (the same window, torques commanded through
the joint impedance with the simulation's k_p, Eq. 2a of ``optimizer.model``; the run needs
that method):

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_gap_plan.py --eval-dir out/eval_kp --n 12 --kp
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tmd_torque.data.grasp_sets import load_grasp_set
from tmd_torque.objects import load_object
from tmd_torque.sim.protocol import GraspSimulation
from tmd_torque.sim.settings import SimSettings
from tmd_torque.torques.optimizer import OptimizerGapTorques, OptimizerKpTorques


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eval-dir", type=Path, default=Path("out/eval_gap"))
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--kp", action="store_true",
                    help="the plans of optimizer_gap_kp (k_p of the default SimSettings)")
    args = ap.parse_args(argv)
    doc = json.loads((args.eval_dir / "results.json").read_text())
    grasps = load_grasp_set("v1")[0]
    method = "optimizer_gap_kp" if args.kp else "optimizer_gap"
    if args.kp:
        from tmd_torque.grasps.contacts import DEFAULT_GAP_WINDOW_M

        src = OptimizerKpTorques(gap_window_m=DEFAULT_GAP_WINDOW_M)
        src.set_sim_settings(SimSettings())
    else:
        src = OptimizerGapTorques()
    recs = sorted((r for r in doc["grasps"].values()
                   if not r.get("skipped") and method in r.get("methods", {})),
                  key=lambda r: r["index"])[: args.n]
    shares, dq_max = [], []
    print("| grasp | window contacts | loaded | loaded with gap > 0.25 mm | force share there "
          "| max abs dq (deg) | broke at F_g |\n|---|---|---|---|---|---|---|")
    for r in recs:
        g = grasps[r["index"]]
        obj = load_object(g.object_spec)
        closed = GraspSimulation(g, obj, seed=doc["config"]["seed"] + r["index"],
                                 settings=SimSettings()).close()
        pb, _, _ = src.problem_closed(closed)
        sol = src.solve_closed(closed, r["f_g_n"])
        if sol.status != "optimal":
            continue
        fn = -np.sum(sol.f_contacts * pb.n_contact_hand, axis=1)
        loaded = fn > 1e-6
        far = loaded & (pb.gap_m > 2.5e-4)
        shares.append(float(fn[far].sum() / fn.sum()))
        dq_max.append(float(np.degrees(np.max(np.abs(sol.dq)))))
        print(f"| {r['index']} | {pb.n_contacts} | {int(loaded.sum())} | {int(far.sum())} | "
              f"{100 * shares[-1]:.0f} % | {dq_max[-1]:.1f} | "
              f"{r['methods'][method]['broke_at_f_g']} |")
    print(f"\nforce share on gaps > 0.25 mm: median {100 * np.median(shares):.0f} %, mean "
          f"{100 * np.mean(shares):.0f} %; max abs dq: median {np.median(dq_max):.1f} deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
