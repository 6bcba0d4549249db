"""Where the +-1 N share and the rotation are won or lost: an evaluation's results by load.

    python bench/eval_by_load.py out/eval_test_v11 [--edges 0 1 2 4 7 10 20]

Reads ``results.json`` of ``bench/bench_eval.py`` / ``tmd-torque sim evaluate`` and prints, per
F_g bin and torque source, the share within +-1 N / the share holding at F_g / the rotation q90
(deg) over the holding grasps (``tmd_torque.sim.evaluate.by_load``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tmd_torque.sim.evaluate import LOAD_EDGES_N, by_load_markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir")
    ap.add_argument("--edges", type=float, nargs="+", default=list(LOAD_EDGES_N))
    args = ap.parse_args(argv)
    path = Path(args.eval_dir) / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no results file")
    print(by_load_markdown(json.loads(path.read_text()), tuple(args.edges)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
