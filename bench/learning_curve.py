"""How the network's error falls with the amount of training data: a learning curve.

    python bench/learning_curve.py out/train_c9 out/train_v11 ... [--plot FILE.png]

Each run folder's ``best.json`` (``tmd-torque network train``; the runs differ only in
``--train-fraction``, a fixed hash subset of the training objects) gives the number of training
grasps n and the best validation MAE (exact and observed SDF, N m, held labels). Fitted by least
squares in log-log: MAE(n) = a n^-b. Printed: the points, b, and the training grasps the fit
needs for MAE 10 / 20 / 30 % below the largest run's (an extrapolation: the power law is an
assumption that a few points cannot prove).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def fit_power_law(n, mae) -> tuple[float, float]:
    """(a, b) of MAE = a n^-b, least squares on log MAE = log a - b log n."""
    n, mae = np.asarray(n, dtype=float), np.asarray(mae, dtype=float)
    if n.size < 2 or len(np.unique(n)) < 2 or np.any(n <= 0) or np.any(mae <= 0):
        raise ValueError("need >= 2 runs with different positive n and positive MAE")
    slope, intercept = np.polyfit(np.log(n), np.log(mae), 1)
    return float(np.exp(intercept)), float(-slope)


def n_for(a: float, b: float, mae: float) -> float:
    """The n at which a n^-b = mae."""
    if b <= 0:
        return float("inf")
    return float((a / mae) ** (1.0 / b))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--plot", default=None)
    args = ap.parse_args(argv)
    rows = []
    for r in args.runs:
        card = json.loads((Path(r) / "best.json").read_text())
        rows.append({"run": r, "n_grasps": card["trained_on"]["n_train_grids"],
                     "fraction": card["train_config"].get("train_fraction", 1.0),
                     "seed": card["train_config"]["seed"],
                     "exact": card["val_exact"]["mae_nm"],
                     "observed": card["val_observed"]["mae_nm"]})
    rows.sort(key=lambda x: x["n_grasps"])
    print("| run | fraction | seed | training grasps | val MAE exact / observed (N m) |")
    print("|---|---|---|---|---|")
    for x in rows:
        print(f"| {x['run']} | {x['fraction']:g} | {x['seed']} | {x['n_grasps']} | "
              f"{x['exact']:.4f} / {x['observed']:.4f} |")
    n = [x["n_grasps"] for x in rows]
    out = {}
    for kind in ("exact", "observed"):
        a, b = fit_power_law(n, [x[kind] for x in rows])
        top = max(rows, key=lambda x: x["n_grasps"])
        need = {f"-{int(100 * p)} %": n_for(a, b, (1 - p) * a * top["n_grasps"] ** -b)
                for p in (0.1, 0.2, 0.3)}
        out[kind] = {"a": a, "b": b, "n_for": need}
        print(f"\n{kind}: MAE = {a:.4g} n^-{b:.3f}; training grasps for MAE below the fit at "
              f"{top['n_grasps']}: " + ", ".join(f"{k}: {v:,.0f} ({v / top['n_grasps']:.1f}x)"
                                                  for k, v in need.items()))
    if args.plot:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from tmd_torque.atomic import atomic_write

        fig = Figure(figsize=(6, 4))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        grid = np.geomspace(min(n) / 1.5, max(n) * 20, 50)
        for kind, mark in (("exact", "o"), ("observed", "s")):
            (pts,) = ax.plot(n, [x[kind] for x in rows], mark, label=f"val MAE, {kind} SDF")
            a, b = out[kind]["a"], out[kind]["b"]
            ax.plot(grid, a * grid ** -b, "--", lw=1, color=pts.get_color(),
                    label=f"fit {a:.3g} n^-{b:.3f}")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("training grasps n")
        ax.set_ylabel("validation MAE (N m)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        fig.tight_layout()
        atomic_write(Path(args.plot), lambda tmp: fig.savefig(tmp, dpi=110), suffix=".png")
        print(f"\nplot: {args.plot}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
