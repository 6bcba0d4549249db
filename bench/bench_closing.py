"""How far the object moves before the torques act (issue 8 item 6): settling on the table and
the fingers' closing, on the benchmark grasp set (``bench/data/grasp_set_v1.json``, round-robin
over its objects) or any grasp file.

Per grasp ``GraspSimulation.close()`` (protocol steps 1-3) reports ``object_settle_drift_m``
(centre-of-mass motion while the object settles, before the approach) and
``object_shift_closing_m`` (its motion from the approach start to the closed grasp); printed are
their quantiles (mm), the closing time per grasp and the fingers in contact.

    OMP_NUM_THREADS=1 python bench/bench_closing.py [--grasps FILE] [--n 40]
        [--set settle_on_table_s=0.5 --set guarded_closing=false ...]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from tmd_torque.grasps.format import load_grasps
from tmd_torque.objects import load_object
from tmd_torque.sim.evaluate import round_robin
from tmd_torque.sim.protocol import GraspSimulation
from tmd_torque.sim.scene import build_scene
from tmd_torque.sim.settings import SimSettings

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"


def parse_set(items: list[str]) -> dict:
    types = {f.name: f.type for f in fields(SimSettings)}
    out = {}
    for item in items:
        key, _, val = item.partition("=")
        if key not in types:
            raise SystemExit(f"unknown SimSettings field {key!r}")
        cur = getattr(SimSettings(), key)
        if isinstance(cur, bool):
            out[key] = val.lower() in ("1", "true", "yes")
        elif isinstance(cur, int):
            out[key] = int(val)
        else:
            out[key] = float(val)
    return out


def q(values, ps=(50, 90, 100)) -> dict:
    v = np.asarray(values, dtype=float)
    return {f"q{p}": round(float(np.percentile(v, p)), 2) for p in ps} if v.size else {}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=Path, default=DATA)
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a SimSettings field")
    ap.add_argument("--json", type=Path, default=None, help="write the per-grasp records here")
    args = ap.parse_args(argv)
    settings = replace(SimSettings(), **parse_set(args.set))
    grasps = load_grasps(args.grasps)
    order = round_robin(grasps)[: args.n]
    objs, scenes, recs = {}, {}, []
    t0 = time.perf_counter()
    for i in order:
        g = grasps[i]
        if g.object_spec not in objs:
            objs[g.object_spec] = load_object(g.object_spec)
            scenes[g.object_spec] = build_scene(objs[g.object_spec], settings)
        t = time.perf_counter()
        sim = GraspSimulation(g, objs[g.object_spec], seed=i, settings=settings,
                              scene=scenes[g.object_spec])
        c = sim.close()
        recs.append({"index": i, "object_spec": g.object_spec,
                     "settle_drift_mm": 1e3 * c.object_settle_drift_m,
                     "closing_shift_mm": 1e3 * c.object_shift_closing_m,
                     "n_fingers": len(c.fingers_in_contact), "n_contacts": len(c.contacts),
                     "wall_s": time.perf_counter() - t})
    out = {"settings_overrides": parse_set(args.set), "n_grasps": len(recs),
           "settle_drift_mm": q([r["settle_drift_mm"] for r in recs]),
           "closing_shift_mm": q([r["closing_shift_mm"] for r in recs]),
           "closing_shift_le_3mm_frac": round(float(np.mean(
               [r["closing_shift_mm"] <= 3.0 for r in recs])), 3) if recs else None,
           "fingers_in_contact_median": float(np.median([r["n_fingers"] for r in recs])),
           "sim_contacts_median": float(np.median([r["n_contacts"] for r in recs])),
           "wall_s_per_grasp": round((time.perf_counter() - t0) / max(len(recs), 1), 3)}
    print(json.dumps(out, indent=1))
    if args.json:
        args.json.write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
