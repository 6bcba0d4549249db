"""Benchmark of the observed SDF grid (paper Sec. IV-A): the reference path vs the fast one.

The observed grid is one synthetic depth view of the object resting upright on the table
(``perception.single_view``: seeded camera, 160 x 120, 40 deg), completed
(``completion.complete_shape``), and the SDF of the completed (convex) shape in the hand frame
at a grasp pose. Both paths run in this process, on the same views and poses:

- reference: ``CompletionConfig(scorer="kdtree")`` (one KD-tree query per candidate plane) and
  ``sdf_for_observed(method="reference")`` (``sdf_for_object``, the general mesh path);
- fast (the defaults): ``scorer="buckets"`` (compiled, bucketed rays) and
  ``sdf_for_observed(method="convex")`` (``sdf_for_convex_object``, exact for the hull).

Also the mesh grid (the true mesh, for the labels' exact observations): today's exact path
``sdf_for_object`` against the fast path ``ObjectSdf`` (one object-frame SDF per object, built
once, resampled per pose) at the same poses, and their max / mean difference.

Per object: the time of each stage (depth view, completion, one grid) for both, the completion's
identity (same completed points, plane and fallback), and for ``--grasps`` random poses (the
object's centre within +-2 cm of the grid centre, a uniformly random rotation, seeded) the
max / mean |fast - reference| over the voxels inside the truncation band of either grid (mm) and
the share of voxels whose sign differs. Times: best of ``--repeat`` per object, CPU time of this
process (``time.process_time``; one thread: OMP_NUM_THREADS=1 and numba single-threaded, so it is
the wall time on an idle core, and robust to other jobs on the machine) and wall time; p50 / p90
over the objects. The first call of each compiled kernel (numba, cached on disk) is made before
timing.

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_observed_grid.py [--objects N] [--grasps G]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.objects import load_object
from tmd_torque.perception.completion import CompletionConfig, complete_shape
from tmd_torque.perception.depth_view import render_point_cloud
from tmd_torque.perception.sdf_grid import (
    DEFAULT_GRID,
    ObjectSdf,
    sdf_for_object,
    sdf_for_observed,
)
from tmd_torque.perception.single_view import observed_view

YCB = ["002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can",
       "006_mustard_bottle", "010_potted_meat_can", "013_apple", "019_pitcher_base",
       "021_bleach_cleanser", "024_bowl", "025_mug", "035_power_drill", "048_hammer",
       "011_banana"]
PROCEDURAL = ["box:0.05,0.05,0.1", "book:0.2,0.15,0.02", "tshape:0.15,0.12,0.03,0.02,0",
              "rod:0.01,0.2", "hull:3", "hull:11"]


def _timed(fn, repeat: int):
    """(best CPU s, best wall s, result) of ``repeat`` calls."""
    cpu, wall, out = np.inf, np.inf, None
    for _ in range(repeat):
        c, w = time.process_time(), time.perf_counter()
        out = fn()
        cpu, wall = min(cpu, time.process_time() - c), min(wall, time.perf_counter() - w)
    return cpu, wall, out


def _poses(mesh, n: int, rng: np.random.Generator) -> list[np.ndarray]:
    """n poses T_hand_object: the object's bounding-box centre within +-2 cm of the grid
    centre, a uniformly random rotation."""
    centre = 0.5 * (mesh.bounds[0] + mesh.bounds[1])
    out = []
    for _ in range(n):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
        T[:3, 3] = (np.asarray(DEFAULT_GRID.centre_hand_m) + rng.uniform(-0.02, 0.02, 3)
                    - T[:3, :3] @ centre)
        out.append(T)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=0,
                    help="only the first N YCB and the first N procedural objects (0: all)")
    ap.add_argument("--grasps", type=int, default=4, help="poses per object for the grid diff")
    ap.add_argument("--repeat", type=int, default=3, help="timing repeats (best of)")
    ap.add_argument("--json", default="", help="also write the rows as JSON to this file")
    args = ap.parse_args()
    specs = [f"ycb:{n}" for n in YCB] + PROCEDURAL
    if args.objects:
        specs = [f"ycb:{n}" for n in YCB[: args.objects]] + PROCEDURAL[: args.objects]
    spec = DEFAULT_GRID
    ref_cfg, fast_cfg = CompletionConfig(scorer="kdtree"), CompletionConfig()
    rng = np.random.default_rng(0)
    rows = []
    warm = False
    print(f"{'object':32s} {'pts':>5s} | CPU ms: {'view':>5s} | {'compl ref':>9s} {'fast':>5s} |"
          f" {'grid ref':>8s} {'fast':>5s} | {'total ref':>9s} {'fast':>5s} | same | "
          f"{'max':>5s} {'mean':>6s} mm {'sign':>7s} | mesh grid CPU ms: exact fast, max mean mm")
    for name in specs:
        mesh = load_object(name).mesh
        cam, look = observed_view(mesh, name)

        def view_fn(mesh=mesh, cam=cam, look=look):
            return render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0)

        c_view, w_view, view = _timed(view_fn, args.repeat)
        obj, free = view.object_points_world_m, view.points_world_m[view.on_table]
        if len(obj) < ref_cfg.min_points:
            print(f"{name:32s} {len(obj):5d} | too few visible points, skipped")
            continue

        def compl(cfg, obj=obj, free=free, cam=cam):
            return complete_shape(obj, cam, free_points_world_m=free, config=cfg)

        if not warm:  # the compiled kernels' first call (numba loads its cache)
            sdf_for_observed(compl(fast_cfg).mesh_world, np.eye(4), spec, method="convex")
            warm = True
        c_cr, w_cr, res_r = _timed(lambda: compl(ref_cfg), args.repeat)
        c_cf, w_cf, res_f = _timed(lambda: compl(fast_cfg), args.repeat)
        same = (np.array_equal(res_r.points_world_m, res_f.points_world_m)
                and res_r.fallback_reason == res_f.fallback_reason
                and res_r.violation == res_f.violation)
        poses = _poses(mesh, args.grasps, rng)
        t_gr, t_gf, diffs = [], [], []
        m_ref, m_fast = res_r.mesh_world, res_f.mesh_world
        for T in poses:
            cr, wr, g_ref = _timed(lambda T=T, m=m_ref: sdf_for_observed(m, T, spec,
                                                                          method="reference"), 1)
            cf, wf, g_fast = _timed(lambda T=T, m=m_fast: sdf_for_observed(m, T, spec,
                                                                            method="convex"),
                                    args.repeat)
            t_gr.append((cr, wr))
            t_gf.append((cf, wf))
            e = np.abs(g_fast.astype(float) - g_ref.astype(float))
            band = (np.abs(g_ref) < spec.truncation_m) | (np.abs(g_fast) < spec.truncation_m)
            diffs.append((1e3 * float(e.max()), 1e3 * float(e[band].mean()) if band.any()
                          else 0.0, float(np.mean(np.sign(g_fast) != np.sign(g_ref)))))
        c_build, _, osdf = _timed(lambda mesh=mesh: ObjectSdf(mesh, spec), 1)
        t_me, t_mf, mdiff = [], [], []
        for T in poses:
            ce, _, g_e = _timed(lambda T=T, mesh=mesh: sdf_for_object(mesh, T, spec), 1)
            cf, _, g_f = _timed(lambda T=T, o=osdf: o.grid(T, spec), args.repeat)
            t_me.append(ce)
            t_mf.append(cf)
            e = np.abs(g_f.astype(float) - g_e.astype(float))
            band = (np.abs(g_e) < spec.truncation_m) | (np.abs(g_f) < spec.truncation_m)
            mdiff.append((1e3 * float(e.max()), 1e3 * float(e[band].mean())))
        c_gr, w_gr = np.median([t[0] for t in t_gr]), np.median([t[1] for t in t_gr])
        c_gf, w_gf = np.median([t[0] for t in t_gf]), np.median([t[1] for t in t_gf])
        row = {"object": name, "n_points": int(len(obj)), "mirror_used":
               res_f.plane_normal is not None, "completion_identical": bool(same),
               "hull_faces": int(len(res_f.mesh_world.faces)),
               "cpu_ms": {"view": 1e3 * c_view, "completion_ref": 1e3 * c_cr,
                          "completion_fast": 1e3 * c_cf, "grid_ref": 1e3 * c_gr,
                          "grid_fast": 1e3 * c_gf},
               "wall_ms": {"view": 1e3 * w_view, "completion_ref": 1e3 * w_cr,
                           "completion_fast": 1e3 * w_cf, "grid_ref": 1e3 * w_gr,
                           "grid_fast": 1e3 * w_gf},
               "max_mm": max(d[0] for d in diffs), "mean_mm": float(np.mean([d[1] for d in diffs])),
               "sign_share": max(d[2] for d in diffs),
               "mesh_grid": {"cpu_ms_exact": 1e3 * float(np.median(t_me)),
                             "cpu_ms_fast": 1e3 * float(np.median(t_mf)),
                             "cpu_ms_build": 1e3 * c_build,
                             "max_mm": max(d[0] for d in mdiff),
                             "mean_mm": float(np.mean([d[1] for d in mdiff]))}}
        for k in ("cpu_ms", "wall_ms"):
            t = row[k]
            t["total_ref"] = t["view"] + t["completion_ref"] + t["grid_ref"]
            t["total_fast"] = t["view"] + t["completion_fast"] + t["grid_fast"]
        rows.append(row)
        t = row["cpu_ms"]
        print(f"{name:32s} {len(obj):5d} |         {t['view']:5.1f} | {t['completion_ref']:9.1f} "
              f"{t['completion_fast']:5.1f} | {t['grid_ref']:8.1f} {t['grid_fast']:5.1f} | "
              f"{t['total_ref']:9.1f} {t['total_fast']:5.1f} | {'yes' if same else 'NO ':4s} | "
              f"{row['max_mm']:5.2f} {row['mean_mm']:6.3f}    {row['sign_share']:7.5f} | mesh: "
              f"{row['mesh_grid']['cpu_ms_exact']:6.1f} {row['mesh_grid']['cpu_ms_fast']:5.1f} "
              f"{row['mesh_grid']['max_mm']:5.2f} {row['mesh_grid']['mean_mm']:6.3f}",
              flush=True)

    print(f"\n{len(rows)} objects x {args.grasps} poses; p50 / p90 over the objects (ms):")
    for clock in ("cpu_ms", "wall_ms"):
        for stage in ("completion", "grid", "total"):
            ref = np.array([r[clock][f"{stage}_ref"] for r in rows])
            fast = np.array([r[clock][f"{stage}_fast"] for r in rows])
            ratio = np.median(ref) / np.median(fast)
            print(f"  {clock[:-3]:4s} {stage:10s} reference p50 {np.median(ref):7.1f} p90 "
                  f"{np.percentile(ref, 90):7.1f} | fast p50 {np.median(fast):6.1f} p90 "
                  f"{np.percentile(fast, 90):6.1f} | ratio of p50 {ratio:5.1f}x")
        v = np.array([r[clock]["view"] for r in rows])
        print(f"  {clock[:-3]:4s} depth view (shared) p50 {np.median(v):.1f} p90 "
              f"{np.percentile(v, 90):.1f}")
    print(f"  completion identical (points, plane, fallback) in "
          f"{sum(r['completion_identical'] for r in rows)}/{len(rows)} views; grid |fast - "
          f"reference|: max {max(r['max_mm'] for r in rows):.3f} mm, mean over the band "
          f"{np.mean([r['mean_mm'] for r in rows]):.4f} mm (worst object "
          f"{max(r['mean_mm'] for r in rows):.4f} mm), sign differs in at most "
          f"{max(r['sign_share'] for r in rows):.5f} of the voxels")
    for group, sel in (("YCB", [r for r in rows if r["object"].startswith("ycb:")]),
                       ("procedural", [r for r in rows if not r["object"].startswith("ycb:")])):
        if not sel:
            continue
        ex = np.array([r["mesh_grid"]["cpu_ms_exact"] for r in sel])
        fa = np.array([r["mesh_grid"]["cpu_ms_fast"] for r in sel])
        print(f"  mesh grid ({group}, {len(sel)} objects): exact sdf_for_object p50 "
              f"{np.median(ex):.1f} p90 {np.percentile(ex, 90):.1f} ms | ObjectSdf.grid p50 "
              f"{np.median(fa):.2f} p90 {np.percentile(fa, 90):.2f} ms "
              f"({np.median(ex) / np.median(fa):.0f}x)"
              f" | build p50 {np.median([r['mesh_grid']['cpu_ms_build'] for r in sel]):.0f} ms |"
              f" max |diff| {max(r['mesh_grid']['max_mm'] for r in sel):.2f} mm, mean "
              f"{np.mean([r['mesh_grid']['mean_mm'] for r in sel]):.3f} mm")
    if args.json:
        from tmd_torque.atomic import atomic_write_text

        atomic_write_text(args.json, json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
