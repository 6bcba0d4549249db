"""Tilt of the object at closing per evaluated grasp: the angle between the object's -z (the
paper's load direction, Eq. 7) and world -z (the weight phase's) after the protocol's closing
(``ClosedGrasp.gravity_tilt_deg``), with the evaluation's seeds, beside the grasp's outcome in a
``sim evaluate`` results file of the same grasp file.

    OMP_NUM_THREADS=1 scripts/tmd python bench/closing_tilt.py \
        bench/data/gravity_world/diagnosis_set.json out/eval_diag/results.json \
        --out bench/data/gravity_world/tilt_diag.json
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from tmd_torque.atomic import atomic_write_text
from tmd_torque.grasps.format import load_grasps
from tmd_torque.objects import load_object
from tmd_torque.sim.evaluate import EvalConfig
from tmd_torque.sim.protocol import GraspSimulation


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("grasps", type=Path, help="the grasp file that was evaluated")
    ap.add_argument("results", type=Path, help="results.json of sim evaluate on it")
    ap.add_argument("--method", default="optimizer")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    logging.disable(logging.WARNING)
    grasps = load_grasps(args.grasps)
    res = json.loads(args.results.read_text())["grasps"]
    cfg, objs, out = EvalConfig(), {}, {}
    for k in sorted(res, key=int):
        rec, i = res[k], int(k)
        g = grasps[i]
        obj = objs.setdefault(g.object_spec, load_object(g.object_spec))
        closed = GraspSimulation(g, obj, seed=cfg.seed + i, settings=cfg.settings).close()
        m = (rec.get("methods") or {}).get(args.method, {})
        out[i] = {"family": rec["family"], "tilt_deg": closed.gravity_tilt_deg,
                  "settle_tilt_deg": closed.object_settle_tilt_deg,
                  "shift_mm": 1e3 * closed.object_shift_closing_m,
                  "broke": m.get("broke_at_f_g"), "skipped": bool(rec.get("skipped")),
                  "err": "error" in m}
        print(i, rec["family"], f"tilt {out[i]['tilt_deg']:.1f} deg", "broke", out[i]["broke"],
              flush=True)
    atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
    tilted = [v for v in out.values() if v["tilt_deg"] > 5 and not v["skipped"]]
    upright = [v for v in out.values() if v["tilt_deg"] <= 5 and not v["skipped"]]
    for name, vs in (("tilted > 5 deg", tilted), ("upright", upright)):
        print(f"{name}: {len(vs)} usable, {sum(bool(v['broke']) for v in vs)} broke")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
