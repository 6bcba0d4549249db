"""Figure of the thin-object yield runs: usable grasps per object, per family and sampler
configuration (``bench_label_continuity.py --no-continuity`` JSON files).

    python bench/plot_thin_yield.py --runs power=bench/data/thin_yield/final_power.json \
        auto=... --out docs/figures/thin_yield.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", nargs="+", required=True, metavar="LABEL=JSON")
    ap.add_argument("--min-usable", type=int, default=8)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/thin_yield.png"))
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    runs = []
    for spec in args.runs:
        label, sep, path = spec.partition("=")
        if not sep:
            ap.error(f"--runs entry {spec!r} is not LABEL=JSON")
        runs.append((label, {r["family"]: r for r in json.loads(Path(path).read_text())[
            "families"] if r.get("model", "threshold") == "threshold"}))
    families = [f for f in runs[0][1] if all(f in r for _, r in runs)]
    x = np.arange(len(families))
    w = 0.8 / len(runs)
    fig, ax = plt.subplots(figsize=(10, 3.6))
    for i, (label, rows) in enumerate(runs):
        ax.bar(x + (i - (len(runs) - 1) / 2) * w, [rows[f]["usable_mean"] for f in families], w,
               label=label)
    ax.axhline(args.min_usable, color="k", lw=0.8, ls="--")
    ax.set_xticks(x, families)
    ax.set_ylabel("usable grasps per object")
    ax.legend(fontsize=8, ncol=len(runs))
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
