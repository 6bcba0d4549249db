"""The compiled solver kernels against the numpy reference, end to end (issue 9: label rate).

For each object (default: the first ``--n`` training objects of the dataset's manifest taken
round-robin over the families), ``label_object`` runs twice in this process with the dataset's
recorded label configuration: first on the numpy reference formulation
(``SolverOptions(reference=True)``: numpy contact forces, ``scipy.optimize.minimize``,
einsum path search on every call; the baseline of the ratio), then on the compiled kernels (the
default). Printed per object: CPU seconds (``time.process_time``, one thread) of both, their
ratio, labelled grasps per CPU second, and whether the two label sets are identical array by
array; and whether the run reproduces the COMMITTED shard of the dataset (``data/<ds>/labels``,
made by the code before the kernels), which is the equivalence the solver change must keep.

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_label_kernels.py [--dataset data/ds_v3]
        [--n 6 | --objects proc-3 proc-0 ...]

Training objects only (the test split stays untouched). Kernels are compiled before the first
timed run (numba caches them on disk), so compilation is not in the numbers.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

#: arrays whose content depends on the machine's speed, not on the labels
_TIMING_KEYS = ("summary_json",)


def _same(a: dict, b: dict) -> tuple[bool, list[str]]:
    keys = sorted((set(a) | set(b)) - set(_TIMING_KEYS))
    diff = [k for k in keys if k not in a or k not in b
            or not np.array_equal(np.asarray(a[k]), np.asarray(b[k]),
                                  equal_nan=np.asarray(a[k]).dtype.kind == "f")]
    return not diff, diff


def pick_objects(doc: dict, n: int) -> list[str]:
    """The first n training objects, round-robin over families (manifest order)."""
    by_family: dict[str, list[str]] = {}
    for oid, rec in doc["objects"].items():
        if rec.get("status") == "done" and rec.get("split") == "train":
            by_family.setdefault(rec["family"], []).append(oid)
    out: list[str] = []
    fams = sorted(by_family)
    i = 0
    while len(out) < n and any(i < len(by_family[f]) for f in fams):
        out += [by_family[f][i] for f in fams if i < len(by_family[f])][: n - len(out)]
        i += 1
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="data/ds_v3", help="dataset folder (its manifest)")
    ap.add_argument("--n", type=int, default=6, help="number of training objects")
    ap.add_argument("--objects", nargs="*", help="object ids instead (training split)")
    args = ap.parse_args(argv)

    from tmd_torque.data import split as split_mod
    from tmd_torque.data.generate import load_shard, read_manifest
    from tmd_torque.data.labels import LabelConfig, label_object
    from tmd_torque.optimizer.model import gravity_wrench
    from tmd_torque.optimizer.solver import SolverOptions, solve
    from tmd_torque.optimizer.synthetic import object_set, synthetic_grasp

    ds = Path(args.dataset)
    doc = read_manifest(ds)
    if doc is None:
        raise SystemExit(f"{ds}: no manifest")
    ids = args.objects or pick_objects(doc, args.n)
    for oid in ids:
        if doc["objects"].get(oid, {}).get("split") != "train":
            raise SystemExit(f"{oid}: not a training object of {ds}")
    cfg = LabelConfig.from_dict(doc["label_config"])
    # compile (or load from the cache) before timing
    rng = np.random.default_rng(0)
    solve(synthetic_grasp(rng, object_set()[0]), gravity_wrench(1.0, [0.0, 0.0, -1.0]), rng,
          SolverOptions(max_iter=1))

    rows = []
    for oid in ids:
        entry = split_mod.entry_from_id(oid)
        t = time.process_time()
        ref, s_ref = label_object(entry, cfg, SolverOptions(reference=True))
        t_ref = time.process_time() - t
        t = time.process_time()
        new, s_new = label_object(entry, cfg)
        t_new = time.process_time() - t
        same, diff = _same(ref, new)
        committed = load_shard(ds / doc["objects"][oid]["shard"])  # shard version 1 or 2
        same_c, diff_c = _same(committed, new)
        row = {"object": oid, "family": doc["objects"][oid]["family"],
               "n_grasps": s_new["n_grasps"], "n_labels": s_new["n_labels"],
               "labelled_grasps": int(len(set(np.asarray(new["label_grasp"]).tolist()))),
               "cpu_reference_s": round(t_ref, 2), "cpu_kernels_s": round(t_new, 2),
               "ratio": round(t_ref / t_new, 2), "identical_to_reference": same,
               "identical_to_committed": same_c, "differs": sorted(set(diff) | set(diff_c))}
        rows.append(row)
        print(json.dumps(row), flush=True)
    t_ref = sum(r["cpu_reference_s"] for r in rows)
    t_new = sum(r["cpu_kernels_s"] for r in rows)
    lg = sum(r["labelled_grasps"] for r in rows)
    print(json.dumps({
        "objects": len(rows), "grasps": sum(r["n_grasps"] for r in rows), "labelled_grasps": lg,
        "labels": sum(r["n_labels"] for r in rows), "cpu_reference_s": round(t_ref, 1),
        "cpu_kernels_s": round(t_new, 1), "ratio": round(t_ref / t_new, 2),
        "labelled_grasps_per_cpu_s": {"reference": round(lg / t_ref, 3),
                                      "kernels": round(lg / t_new, 3)},
        "identical_to_reference": sum(r["identical_to_reference"] for r in rows),
        "identical_to_committed": sum(r["identical_to_committed"] for r in rows)}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
