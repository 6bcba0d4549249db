"""Sample the ground-truth diagnosis grasp set: training-split objects of the families where the
optimizer's labels hold least (superquadric, cup, mug, blob, tumbler), never a test or
family-held-out object.

Objects: the first ``--per-family`` household objects ``hh-<k>`` (k from 0) of each family that
lie in the training split (``split.household_entry``); for each, ``grasp_sets.
sample_object_grasps`` (the test split's sampler settings, ``--candidates`` candidates, no
contact-count filter), then the first ``--grasps-per-object`` grasps in the sampler's order (not
chosen by outcome). Written atomically to ``--out``; an object already in the partial file
``--out``.partial.json is not sampled again (resume).

    OMP_NUM_THREADS=1 scripts/tmd python bench/diagnosis_set.py --out out/h3/diag_set.json
    OMP_NUM_THREADS=1 scripts/tmd tmd-torque sim evaluate --grasps out/h3/diag_set.json \
        --methods optimizer --n-grasps 100 --workers 1 --out out/h3/eval_diag
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

from tmd_torque.atomic import atomic_write_text
from tmd_torque.data import split
from tmd_torque.data.grasp_sets import sample_object_grasps
from tmd_torque.grasps.format import grasp_from_dict, save_grasps

FAMILIES = ("superquadric", "cup", "mug", "blob", "tumbler")
log = logging.getLogger("diagnosis_set")


def diagnosis_objects(families=FAMILIES, per_family: int = 2, max_index: int = 2000,
                      skip_per_family: int = 0) -> list:
    """The first ``per_family`` training-split household objects of each family after its
    first ``skip_per_family`` (a confirmation set disjoint from the diagnosis set)."""
    out, count = [], dict.fromkeys(families, 0)
    n = per_family + skip_per_family
    for k in range(max_index):
        e = split.household_entry(k)
        if e.family in count and count[e.family] < n and e.split == "train":
            if count[e.family] >= skip_per_family:
                out.append(e)
            count[e.family] += 1
        if all(v >= n for v in count.values()):
            break
    if any(e.split != "train" for e in out):  # never a test / held-out object
        raise ValueError("diagnosis objects must be training-split objects")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/diag_set.json"))
    ap.add_argument("--families", nargs="+", default=list(FAMILIES))
    ap.add_argument("--per-family", type=int, default=2)
    ap.add_argument("--skip-per-family", type=int, default=0,
                    help="leave out each family's first N objects (a disjoint set)")
    ap.add_argument("--candidates", type=int, default=128)
    ap.add_argument("--grasps-per-object", type=int, default=6)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    settings = {"seed": 0, "n_candidates": args.candidates, "min_contacts": 1,
                "max_contacts": 40, "min_grasps_per_object": 4,
                "max_candidates": 4 * args.candidates, "diagnosis_set": 1}
    partial = args.out.with_suffix(".partial.json")
    done = json.loads(partial.read_text()) if partial.is_file() else {}
    for k, e in enumerate(diagnosis_objects(args.families, args.per_family,
                                                skip_per_family=args.skip_per_family)):
        if e.object_id in done:
            continue
        res = sample_object_grasps(e.to_dict(), settings, k)
        done[e.object_id] = res
        log.info("%s (%s): %d grasps of %d candidates, %.0f s", e.object_id, e.family,
                 len(res["grasps"]), res.get("n_candidates") or 0, res["wall_s"])
        atomic_write_text(partial, json.dumps(done))
    grasps = []
    for res in done.values():
        grasps += [grasp_from_dict(g) for g in res["grasps"][:args.grasps_per_object]]
    save_grasps(args.out, grasps)
    log.info("%d grasps on %d objects -> %s", len(grasps), len(done), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
