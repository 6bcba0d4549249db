"""Validation of the torques in the simulation (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7).

Runs ``tmd_torque.sim.evaluate`` on the fixed grasp set of the benchmarks
(``bench/data/grasp_set_v1.json``, regenerated deterministically if missing) for the optimizer
and the paper's two baselines: per grasp F_g ~ U(0.1 N, min(20 N, F_g^max)), F'_g - F_g and the
object movement at F_g; prints the summary (quantiles per method; the baseline-constant is the
baseline measured in the same run) and writes results.json (resumable) and the two PNG plots
into ``--out``. The simulation uses ``SimSettings()`` (MuJoCo's noslip friction, 10 iterations,
see ``tmd_torque.sim.settings``); ``--noslip-iterations N`` overrides it (0: MuJoCo's soft,
creeping friction). A results file of another configuration needs another ``--out``.

    OMP_NUM_THREADS=1 python bench/bench_eval.py [--n-grasps 100] [--out out/eval]
        [--max-wall-s 540] [--noslip-iterations 10]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from tmd_torque.sim import evaluate as ev
from tmd_torque.sim.settings import SimSettings

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-grasps", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("out/eval"))
    ap.add_argument("--max-wall-s", type=float, default=None,
                    help="stop after this many seconds; run again to resume")
    ap.add_argument("--noslip-iterations", type=int, default=SimSettings().noslip_iterations)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    grasps = ev.grasp_set(DATA)
    t0 = time.perf_counter()
    cfg = ev.EvalConfig(settings=SimSettings(noslip_iterations=args.noslip_iterations))
    doc = ev.evaluate(grasps, args.out, n_grasps=args.n_grasps, config=cfg,
                      max_wall_s=args.max_wall_s)
    wall = time.perf_counter() - t0
    summ = ev.summary(doc)
    summ["plots"] = [str(p) for p in ev.plots(doc, args.out)] if summ["n_grasps"] else []
    recs = [r for r in doc["grasps"].values() if not r.get("skipped")]
    summ["wall_s_this_run"] = wall
    summ["wall_s_per_grasp_recorded"] = (sum(r["wall_time_s"] for r in recs) / len(recs)
                                         if recs else None)
    print(json.dumps(summ, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
