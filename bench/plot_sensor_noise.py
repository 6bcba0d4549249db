"""The sensor-noise model on one grasp: the depth view and the observed grid, clean vs noisy.

Usage: ``scripts/tmd python bench/plot_sensor_noise.py [--grasps FILE] [--index I]
[--out docs/figures/sensor_noise.png]``

For grasp ``I`` of the grasp file (default: the first of ``out/grasps_test_ds_v3.json``), its
object's synthetic single view (``perception.single_view``) at the levels ``none``, ``nominal``
and ``high`` (``perception.noise``, seeded as the evaluation seeds grasp I with seed 0):

- row 1: the camera-frame depth images (m; white: no return), the object mask's outline;
- row 2: the slice through the grid centre (hand frame, x-z plane at y = 0) of the SDF that
  ``network_observed`` is given (the view completed, placed with the calibration error), with
  the zero level of the clean grid (white) and of this level's (black).

Prints, per level, the number of object points, the grid's mean |SDF - SDF_clean| over the
voxels within 10 mm of the clean surface, and the completion's fallback reason.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from tmd_torque.atomic import atomic_write
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.objects import load_object
    from tmd_torque.perception.completion import complete_shape
    from tmd_torque.perception.depth_view import render_point_cloud
    from tmd_torque.perception.noise import LEVELS, depth_image
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object
    from tmd_torque.perception.single_view import observed_view
    from tmd_torque.torques.adapter import T_hand_object

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", default="out/grasps_test_ds_v3.json")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--out", default="docs/figures/sensor_noise.png")
    args = ap.parse_args(argv)
    grasps = load_grasps(args.grasps)
    if not 0 <= args.index < len(grasps):
        raise SystemExit(f"--index {args.index} outside 0..{len(grasps) - 1}")
    g = grasps[args.index]
    obj = load_object(g.object_spec)
    oid = g.meta.get("object_id") or g.object_spec
    cam, look = observed_view(obj.mesh, oid)
    clean_view = render_point_cloud(obj.mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)
    T0 = T_hand_object(g.p_object_hand_m, g.quat_xyzw_object_hand)
    fig = Figure(figsize=(12, 7.5))
    FigureCanvasAgg(fig)
    rows, sdf_clean = {}, None
    for col, level in enumerate(("none", "nominal", "high")):
        noise = LEVELS[level]
        rng = noise.generators((0, args.index))
        view = noise.apply_to_view(clean_view, rng["depth"])
        T = noise.pose_error(rng["pose"]) @ T0
        res = complete_shape(view.object_points_world_m, view.camera_pos_world_m,
                             free_points_world_m=view.points_world_m[view.on_table])
        sdf = sdf_for_object(res.mesh_world, T, DEFAULT_GRID)
        if sdf_clean is None:
            sdf_clean = sdf
        near = np.abs(sdf_clean) < 0.01
        rows[level] = {"object_points": int((~view.on_table).sum()),
                       "mean_abs_dsdf_near_surface_mm": float(
                           1e3 * np.mean(np.abs(sdf - sdf_clean)[near])),
                       "fallback": res.fallback_reason}
        z = depth_image(view)
        ax = fig.add_subplot(2, 3, 1 + col)
        im = ax.imshow(np.where(np.isfinite(z), z, np.nan), cmap="viridis")
        mask = np.zeros(z.shape)
        mask[view.pixel_rc[~view.on_table, 0], view.pixel_rc[~view.on_table, 1]] = 1.0
        ax.contour(mask, levels=[0.5], colors="red", linewidths=0.8)
        ax.set_title(f"{level}: depth (m), object mask red\n{rows[level]['object_points']} "
                     "object points", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        fig.colorbar(im, ax=ax, fraction=0.035)
        ax = fig.add_subplot(2, 3, 4 + col)
        j = DEFAULT_GRID.shape[1] // 2
        sl = sdf[:, j, :].T
        ext = DEFAULT_GRID.resolution_m * np.array(DEFAULT_GRID.shape)
        c = np.array(DEFAULT_GRID.centre_hand_m)
        extent = [1e3 * (c[0] - ext[0] / 2), 1e3 * (c[0] + ext[0] / 2),
                  1e3 * (c[2] - ext[2] / 2), 1e3 * (c[2] + ext[2] / 2)]
        im = ax.imshow(1e3 * sl, origin="lower", extent=extent, cmap="RdBu", vmin=-30, vmax=30)
        ax.contour(1e3 * sdf_clean[:, j, :].T, levels=[0.0], colors="white", extent=extent,
                   linewidths=1.5)
        ax.contour(1e3 * sl, levels=[0.0], colors="black", extent=extent, linewidths=0.8)
        ax.set_xlabel("hand x (mm)")
        ax.set_ylabel("hand z (mm)")
        ax.set_title(f"{level}: observed SDF (mm), y = 0 slice\nmean |dSDF| near surface "
                     f"{rows[level]['mean_abs_dsdf_near_surface_mm']:.1f} mm", fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.035)
    fig.suptitle(f"Sensor-noise model (perception.noise) on grasp {args.index}: {oid}")
    fig.tight_layout()
    out = Path(args.out)
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=110), suffix=".png")
    print(json.dumps({"object": oid, "index": args.index, "figure": str(out), "levels": rows},
                     indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
