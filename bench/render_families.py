"""Render a few random instances of every household family (docs/figures/families/<family>.png).

    scripts/tmd python bench/render_families.py [--per-family 4] [--out docs/figures/families]

Instances are drawn with ``household.draw_household`` from ``default_rng([seed, family, i])`` and
drawn with matplotlib's plot_trisurf in their object frame (mm, equal axes), with their mass.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tmd_torque.atomic import atomic_write  # noqa: E402
from tmd_torque.objects import load_object  # noqa: E402
from tmd_torque.objects.household import HOUSEHOLD_FAMILIES, draw_household  # noqa: E402


def render_family(family: str, n: int, seed: int, out: Path) -> Path:
    fams = list(HOUSEHOLD_FAMILIES)
    fig = plt.figure(figsize=(3.0 * n, 3.2))
    for i in range(n):
        rng = np.random.default_rng([seed, fams.index(family), i])
        body, density = draw_household(rng, family)
        # the picture shows the surface; collision pieces are not needed for it
        obj = load_object(f"{body};density={density:.1f};decompose=0")
        v = np.asarray(obj.mesh.vertices) * 1000.0
        ax = fig.add_subplot(1, n, i + 1, projection="3d")
        ax.plot_trisurf(v[:, 0], v[:, 1], v[:, 2], triangles=obj.mesh.faces, color="#d9a441",
                        edgecolor="none", shade=True, linewidth=0, antialiased=True)
        lo, hi = v.min(axis=0), v.max(axis=0)
        c, r = (lo + hi) / 2, (hi - lo).max() / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=28, azim=-60)
        ax.tick_params(labelsize=6)
        ext = np.round(obj.extents_m * 1000).astype(int)
        ax.set_title(f"{ext[0]}x{ext[1]}x{ext[2]} mm, {obj.mass_kg * 1000:.0f} g", fontsize=8)
    fig.suptitle(family, fontsize=11)
    fig.tight_layout()
    path = out / f"{family}.png"
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=80), suffix=".png")
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-family", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/families"))
    ap.add_argument("--families", nargs="*", default=list(HOUSEHOLD_FAMILIES))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for fam in args.families:
        print(render_family(fam, args.per_family, args.seed, args.out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
