"""Picture of one planned grasp per pinch type (tmd_torque/grasps/grasp_types.py).

For each pinch type, on one object of the training families, the first candidate the aim rule
places (``grasp_types.place_pinch``, approach from straight above): the object's surface points
(grey), the hand's finger capsule axes at the pinch q(s_w) (the thumb red, f1 blue, f2 green, f3
orange), the fingertip spheres' centres (dots) and the aim point (black cross), in the object
frame, seen along the pinch line's normal. This is the **planned** pinch of eqs. (T1)-(T6), not
a simulated closing (the sampler then closes it in MuJoCo; docs/GROUND_TRUTH.md section 12).

    OMP_NUM_THREADS=1 python bench/render_grasp_types.py [--out docs/figures/grasp_types.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tmd_torque.grasps import grasp_types as gt  # noqa: E402
from tmd_torque.hand.kinematics import HandKinematics  # noqa: E402
from tmd_torque.objects import load_object  # noqa: E402

CASES = ((gt.PRECISION, "rod:0.011,0.19"), (gt.TRIPOD, "cylinder:0.024,0.064"),
         (gt.LATERAL, "box:0.04,0.12,0.04"))
COLOURS = ("tab:blue", "tab:green", "tab:orange", "tab:red")


def place(kin, pk, gtype, spec, seed=0):
    obj = load_object(spec)
    pts = gt.surface_points(obj.mesh)
    rng = np.random.default_rng(seed)
    a = np.array([0.0, 0.0, -1.0])
    for _ in range(64):
        q_ray = gt.sample_preshape(rng, gtype)
        placed = gt.place_pinch(pk, pts, a, gtype, q_ray, gt.closing_target(q_ray, 1.45, 1.7),
                                0.01, bool(rng.integers(2)), 0.002, rng)
        if not isinstance(placed, str):
            return obj, pts, placed
    raise RuntimeError(f"no {gtype} placement on {spec}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("docs/figures/grasp_types.png"))
    args = ap.parse_args(argv)
    kin = HandKinematics()
    pk = gt.PinchKinematics(kin, kin.hand)
    fig, axes = plt.subplots(1, len(CASES), figsize=(5 * len(CASES), 5))
    for ax, (gtype, spec) in zip(axes, CASES, strict=True):
        obj, pts, placed = place(kin, pk, gtype, spec)
        R, p = placed.R_object_hand, placed.p_object_hand_m
        d = placed.aim.d
        e = np.cross(np.array([0.0, 0.0, -1.0]), d)
        # view: horizontal axis d (the pinch line), vertical axis z (object frame)
        def proj(x, d=d):
            x = np.atleast_2d(x)
            return x @ d, x[:, 2]
        u, v = proj(pts[np.abs((pts - placed.aim.p_aim_m) @ e) < 0.01])
        ax.scatter(u, v, s=1, c="0.6")
        lp = kin.link_poses(placed.pinch.q_contact_rad)
        for fi, f in enumerate(kin.hand.fingers):
            names = [lk.name for lk in f.links[1:]] + [f.tip_name]
            xyz = np.array([p + R @ lp[n][1] for n in names])
            uu, vv = proj(xyz)
            ax.plot(uu, vv, "-", color=COLOURS[fi], lw=3, label=f.name)
            tu, tv = proj(xyz[-1])
            ax.add_patch(plt.Circle((tu[0], tv[0]), f.fingertip_radius_m, fill=False,
                                    color=COLOURS[fi]))
        au, av = proj(placed.aim.p_aim_m)
        ax.plot(au, av, "kx", ms=10)
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_aspect("equal")
        ax.set_title(f"{gtype} on {spec}\nw = {1e3 * placed.aim.width_m:.1f} mm, "
                     f"lift {1e3 * placed.lift_m:.1f} mm")
        ax.set_xlabel("along the pinch line d (m)")
        ax.set_ylabel("z (m, table top at 0)")
        ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
