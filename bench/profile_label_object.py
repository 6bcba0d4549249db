"""Where one object's label CPU time goes (issue 9): cProfile of ``label_object`` on one object
of a dataset's manifest, with the label configuration recorded there.

Prints the stage times the generator records (sampling, closing, F_g^max, optimizer, simulated
verdicts), then the profile's top entries by cumulative and by own time. A profile, not a
benchmark: it has no baseline ratio; docs/DATASET.md quotes what it printed.

    OMP_NUM_THREADS=1 scripts/tmd python bench/profile_label_object.py [--dataset data/ds_v3]
        [--object proc-3] [--top 40]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dataset", default="data/ds_v3", help="dataset folder (its manifest)")
    ap.add_argument("--object", default="proc-3", help="object id of the manifest")
    ap.add_argument("--top", type=int, default=40, help="profile rows per table")
    args = ap.parse_args(argv)

    from tmd_torque.data import split as split_mod
    from tmd_torque.data.generate import read_manifest
    from tmd_torque.data.labels import LabelConfig, label_object

    doc = read_manifest(Path(args.dataset))
    if doc is None:
        raise SystemExit(f"{args.dataset}: no manifest")
    if args.object not in doc["objects"]:
        raise SystemExit(f"{args.object}: not an object of {args.dataset}")
    cfg = LabelConfig.from_dict(doc["label_config"])
    entry = split_mod.entry_from_id(args.object)
    prof = cProfile.Profile()
    prof.enable()
    _, summary = label_object(entry, cfg)
    prof.disable()
    print(json.dumps({"object": args.object, "n_grasps": summary["n_grasps"],
                      "n_labels": summary["n_labels"],
                      "times_s": {k: round(v, 2) for k, v in summary["times"].items()}}, indent=1))
    stats = pstats.Stats(prof, stream=sys.stdout)
    stats.sort_stats("cumulative").print_stats(args.top)
    stats.sort_stats("tottime").print_stats(args.top // 2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
