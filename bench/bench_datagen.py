"""Throughput of the label generator (issue 9): the same objects on 1 and then 2 Ray workers.

Two fresh datasets of the first ``--objects`` procedural objects (no YCB) of the fixed order
(``tmd-torque data generate``'s, seed 0) are generated in one process, the first on a local Ray
instance with one worker (the baseline of the ratio), the second with ``--workers`` workers.
Printed per run: wall time, grasps/s, labelled grasps/s, labels/s, and the CPU time per stage
summed over the objects (grasp sampling, closing, F_g^max, optimizer, simulator verdicts) with
its share; last the speed-up of the wall time and the labels of the two runs compared (they must
be identical: the labels depend on the seed and the object only).

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_datagen.py [--objects 6] [--workers 2]
        [--out out/bench_datagen]

The machine's other load changes the numbers; run it on a quiet machine and say if not.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
import time
from pathlib import Path

STAGES = ("sampling_s", "closing_s", "fg_max_s", "optimizer_s", "sim_verdict_s")


def run(out: Path, n_objects: int, workers: int) -> dict:
    from tmd_torque.data.generate import card, generate, load_shard

    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    # the first n procedural objects of the fixed order (YCB left out: its meshes are larger
    # than the procedural ones and would make the two short runs unequal)
    doc = generate(out, n_objects, 0, workers=workers, include_ycb=False, progress=False)
    wall = time.perf_counter() - t0
    c = card(doc)
    done = {k: r for k, r in doc["objects"].items() if r["status"] == "done"}
    labelled = 0
    h = hashlib.sha256()
    for oid, rec in sorted(done.items()):
        a = load_shard(out / rec["shard"])
        labelled += len(set(a["label_grasp"].tolist()))
        for key in ("label_grasp", "f_g_n", "tau_nm", "held"):
            h.update(oid.encode() + key.encode() + a[key].tobytes())
    cpu = {k: float(c["cpu_time_s"].get(k, 0.0)) for k in STAGES}
    return {"workers": workers, "wall_s": wall, "objects_done": len(done),
            "objects_failed": c["objects"]["failed"], "grasps": c["n_grasps"],
            "labelled_grasps": labelled, "labels": c["n_labels"],
            "grasps_per_s": c["n_grasps"] / wall, "labelled_grasps_per_s": labelled / wall,
            "labels_per_s": c["n_labels"] / wall, "cpu_s": cpu,
            "labels_sha256": h.hexdigest()}


def show(r: dict) -> None:
    total = sum(r["cpu_s"].values()) or 1.0
    split = ", ".join(f"{k[:-2]} {v:.0f} s ({100 * v / total:.0f} %)"
                      for k, v in r["cpu_s"].items())
    print(f"{r['workers']} worker(s): {r['objects_done']} objects ({r['objects_failed']} failed), "
          f"{r['grasps']} grasps ({r['labelled_grasps']} labelled), {r['labels']} labels in "
          f"{r['wall_s']:.1f} s: {r['grasps_per_s']:.2f} grasps/s, "
          f"{r['labelled_grasps_per_s']:.2f} labelled grasps/s, {r['labels_per_s']:.2f} labels/s"
          f"\n  CPU time per stage: {split}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=6)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/bench_datagen"))
    args = ap.parse_args()
    if args.objects < 1 or args.workers < 1:
        ap.error("--objects and --workers must be >= 1")
    base = run(args.out / "w1", args.objects, 1)
    show(base)
    other = run(args.out / f"w{args.workers}", args.objects, args.workers)
    show(other)
    same = base["labels_sha256"] == other["labels_sha256"]
    print(f"speed-up {args.workers} vs 1 worker(s): {base['wall_s'] / other['wall_s']:.2f}x "
          f"(wall time); labels identical: {same}")
    (args.out / "bench_datagen.json").write_text(json.dumps(
        {"baseline": base, "other": other, "speedup": base["wall_s"] / other["wall_s"],
         "labels_identical": same}, indent=1))
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
