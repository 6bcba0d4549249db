"""The pictures of the simulation: grasps (paper Fig. 1) and an evaluation's densities (Fig. 5, 7).

Rendering is matplotlib on its own Agg canvas (``Figure`` + ``FigureCanvasAgg``: no display,
no pyplot, and the process's backend is left alone); every PNG is written atomically (temp file
+ rename).

* ``save_grasp_figure``: a 3-D view of the object's triangles, the hand's link capsules as thick
  segments, and per finger one arrow from its mean contact point along the force it exerts on
  the object, scaled by ``m_per_n`` (forces drawn in the negative force direction, like Fig. 1).
* ``evaluation_plots``: ``fig5_fprime_minus_fg.png`` (kernel densities of F'_g - F_g per torque
  source, like Fig. 5) and ``fig7_translation_rotation.png`` (densities of the translation and
  rotation of the grasps that hold at F_g, each source's q90 dashed, like Fig. 7).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tmd_torque.atomic import atomic_write
from tmd_torque.sim import report

FINGER_COLOURS = {"f1": "tab:red", "f2": "tab:green", "f3": "tab:blue", "f4": "tab:orange",
                  "palm": "tab:purple"}


@dataclass(frozen=True)
class FingerForce:
    """The summed contact force of one finger (or the palm) on the object, world frame."""

    finger: str
    p_world_m: np.ndarray   # (3,) mean contact point (m)
    f_world_n: np.ndarray   # (3,) force on the object (N)


def save_grasp_figure(path: str | os.PathLike, *, vertices_world_m: np.ndarray,
                      faces: np.ndarray, segments_world_m: list[tuple[np.ndarray, np.ndarray]],
                      forces: list[FingerForce], title: str, m_per_n: float = 0.01,
                      boxes_world_m: list[np.ndarray] | None = None,
                      max_faces: int = 3000) -> Path:
    """Write the picture as PNG (atomically: temp file + rename) and return its path.

    ``boxes_world_m``: boxes (e.g. the palm) as (8, 3) corner arrays in ``itertools.product``
    order of (x, y, z) in {lo, hi}, drawn as thin wire frames."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # also registers "3d"

    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"folder {path.parent} does not exist")
    v = np.asarray(vertices_world_m, dtype=float)
    f = np.asarray(faces, dtype=int)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError("vertices must be (V,3) and faces (F,3)")
    if len(f) > max_faces:  # a regular subset keeps the picture light
        f = f[np.linspace(0, len(f) - 1, max_faces).astype(int)]
    fig = Figure(figsize=(7, 7))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="3d")
    ax.add_collection3d(Poly3DCollection(v[f], facecolor=(0.7, 0.7, 0.75, 0.35),
                                         edgecolor=(0.4, 0.4, 0.45, 0.08), linewidth=0.2))
    points = [v]
    for p0, p1 in segments_world_m:
        seg = np.array([p0, p1])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], color="0.25", linewidth=5, alpha=0.8,
                solid_capstyle="round")
        points.append(seg)
    for corners in boxes_world_m or []:
        c = np.asarray(corners, dtype=float).reshape(8, 3)
        for i in range(8):
            for bit in (1, 2, 4):  # the corners differing in one coordinate share an edge
                j = i ^ bit
                if j > i:
                    ax.plot(*c[[i, j]].T, color="0.35", linewidth=1.0)
        points.append(c)
    for ff in forces:
        p = np.asarray(ff.p_world_m, dtype=float)
        tip = p - m_per_n * np.asarray(ff.f_world_n, dtype=float)  # Fig. 1: negative direction
        colour = FINGER_COLOURS.get(ff.finger, "black")
        ax.plot([p[0], tip[0]], [p[1], tip[1]], [p[2], tip[2]], color=colour, linewidth=3,
                label=f"{ff.finger}: {np.linalg.norm(ff.f_world_n):.2f} N")
        ax.scatter(*p, color=colour, s=20)
        points.append(np.array([p, tip]))
    allp = np.vstack(points)
    centre = 0.5 * (allp.min(axis=0) + allp.max(axis=0))
    half = 0.5 * float(np.max(allp.max(axis=0) - allp.min(axis=0))) + 1e-3
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title, fontsize=10)
    if forces:
        ax.legend(loc="upper left", fontsize=8,
                  title=f"finger forces (lines: -F, {m_per_n * 100:.1f} cm/N)")
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, bbox_inches="tight"),
                        suffix=".png")


# --- the evaluation's densities ---------------------------------------------------------------
def _density(ax, values, label, lo, hi):
    """Kernel density of ``values`` on [lo, hi] (a vertical line for < 2 distinct values);
    returns the line's colour."""
    from scipy.stats import gaussian_kde

    v = np.asarray(values, dtype=float)
    x = np.linspace(lo, hi, 400)
    if v.size >= 2 and np.ptp(v) > 0:
        (line,) = ax.plot(x, gaussian_kde(v)(x), label=f"{label} (n={v.size})")
        return line.get_color()
    if v.size:
        return ax.axvline(v[0], label=f"{label} (n={v.size})").get_color()
    return None


def _new_figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _save_fig(fig, path: Path) -> Path:
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120), suffix=".png")


def evaluation_plots(doc: dict, out_dir) -> list[Path]:
    """Fig. 5- and Fig. 7-like density plots (PNG, atomic) of every source present in the
    results into ``out_dir``; their paths. Fig. 7 marks each source's q90 with a dashed line."""
    out = Path(out_dir)
    recs = report.evaluated_records(doc)
    extra = float(doc["config"]["extra_n"])
    methods = report.sources_present(doc)

    def ok(name):
        return [r["methods"][name] for r in recs
                if name in r.get("methods", {}) and "error" not in r["methods"][name]]

    fig = _new_figure((7, 4))
    ax = fig.add_subplot(1, 1, 1)
    for name in methods:
        _density(ax, [m["f_prime_minus_f_g_n"] for m in ok(name)], name, -extra - 2, extra + 2)
    ax.set_xlabel("F'_g - F_g (N); held the whole interval collected at +%g N" % extra)
    ax.set_ylabel("density")
    ax.set_title(f"Breaking-force deviation (paper Fig. 5), {len(recs)} grasps")
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths = [_save_fig(fig, out / "fig5_fprime_minus_fg.png")]
    fig = _new_figure((11, 4))
    axes = [fig.add_subplot(1, 2, k) for k in (1, 2)]
    for name in methods:
        hold = [m for m in ok(name) if not m["broke_at_f_g"]]
        for ax, key, hi in ((axes[0], "translation_mm", 15.0), (axes[1], "rotation_deg", 15.0)):
            v = [m[key] for m in hold]
            colour = _density(ax, v, name, 0.0, hi)
            if v:
                ax.axvline(float(np.percentile(v, 90)), color=colour, linestyle="--", lw=1)
    axes[0].set_xlabel("translation (mm); dashed: q90")
    axes[1].set_xlabel("rotation (deg); dashed: q90")
    for a in axes:
        a.set_ylabel("density")
        a.legend(fontsize=8)
    fig.suptitle("Object movement of grasps that hold at F_g (paper Fig. 7)")
    fig.tight_layout()
    paths.append(_save_fig(fig, out / "fig7_translation_rotation.png"))
    return paths
