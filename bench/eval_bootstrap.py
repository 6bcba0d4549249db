"""How sure an evaluation's goal numbers are: an object-cluster bootstrap of its results.

    python bench/eval_bootstrap.py out/eval_test_v11 [--n-boot 2000] [--reference baseline-scaled]

Reads ``results.json`` of ``bench/bench_eval.py`` / ``tmd-torque sim evaluate`` and prints, per
torque source, the share holding at F_g, the share within +-1 N and the movement q90s with their
central 90 % intervals over replicates that redraw the objects with replacement, and each
source's difference to the reference with the share of replicates in which it is better
(``tmd_torque.sim.evaluate.bootstrap``). ``--json`` writes the numbers too.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tmd_torque.atomic import atomic_write_text
from tmd_torque.sim.evaluate import bootstrap, bootstrap_markdown


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir")
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reference", default="baseline-scaled")
    ap.add_argument("--json", default=None, help="also write the numbers to this file")
    args = ap.parse_args(argv)
    path = Path(args.eval_dir) / "results.json"
    if not path.is_file():
        raise SystemExit(f"{path}: no results file")
    b = bootstrap(json.loads(path.read_text()), n_boot=args.n_boot, seed=args.seed,
                  reference=args.reference)
    print(bootstrap_markdown(b))
    if args.json:
        atomic_write_text(Path(args.json), json.dumps(b, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
