"""Benchmark of the observed SDF grid (paper Sec. IV-A): the reference, today's and the new path.

The observed grid is one synthetic depth view of the object resting upright on the table
(``perception.single_view``: seeded camera, 160 x 120, 40 deg), completed
(``completion.complete_shape``), and the SDF of the completed (convex) shape in the hand frame
at a grasp pose. Three paths run in this process, on the same views and poses:

- reference: ``CompletionConfig(scorer="kdtree")`` (one KD-tree query per candidate plane) and
  ``sdf_for_observed(method="reference")`` (``sdf_for_object``, the general mesh path);
- today (the previous fast path): ``render_point_cloud(rasterizer="numpy")``,
  ``scorer="buckets"`` (every candidate plane counted in full) and
  ``sdf_for_convex_object(voronoi=False)`` (the descent in every edge or vertex region);
- new (the defaults): the compiled rasteriser, ``scorer="lazy"`` (best-first over lower bounds,
  counting only what the plane choice reads) and the convex SDF with the feature walk.

Per object: the CPU time of each stage (depth view, masking, completion and its sub-stages,
one grid) for each path, whether the new path's view, completion and grid equal today's (same
depths; same completed points, plane, violation, fallback and hull; grids compared at
``--grasps`` random poses: the object's centre within +-2 cm of the grid centre, a uniformly
random rotation, seeded) as max / mean |new - today| over the voxels inside the truncation band
of either grid (mm) and the share of voxels whose sign differs, and the same against the
reference. Times: best of ``--repeat`` per object (the reference grid: one call), CPU time of
this process (``time.process_time``; one thread: OMP_NUM_THREADS=1 and numba single-threaded,
so it is the wall time on an idle core, and robust to other jobs on the machine) and wall
time; p50 / p90 over the objects. The first call of each compiled kernel (numba, cached on
disk) is made before timing.

Also the mesh grid (the true mesh, for the labels' exact observations): the exact path
``sdf_for_object`` against ``ObjectSdf`` (built once per object, resampled per pose) at the same
poses, and their max / mean difference.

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
    sdf_for_convex_object,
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


def _grid_diff(g_a: np.ndarray, g_b: np.ndarray, trunc: float) -> tuple[float, float, float]:
    """(max |a - b| mm, mean over the band of either mm, share of voxels of different sign)."""
    e = np.abs(g_a.astype(float) - g_b.astype(float))
    band = (np.abs(g_a) < trunc) | (np.abs(g_b) < trunc)
    return (1e3 * float(e.max()), 1e3 * float(e[band].mean()) if band.any() else 0.0,
            float(np.mean(np.sign(g_a) != np.sign(g_b))))


def _same_completion(a, b) -> bool:
    return bool(np.array_equal(a.points_world_m, b.points_world_m)
                and a.fallback_reason == b.fallback_reason and a.violation == b.violation
                and np.array_equal(a.mesh_world.vertices, b.mesh_world.vertices)
                and np.array_equal(a.mesh_world.faces, b.mesh_world.faces))


STAGES = ("view", "mask", "completion", "grid", "total")
SUB = ("visible_hull", "rays", "planes", "mesh")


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
    cfgs = {"ref": CompletionConfig(scorer="kdtree"), "today": CompletionConfig(scorer="buckets"),
            "new": CompletionConfig()}
    rasterizer = {"ref": "numpy", "today": "numpy", "new": "compiled"}
    rng = np.random.default_rng(0)
    rows = []
    warm = False
    print(f"{'object':30s} {'pts':>5s} | CPU ms, today / new: {'view':>10s} | "
          f"{'completion':>11s} | {'grid':>11s} | {'total':>12s} | same | new - today max mean"
          f" mm | new - ref max mean mm | mesh grid ms: exact fast, max mean mm")
    for name in specs:
        mesh = load_object(name).mesh
        cam, look = observed_view(mesh, name)
        cpu = {k: {} for k in cfgs}
        wall = {k: {} for k in cfgs}
        views = {}
        for path in ("today", "new"):
            def view_fn(mesh=mesh, cam=cam, look=look, r=rasterizer[path]):
                return render_point_cloud(mesh, cam, look, 160, 120, 40.0, table_z_m=0.0,
                                          rasterizer=r)
            if not warm:  # every path's compiled kernels' first call (numba loads its cache)
                v0 = view_fn()
                o0, f0 = v0.object_points_world_m, v0.points_world_m[v0.on_table]
                for cfg in cfgs.values():
                    m0 = complete_shape(o0, cam, free_points_world_m=f0, config=cfg).mesh_world
                sdf_for_observed(m0, np.eye(4), spec)
                sdf_for_convex_object(m0, np.eye(4), spec, voronoi=False)
                warm = path == "new"
            cpu[path]["view"], wall[path]["view"], views[path] = _timed(view_fn, args.repeat)
        cpu["ref"]["view"], wall["ref"]["view"] = cpu["today"]["view"], wall["today"]["view"]
        view = views["new"]
        same_view = bool(np.array_equal(views["today"].points_world_m, view.points_world_m)
                         and np.array_equal(views["today"].on_table, view.on_table))

        def mask(view=view):
            return view.object_points_world_m, view.points_world_m[view.on_table]

        c_m, w_m, (obj, free) = _timed(mask, args.repeat)
        for path in cfgs:
            cpu[path]["mask"], wall[path]["mask"] = c_m, w_m
        if len(obj) < cfgs["new"].min_points:
            print(f"{name:30s} {len(obj):5d} | too few visible points, skipped")
            continue
        res, sub = {}, {}
        for path, cfg in cfgs.items():
            best_sub = None

            def compl(cfg=cfg, obj=obj, free=free, cam=cam):
                t = {}
                r = complete_shape(obj, cam, free_points_world_m=free, config=cfg, timings=t)
                return r, t

            c, w, best = np.inf, np.inf, None
            for _ in range(args.repeat):
                c0, w0 = time.process_time(), time.perf_counter()
                out = compl()
                c1, w1 = time.process_time() - c0, time.perf_counter() - w0
                if c1 < c:
                    c, best_sub, best = c1, out[1], out[0]
                w = min(w, w1)
            cpu[path]["completion"], wall[path]["completion"] = c, w
            res[path], sub[path] = best, best_sub
        same_compl = _same_completion(res["today"], res["new"])
        poses = _poses(mesh, args.grasps, rng)
        grid_fns = {
            "ref": lambda T, m=res["ref"].mesh_world: sdf_for_observed(m, T, spec,
                                                                       method="reference"),
            "today": lambda T, m=res["today"].mesh_world: sdf_for_convex_object(
                m, T, spec, voronoi=False),
            "new": lambda T, m=res["new"].mesh_world: sdf_for_observed(m, T, spec)}
        t_grid = {k: [] for k in cfgs}
        d_today, d_ref = [], []
        for T in poses:
            grids = {}
            for path, fn in grid_fns.items():
                c, w, grids[path] = _timed(lambda fn=fn, T=T: fn(T),
                                           1 if path == "ref" else args.repeat)
                t_grid[path].append((c, w))
            d_today.append(_grid_diff(grids["new"], grids["today"], spec.truncation_m))
            d_ref.append(_grid_diff(grids["new"], grids["ref"], spec.truncation_m))
        for path in cfgs:
            cpu[path]["grid"] = float(np.median([t[0] for t in t_grid[path]]))
            wall[path]["grid"] = float(np.median([t[1] for t in t_grid[path]]))
            for clock in (cpu, wall):
                clock[path]["total"] = sum(clock[path][k] for k in STAGES[:-1])
        c_build, _, osdf = _timed(lambda mesh=mesh: ObjectSdf(mesh, spec), 1)
        t_me, t_mf, mdiff = [], [], []
        for T in poses:
            ce, _, g_e = _timed(lambda T=T, mesh=mesh: sdf_for_object(mesh, T, spec), 1)
            cf, _, g_f = _timed(lambda T=T, o=osdf: o.grid(T, spec), args.repeat)
            t_me.append(ce)
            t_mf.append(cf)
            mdiff.append(_grid_diff(g_f, g_e, spec.truncation_m)[:2])
        ms = {p: {k: 1e3 * v for k, v in cpu[p].items()} for p in cfgs}
        row = {"object": name, "n_points": int(len(obj)),
               "mirror_used": res["new"].plane_normal is not None,
               "fallback": res["new"].fallback_reason,
               "view_identical": same_view, "completion_identical": same_compl,
               "completion_identical_to_reference": _same_completion(res["ref"], res["new"]),
               "hull_faces": int(len(res["new"].mesh_world.faces)),
               "cpu_ms": ms,
               "wall_ms": {p: {k: 1e3 * v for k, v in wall[p].items()} for p in cfgs},
               "cpu_ms_new_completion_stages": {k: 1e3 * v for k, v in sub["new"].items()},
               "cpu_ms_today_completion_stages": {k: 1e3 * v for k, v in sub["today"].items()},
               "new_vs_today": {"max_mm": max(d[0] for d in d_today),
                                "mean_mm": float(np.mean([d[1] for d in d_today])),
                                "sign_share": max(d[2] for d in d_today)},
               "new_vs_reference": {"max_mm": max(d[0] for d in d_ref),
                                    "mean_mm": float(np.mean([d[1] for d in d_ref])),
                                    "sign_share": max(d[2] for d in d_ref)},
               "mesh_grid": {"cpu_ms_exact": 1e3 * float(np.median(t_me)),
                             "cpu_ms_fast": 1e3 * float(np.median(t_mf)),
                             "cpu_ms_build": 1e3 * c_build,
                             "max_mm": max(d[0] for d in mdiff),
                             "mean_mm": float(np.mean([d[1] for d in mdiff]))}}
        rows.append(row)
        t, n = ms["today"], ms["new"]
        same = same_view and same_compl and row["new_vs_today"]["max_mm"] == 0.0
        print(f"{name:30s} {len(obj):5d} | {'':20s} {t['view']:5.1f} {n['view']:4.1f} | "
              f"{t['completion']:5.1f} {n['completion']:5.1f} | {t['grid']:5.1f} "
              f"{n['grid']:5.1f} | {t['total']:6.1f} {n['total']:5.1f} | "
              f"{'yes' if same else 'NO ':4s} | {row['new_vs_today']['max_mm']:7.4f} "
              f"{row['new_vs_today']['mean_mm']:7.4f}      | "
              f"{row['new_vs_reference']['max_mm']:5.2f} {row['new_vs_reference']['mean_mm']:6.3f}"
              f"        | {row['mesh_grid']['cpu_ms_exact']:6.1f} "
              f"{row['mesh_grid']['cpu_ms_fast']:5.1f} {row['mesh_grid']['max_mm']:5.2f} "
              f"{row['mesh_grid']['mean_mm']:6.3f}", flush=True)

    print(f"\n{len(rows)} objects x {args.grasps} poses; p50 / p90 over the objects (ms); "
          f"ratio = today / new (and reference / new) of the p50s:")
    for clock in ("cpu_ms", "wall_ms"):
        for stage in ("view", "completion", "grid", "total"):
            p = {k: np.array([r[clock][k][stage] for r in rows]) for k in cfgs}
            med = {k: float(np.median(v)) for k, v in p.items()}
            print(f"  {clock[:-3]:4s} {stage:10s} reference p50 {med['ref']:7.1f} | today p50 "
                  f"{med['today']:6.1f} p90 {np.percentile(p['today'], 90):6.1f} | new p50 "
                  f"{med['new']:6.1f} p90 {np.percentile(p['new'], 90):6.1f} | today / new "
                  f"{med['today'] / med['new']:4.1f}x, reference / new "
                  f"{med['ref'] / med['new']:5.1f}x")
    print("  per-stage split of the new path (CPU ms, p50 over the objects; today's in "
          "parentheses):")
    split = [("depth view", lambda r, p: r["cpu_ms"][p]["view"]),
             ("masking (object / table points)", lambda r, p: r["cpu_ms"][p]["mask"])]
    for k in SUB:
        split.append((f"completion: {k}",
                      lambda r, p, k=k: r[f"cpu_ms_{p}_completion_stages"].get(k, 0.0)))
    split.append(("grid (SDF of the completed hull)", lambda r, p: r["cpu_ms"][p]["grid"]))
    split.append(("total", lambda r, p: r["cpu_ms"][p]["total"]))
    for label, fn in split:
        a = np.median([fn(r, "new") for r in rows])
        b = np.median([fn(r, "today") for r in rows])
        print(f"    {label:34s} {a:6.2f}  ({b:6.2f})")
    print(f"  new vs today: depths identical in {sum(r['view_identical'] for r in rows)}/"
          f"{len(rows)} views, completion identical (points, plane, violation, fallback, hull) "
          f"in {sum(r['completion_identical'] for r in rows)}/{len(rows)}; grid |new - today|: "
          f"max {max(r['new_vs_today']['max_mm'] for r in rows):.6f} mm, mean over the band "
          f"{np.mean([r['new_vs_today']['mean_mm'] for r in rows]):.6f} mm, sign differs in "
          f"at most {max(r['new_vs_today']['sign_share'] for r in rows):.5f} of the voxels")
    print(f"  new vs reference: completion identical in "
          f"{sum(r['completion_identical_to_reference'] for r in rows)}/{len(rows)}; grid "
          f"|new - reference|: max {max(r['new_vs_reference']['max_mm'] for r in rows):.3f} mm, "
          f"mean over the band {np.mean([r['new_vs_reference']['mean_mm'] for r in rows]):.4f} "
          f"mm (worst object {max(r['new_vs_reference']['mean_mm'] for r in rows):.4f} mm), "
          f"sign differs in at most "
          f"{max(r['new_vs_reference']['sign_share'] for r in rows):.5f} of the voxels")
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
