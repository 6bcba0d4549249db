"""Validation of the torques in the simulation (paper Sec. V-B Fig. 5, Sec. V-C Fig. 7).

Runs ``tmd_torque.sim.evaluate`` on a grasp set: per grasp F_g ~ U(0.1 N, min(20 N, F_g^max)),
then per torque source F'_g - F_g and the object movement at F_g; prints the summary (per
source, per family, per object) and writes results.json (resumable; sources can be added to an
existing folder later, e.g. the network once its weights exist), summary.json, summary.md and
the two PNG plots into ``--out``.

Grasp sets (``--grasp-set``):
* ``v1`` (default): the fixed benchmark set ``bench/data/grasp_set_v1.json`` (procedural
  objects of ``procedural_family(seed 2024)`` and 4 YCB objects; NOT the dataset's test split);
* ``val``: the sampled grasps of the validation-split objects of ``--dataset`` (for choosing
  the network's output scale by simulated outcome: ``--sources optimizer network_x1.00
  network_x1.15 ...``, then ``tmd-torque network calibrate --from-eval DIR``; never the test
  split);
* ``test``: only test-split objects of the dataset (``tmd_torque.data.split``): all 24
  ``YCB_TEST`` objects and ``--n-procedural`` procedural test-range objects (indices from
  2 000 000), ``evaluate.grasp_set_test_split``, cached in ``--grasp-file`` (default
  ``out/grasp_set_test.json``); ``--sample-only`` only builds it.

Engine: ``--workers N`` runs the grasps (and the sampling of the test set) as Ray tasks on a local
instance with N CPUs, ``--address`` on a cluster; neither: serial in this process. The
simulation uses ``SimSettings()`` (``--noslip-iterations`` overrides it). A results file of
another configuration needs another ``--out``.

    OMP_NUM_THREADS=1 python bench/bench_eval.py [--grasp-set test] [--n-grasps 100]
        [--sources optimizer baseline_constant baseline_scaled network network_observed]
        [--workers 2 | --address auto] [--out out/eval] [--max-wall-s T]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

from tmd_torque.atomic import atomic_write_text
from tmd_torque.sim import evaluate as ev
from tmd_torque.sim.settings import SimSettings
from tmd_torque.torques import results_key

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"


def load_set(args) -> list:
    if args.grasp_set == "v1":
        return ev.grasp_set(DATA)
    if args.grasp_set == "val":
        from tmd_torque.data.generate import dataset_grasps

        grasps = [g for d in args.dataset for g in dataset_grasps(d, ("val",))]
        if not grasps:
            raise SystemExit(f"no validation-split grasps in {args.dataset}")
        return grasps
    return ev.grasp_set_test_split(args.grasp_file, n_procedural=args.n_procedural,
                                   n_candidates=args.n_candidates, workers=args.workers,
                                   address=args.address, progress=not args.no_progress)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasp-set", choices=("v1", "test", "val"), default="v1")
    ap.add_argument("--dataset", nargs="+", type=Path, default=[Path("data/ds_v3")],
                    help="--grasp-set val: the dataset(s) whose validation-split grasps to use")
    ap.add_argument("--grasp-file", type=Path, default=Path("out/grasp_set_test.json"),
                    help="cache of the test-split grasp set")
    ap.add_argument("--n-procedural", type=int, default=40,
                    help="procedural test-range objects of the test set")
    ap.add_argument("--n-candidates", type=int, default=256,
                    help="sampler candidates per object (as the dataset)")
    ap.add_argument("--sample-only", action="store_true", help="only build the grasp set")
    ap.add_argument("--n-grasps", type=int, default=100)
    ap.add_argument("--sources", "--methods", nargs="+", default=list(ev.METHODS),
                    dest="sources", help="torque sources (tmd_torque.torques; either spelling, "
                    "results keep the keys baseline-constant, baseline-scaled, network-observed)")
    ap.add_argument("--seed", type=int, default=0, help="seed of F_g and the pose noise")
    ap.add_argument("--out", type=Path, default=Path("out/eval"))
    ap.add_argument("--workers", type=int, default=None, help="local Ray instance with N CPUs")
    ap.add_argument("--address", default=None, help="Ray cluster address (e.g. auto)")
    ap.add_argument("--max-wall-s", type=float, default=None,
                    help="stop after this many seconds; run again to resume")
    ap.add_argument("--noslip-iterations", type=int, default=SimSettings().noslip_iterations)
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    t0 = time.perf_counter()
    grasps = load_set(args)
    t_set = time.perf_counter() - t0
    if args.sample_only:
        objs = {g.meta.get("object_id", g.object_spec) for g in grasps}
        print(json.dumps({"grasp_file": str(args.grasp_file if args.grasp_set == "test"
                                            else DATA), "n_grasps": len(grasps),
                          "n_objects": len(objs), "wall_s": t_set}, indent=1))
        return 0
    cfg = ev.EvalConfig(methods=tuple(results_key(m) for m in args.sources), seed=args.seed,
                        settings=SimSettings(noslip_iterations=args.noslip_iterations))
    t0 = time.perf_counter()
    doc = ev.evaluate(grasps, args.out, n_grasps=args.n_grasps, config=cfg,
                      max_wall_s=args.max_wall_s, workers=args.workers, address=args.address,
                      progress=not args.no_progress)
    wall = time.perf_counter() - t0
    summ = ev.summary(doc)
    summ["plots"] = [str(p) for p in ev.plots(doc, args.out)] if summ["n_grasps"] else []
    recs = [r for r in doc["grasps"].values() if not r.get("skipped")]
    summ["grasp_set"] = args.grasp_set
    summ["wall_s_grasp_set"] = t_set
    summ["wall_s_this_run"] = wall
    summ["wall_s_per_grasp_recorded"] = (sum(r["wall_time_s"] for r in recs) / len(recs)
                                         if recs else None)
    atomic_write_text(args.out / "summary.json", json.dumps(summ, indent=1))
    md = ev.summary_markdown(summ)
    atomic_write_text(args.out / "summary.md", md)
    brief = {k: summ[k] for k in ("n_grasps", "n_skipped", "n_objects", "methods", "runs",
                                  "plots", "wall_s_this_run", "wall_s_per_grasp_recorded")}
    print(json.dumps(brief, indent=1))
    print(ev.summary_markdown(summ, per_object=False))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
