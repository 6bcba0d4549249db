"""Continuity of the ground-truth labels per object family: do the optimal torques jump when the
grasp moves by less than a real hand's sensing noise?

For every family (the household sequence ``hh-<k>`` of ``tmd_torque.data.split``: the first
``--objects-per-family`` indices of the family), through the data generator's own label path
(``tmd_torque.data.labels``):

1. the sampler (``grasps.sampler.sample_grasps``, ``--candidates`` candidates, the labels'
   contact threshold): its yield = grasps kept per object;
2. per kept grasp (up to ``--grasps-per-object``): ``sim.protocol.close_and_bound``, the step
   the label generator uses (the protocol's closing with pose noise seed j, the closed grasp's
   problem from ``grasps.problem.problem_from_grasp``, F_g^max by ``optimizer.fg_max``,
   the generator's seeds and settings); skipped when F_g^max < 0.1 N (the label path records no
   labels for it);
3. the base label tau_0 = ``solve`` at F_g = ``--load-fraction`` x F_g^max (0.5), then per draw
   d = 1..``--draws`` two perturbed labels at the same F_g:
     joints: q' = q + e, e ~ N(0, (0.2 deg)^2 I_12);
     pose:   the object moved relative to the hand by dp ~ N(0, (0.3 mm)^2 I_3) and a rotation
             of angle ~ N(0, (0.2 deg)^2) about a uniform random axis (p' = p + dp,
             R'_object_hand = R_d R_object_hand; gravity follows the object's -z);
   each re-solved from its own problem (contacts re-found), and
     r = |tau' - tau_0| / |tau_0|   (Euclidean norms over the 12 joints)
   for draws that stay optimal; a draw whose problem has no contacts or whose solve is not
   optimal counts as infeasible.

With ``--gap-window-mm W`` every closed grasp is also labelled by the continuous contact model
(``grasps.contacts``: every potential point within W mm with its gap, ``optimizer.model``
Eq. 3a; ``--gap-k``: its contact stiffness, N/m) on the same closed grasp: its own F_g^max
(``fg_max`` on the gapped problem, the same seeds), the base label at ``--load-fraction`` of
it and the same perturbation draws; the records get a ``gap`` entry beside the threshold
model's and the table a row per model.
With ``--joint-stiffness KP`` (N m/rad; the simulation's k_p is 5) that second model also
commands its torques through the joint impedance, tau_c = J^T f + K_p dq (``optimizer.model``
Eq. 2a); without ``--gap-window-mm`` it is then the threshold model + K_p. The second model's
records stay under the key ``gap`` (its name in the table: e.g. ``gap 3 mm + kp 5``).
With ``--displacement-bounds DQ_DEG DV_MM DW_DEG`` the second model's solutions must also lie in
the box (3b) of ``optimizer.model`` (|dq_j| <= DQ_DEG, |dv| <= DV_MM, |dw| <= DW_DEG per axis;
0 leaves a part free), for its F_g^max, base labels and draws.
``--warm-from-base`` (diagnostic): every perturbed draw of the second model is also started
from the base label's dq (``solve(..., initial_dq=[dq_0])``): if that makes the labels
continuous, the jumps come from the search's local optima, not from the model.
The solve time (CPU s) of every label is recorded (``solve_s``).

Reported per family: objects, grasps kept per object (yield: mean, min), share of kept grasps
skipped (F_g^max < 0.1 N), the median and q90 of r and the infeasible share, for each
perturbation, and the sampler's cost: usable grasps (kept and not skipped) and the sampler's
CPU time (this process, ``time.process_time``) per usable grasp, alone and with the label
generator's step 2 of every kept grasp (the closing and F_g^max a skipped grasp costs too); with
``--other-seed-offset K`` also the skip share when grasp j is closed with pose-noise seed j + K
(the evaluation's seeds are not the labels'). ``--no-continuity`` stops
after step 2 (yield, skip share and cost only; use ``--grasps-per-object 24`` to close every
kept grasp). Writes ``--out`` (JSON, rewritten atomically after every object; a rerun with the
same settings resumes from it) and ``--out-md`` (markdown table).

Yield only (``--no-continuity``): every kept grasp is closed by ``close_and_bound`` and no label
is solved; the table then gives per family the usable grasps per object (F_g^max >= 0.1 N), the
share of objects with >= ``--min-usable`` (8) usable grasps, the usable / closed grasps per
grasp type (``meta["grasp_type"]``) and the CPU s (sampling + closing) per usable grasp.
``--grasp-types`` sets the sampler's types (``power``, ``auto``, or names joined by ``+``).

    OMP_NUM_THREADS=1 python bench/bench_label_continuity.py --objects-per-family 2 \
        [--candidates 64] [--grasps-per-object 3] [--draws 4] [--families mug bowl ...]
"""

from __future__ import annotations

import argparse
import ast
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.atomic import atomic_write_text
from tmd_torque.data import split as sp
from tmd_torque.data.labels import LabelConfig, object_seed
from tmd_torque.grasps.format import grasp_from_dict, save_grasps
from tmd_torque.grasps.problem import problem_from_grasp
from tmd_torque.grasps.sampler import CHECK_OUTCOMES, SamplerConfig, sample_grasp_set
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.objects.household import HOUSEHOLD_FAMILIES
from tmd_torque.optimizer.fg_max import fg_max
from tmd_torque.optimizer.model import DisplacementBounds, gravity_wrench
from tmd_torque.optimizer.solver import solve
from tmd_torque.sim.protocol import close_and_bound
from tmd_torque.sim.scene import build_scene
from tmd_torque.sim.settings import SimSettings

JOINT_SIGMA_RAD = np.deg2rad(0.2)
POS_SIGMA_M = 0.3e-3
ROT_SIGMA_RAD = np.deg2rad(0.2)
MAX_INDEX_SCAN = 5000


def family_objects(family: str, n: int) -> list[sp.ObjectEntry]:
    out = []
    for k in range(MAX_INDEX_SCAN):
        e = sp.household_entry(k)
        if e.family == family:
            out.append(e)
            if len(out) == n:
                return out
    raise ValueError(f"fewer than {n} objects of family {family!r} among the first "
                     f"{MAX_INDEX_SCAN} household indices")


def perturb_joints(grasp, rng):
    return replace(grasp, q_rad=grasp.q_rad + rng.normal(0.0, JOINT_SIGMA_RAD, 12))


def perturb_pose(grasp, rng):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r_d = Rotation.from_rotvec(axis * rng.normal(0.0, ROT_SIGMA_RAD))
    r = r_d * Rotation.from_quat(grasp.quat_xyzw_object_hand)
    return replace(grasp, p_object_hand_m=grasp.p_object_hand_m + rng.normal(0.0, POS_SIGMA_M, 3),
                   quat_xyzw_object_hand=r.as_quat())


def relabel(grasp, obj, kin, threshold, f_g, rng, gap_window_m=None, times=None, k=None,
            kp=None, initial_dq=(), bounds=None):
    """(solution or None, n_contacts) of a grasp at F_g through the label path's problem and
    solve (``gap_window_m``: the continuous contact model; ``kp``: joint stiffness, N m/rad;
    ``initial_dq``: extra starts; ``bounds``: the box (3b)); the solve's CPU time goes to
    ``times``."""
    try:
        kw = {} if k is None else {"k_n_per_m": k}
        problem, g_dir = problem_from_grasp(grasp, obj, kin, threshold_m=threshold,
                                            gap_window_m=gap_window_m,
                                            joint_stiffness_nm_per_rad=kp,
                                            displacement_bounds=bounds, **kw)
    except ValueError:
        return None, 0
    if problem.n_contacts == 0:
        return None, 0
    t = time.process_time()
    sol = solve(problem, gravity_wrench(float(f_g), g_dir), rng, initial_dq=initial_dq)
    if times is not None:
        times.append(time.process_time() - t)
    return (sol if sol.status == "optimal" else None), problem.n_contacts


def label_draws(gc, obj, kin, cfg, args, oseed, j, f_g, gap_window_m, second=False) -> dict:
    """Base label and perturbation draws of one closed grasp at F_g under one contact model
    (``second``: the second model of ``--gap-window-mm`` / ``--joint-stiffness``)."""
    times: list[float] = []
    rng = np.random.default_rng([args.seed, oseed, 7, j])
    k = args.gap_k if second else None
    kp = args.joint_stiffness if second else None
    bounds = bounds_arg(args) if second else None
    sol0, n0 = relabel(gc, obj, kin, cfg.contact_threshold_m, f_g, rng, gap_window_m, times, k,
                       kp, bounds=bounds)
    g = {"n_contacts_base": n0}
    if sol0 is None:
        g["status"] = "base infeasible"
        g["solve_s"] = times
        return g
    tau0 = np.asarray(sol0.tau_nm, float)
    g["status"] = "ok"
    g["tau0_norm_nm"] = round(float(np.linalg.norm(tau0)), 5)
    warm = second and args.warm_from_base
    for kind, fn in (("joints", perturb_joints), ("pose", perturb_pose)):
        rel, infeasible, counts, rel_warm, inf_warm = [], 0, [], [], 0
        for d in range(args.draws):
            prng = np.random.default_rng([args.seed, oseed, 8, j, d, kind == "pose"])
            gp = fn(gc, prng)
            sol, n_c = relabel(gp, obj, kin, cfg.contact_threshold_m, f_g,
                               np.random.default_rng([args.seed, oseed, 9, j, d]),
                               gap_window_m, times, k, kp, bounds=bounds)
            counts.append(n_c)
            if sol is None:
                infeasible += 1
            else:
                rel.append(float(np.linalg.norm(sol.tau_nm - tau0) / np.linalg.norm(tau0)))
            if warm:
                sol_w, _ = relabel(gp, obj, kin, cfg.contact_threshold_m, f_g,
                                   np.random.default_rng([args.seed, oseed, 9, j, d]),
                                   gap_window_m, None, k, kp, initial_dq=[sol0.dq],
                                   bounds=bounds)
                if sol_w is None:
                    inf_warm += 1
                else:
                    rel_warm.append(float(np.linalg.norm(sol_w.tau_nm - tau0)
                                          / np.linalg.norm(tau0)))
        g[kind] = {"rel": [round(v, 5) for v in rel], "infeasible": infeasible,
                   "n_contacts": counts}
        if warm:
            g[kind + "_warm"] = {"rel": [round(v, 5) for v in rel_warm],
                                 "infeasible": inf_warm}
    g["solve_s"] = [round(v, 4) for v in times]
    return g


def grasp_types_arg(text: str):
    """``--grasp-types``: "auto" or names joined by "+" (e.g. "power", "precision+tripod")."""
    return "auto" if text == "auto" else tuple(text.split("+"))


def _options(pairs, what: str) -> dict:
    """``KEY=VALUE`` pairs (VALUE a Python literal) as a dict; a clear error otherwise."""
    out = {}
    for p in pairs or ():
        key, sep, val = p.partition("=")
        if not sep:
            raise ValueError(f"{what} option {p!r} is not KEY=VALUE")
        try:
            out[key] = ast.literal_eval(val)
        except (ValueError, SyntaxError):
            out[key] = val
        if isinstance(out[key], list):
            out[key] = tuple(out[key])
    return out


def sim_settings_arg(args) -> SimSettings:
    """The protocol's ``SimSettings`` with the ``--sim KEY=VALUE`` overrides."""
    return SimSettings(**_options(getattr(args, "sim", None), "--sim"))


def sampler_config_arg(args, threshold_m: float, settings: SimSettings) -> SamplerConfig:
    """The sampler's config: the labels' threshold, ``--grasp-types``, ``--sampler KEY=VALUE``
    and the protocol settings of its holding check (those the bench closes with)."""
    extra = _options(getattr(args, "sampler", None), "--sampler")
    return SamplerConfig(contact_threshold_m=threshold_m,
                         grasp_types=grasp_types_arg(args.grasp_types),
                         sim_settings=None if settings == SimSettings() else settings, **extra)


def bench_object(entry, args, kin) -> dict:
    cfg = LabelConfig(seed=args.seed, n_candidates=args.candidates)
    t0 = time.perf_counter()
    if getattr(args, "stable_rest", False):  # the loader's eq. (R1): the stable resting pose
        entry = replace(entry, spec=entry.spec + ";rest=1")
    obj = load_object(entry.spec)
    t_load = time.perf_counter() - t0
    oseed = object_seed(entry.object_id)
    t = time.perf_counter()
    c0 = time.process_time()
    settings = sim_settings_arg(args)
    grasps, report = sample_grasp_set(
        obj, np.random.default_rng([cfg.seed, oseed, 0]), cfg.n_candidates, kin=kin,
        config=sampler_config_arg(args, cfg.contact_threshold_m, settings))
    t_sample, cpu_sample = time.perf_counter() - t, time.process_time() - c0
    rec = {"object_id": entry.object_id, "spec": entry.spec, "family": entry.family,
           "collision": obj.meta.get("collision"), "n_pieces": len(obj.collision_meshes),
           "load_s": round(t_load, 2), "sampling_s": round(t_sample, 2),
           "sampling_cpu_s": round(cpu_sample, 2),
           "n_kept": len(grasps), "grasps": [], "closing_cpu_s": 0.0,
           "extents_m": [round(float(v), 5) for v in sorted(obj.extents_m)],
           "candidates_by_type": report.candidates_by_type,
           "checks_by_type": report.checks_by_type}
    if getattr(args, "save_grasps", None) is not None:
        # for --save-grasps (sim evaluate --grasps FILE): the kept grasps with their object
        for g in grasps:
            g.meta.update(object_id=entry.object_id, family=entry.family, split=entry.split)
        rec["kept_grasps"] = [g.to_dict() for g in grasps]
    n_close = len(grasps) if args.no_continuity else args.grasps_per_object
    scene = build_scene(obj, settings) if grasps else None
    for j, grasp in enumerate(grasps[:n_close]):
        g = {"group": int(grasp.group), "grasp_type": grasp.meta.get("grasp_type", "power")}
        try:
            # the label generator's step (data/labels.py): close in the protocol, problem of the
            # closed grasp, F_g^max, with the generator's seeds and settings
            c_close = time.process_time()
            bg = close_and_bound(
                grasp, obj, seed=j, settings=settings, scene=scene, kin=kin,
                threshold_m=cfg.contact_threshold_m,
                fg_max_rng=np.random.default_rng([cfg.seed, oseed, 1, j]),
                f_g_rng=np.random.default_rng([cfg.seed, oseed, 2, j]),
                n_loads=cfg.labels_per_grasp, f_g_min_n=cfg.f_g_min_n, f_g_cap_n=cfg.f_g_cap_n,
                fg_max_rtol=cfg.fg_max_rtol, fg_max_solves=cfg.fg_max_solves,
                fg_max_time_s=cfg.grasp_budget_s)
            rec["closing_cpu_s"] += time.process_time() - c_close
            gc, problem, fm = bg.closed.grasp_closed(), bg.problem, bg.fg_max
        except (ValueError, RuntimeError, np.linalg.LinAlgError) as exc:
            g["status"] = f"error: {type(exc).__name__}: {exc}"[:160]
            rec["grasps"].append(g)
            continue
        f_max = float(fm.f_g_max_n)
        f_max = min(f_max, cfg.f_g_cap_n) if np.isfinite(f_max) else cfg.f_g_cap_n
        g.update(f_g_max_n=round(f_max, 3), n_contacts=int(problem.n_contacts))
        if args.other_seed_offset is not None:
            # the evaluation closes grasp i with pose-noise seed (seed + i), not the label
            # generator's j: the same grasp closed with another seed
            try:
                bo = close_and_bound(
                    grasp, obj, seed=j + args.other_seed_offset, settings=settings,
                    scene=scene, kin=kin, threshold_m=cfg.contact_threshold_m,
                    fg_max_rng=np.random.default_rng([cfg.seed, oseed, 1, j]),
                    f_g_rng=np.random.default_rng([cfg.seed, oseed, 2, j]),
                    f_g_min_n=cfg.f_g_min_n, f_g_cap_n=cfg.f_g_cap_n,
                    fg_max_rtol=cfg.fg_max_rtol, fg_max_solves=cfg.fg_max_solves,
                    fg_max_time_s=cfg.grasp_budget_s)
                g["other_seed_skipped"] = not bo.f_g_max_n >= cfg.f_g_min_n
            except (ValueError, RuntimeError, np.linalg.LinAlgError):
                g["other_seed_skipped"] = True
        if (args.gap_window_mm is not None or args.joint_stiffness is not None
                or args.displacement_bounds is not None):
            # the second model on the same closed grasp: its own F_g^max (same seeds)
            w_m = None if args.gap_window_mm is None else 1e-3 * args.gap_window_mm
            kw = {} if args.gap_k is None else {"k_n_per_m": args.gap_k}
            pg, g_dir = problem_from_grasp(gc, obj, kin, threshold_m=cfg.contact_threshold_m,
                                           gap_window_m=w_m,
                                           joint_stiffness_nm_per_rad=args.joint_stiffness,
                                           displacement_bounds=bounds_arg(args), **kw)
            t = time.process_time()
            fmg = fg_max(pg, g_dir, np.random.default_rng([cfg.seed, oseed, 1, j]),
                         max_solves=cfg.fg_max_solves, rtol=cfg.fg_max_rtol,
                         max_time_s=cfg.grasp_budget_s)
            fg_s = time.process_time() - t
            fmax_g = float(fmg.f_g_max_n)
            fmax_g = min(fmax_g, cfg.f_g_cap_n) if np.isfinite(fmax_g) else cfg.f_g_cap_n
            gg = {"f_g_max_n": round(fmax_g, 3), "n_contacts": int(pg.n_contacts),
                  "fg_max_s": round(fg_s, 3)}
            if fmax_g >= cfg.f_g_min_n and args.no_continuity:
                gg["status"] = "usable"
            elif fmax_g >= cfg.f_g_min_n:
                gg.update(label_draws(gc, obj, kin, cfg, args, oseed, j,
                                      args.load_fraction * fmax_g, w_m, second=True))
            else:
                gg["status"] = "skipped"
            g["gap"] = gg
        if not f_max >= cfg.f_g_min_n:
            g["status"] = "skipped"
            rec["grasps"].append(g)
            continue
        if args.no_continuity:
            g["status"] = "usable"
            rec["grasps"].append(g)
            continue
        g.update(label_draws(gc, obj, kin, cfg, args, oseed, j, args.load_fraction * f_max,
                             None))
        rec["grasps"].append(g)
    rec["total_s"] = round(time.perf_counter() - t0, 2)
    rec["cpu_s"] = round(time.process_time() - c0, 2)
    return rec


def second_model_name(args) -> str:
    """The table's name of the second model (``--gap-window-mm``, ``--joint-stiffness``)."""
    parts = []
    if args.gap_window_mm is not None:
        parts.append(f"gap {args.gap_window_mm:g} mm")
    else:
        parts.append("threshold")
    if getattr(args, "gap_k", None) is not None:
        parts.append(f"k {args.gap_k:g}")
    if getattr(args, "joint_stiffness", None) is not None:
        parts.append(f"+ kp {args.joint_stiffness:g}")
    if getattr(args, "displacement_bounds", None) is not None:
        dq, dv, dw = args.displacement_bounds
        parts.append(f"box dq {dq:g} deg dv {dv:g} mm dw {dw:g} deg")
    return " ".join(parts)


def bounds_arg(args):
    """The box (3b) of ``--displacement-bounds`` (deg, mm, deg; 0: free) or None."""
    if getattr(args, "displacement_bounds", None) is None:
        return None
    dq, dv, dw = args.displacement_bounds
    return DisplacementBounds(np.radians(dq) if dq > 0 else None, 1e-3 * dv if dv > 0 else None,
                              np.radians(dw) if dw > 0 else None)


def summarise(records: list[dict], families: list[str], model: str = "threshold",
              min_usable: int = 8, name: str | None = None) -> list[dict]:
    """Rows per family; ``model`` 'gap': the second model's entries of the grasps (``name``:
    its name in the table); ``min_usable``: the share column's count of usable grasps per
    object."""
    rows = []
    for fam in families:
        recs = [r for r in records if r["family"] == fam or fam == POOLED]
        if not recs:
            continue
        kept = [r["n_kept"] for r in recs]
        gs = [g for r in recs for g in r["grasps"]]
        if model == "gap":
            gs = [g["gap"] for g in gs if "gap" in g]
        closed = [g for g in gs if "f_g_max_n" in g]
        usable = len(closed) - sum(g.get("status") == "skipped" for g in closed)
        row = {"family": fam, "new": fam in HOUSEHOLD_FAMILIES and fam != POOLED,
               "objects": len(recs),
               "collision": sorted({str(r["collision"]) for r in recs}),
               "yield_mean": float(np.mean(kept)), "yield_min": int(min(kept)),
               "grasps": len(gs), "skipped": sum(g.get("status") == "skipped" for g in gs),
               "errors": sum(str(g.get("status", "")).startswith("error") for g in gs),
               "skip_share": (sum(g.get("status") == "skipped" for g in closed) / len(closed)
                              if closed else float("nan")),
               "s_per_object": float(np.mean([r["total_s"] for r in recs])),
               "usable": usable,
               "other_seed_skip_share": (
                   sum(g["other_seed_skipped"] for g in closed) / len(closed)
                   if closed and all("other_seed_skipped" in g for g in closed)
                   else float("nan")),
               "sampling_cpu_s_per_usable": (
                   sum(r.get("sampling_cpu_s", float("nan")) for r in recs) / usable
                   if usable else float("nan")),
               # sampling + the label generator's closing and F_g^max of every kept grasp
               "pipeline_cpu_s_per_usable": (
                   sum(r.get("sampling_cpu_s", float("nan")) + r.get("closing_cpu_s", float("nan"))
                       for r in recs) / usable if usable else float("nan")),
               "model": name or model,
               "solve_s_median": float(np.median(st)) if (st := [
                   v for g in gs for v in g.get("solve_s", [])]) else float("nan"),
               "solve_s_q90": float(np.percentile(st, 90)) if st else float("nan"),
               "n_contacts_median": float(np.median(nc)) if (nc := [
                   g["n_contacts"] for g in gs if "n_contacts" in g]) else float("nan")}
        ok = ("usable", "ok", "base infeasible")
        usable = [sum(g.get("status") in ok for g in (
            [x["gap"] for x in r["grasps"] if "gap" in x] if model == "gap" else r["grasps"]))
            for r in recs]
        # the share of objects with >= min_usable usable grasps: exact only when every kept
        # grasp was closed (--no-continuity), else a lower bound
        row["usable_share_exact"] = all(len(r["grasps"]) == r["n_kept"] for r in recs)
        row["usable_mean"] = float(np.mean(usable))
        row["usable_min"] = int(min(usable))
        row["min_usable_share"] = float(np.mean([u >= min_usable for u in usable]))
        # issue 21's goal counts objects of largest extent 4-25 cm and smallest >= 5 mm
        elig = [u for r, u in zip(recs, usable, strict=True) if goal_eligible(r)]
        row["eligible_objects"] = len(elig)
        row["eligible_min_usable"] = int(sum(u >= min_usable for u in elig))
        row["cpu_s_per_usable"] = (float(sum(r.get("cpu_s", np.nan) for r in recs)
                                         / sum(usable)) if sum(usable) else float("nan"))
        types: dict[str, list[int]] = {}
        for r in recs:
            for x in r["grasps"]:
                y = x.get("gap", {}) if model == "gap" else x
                if model == "gap" and "gap" not in x:
                    continue
                t = types.setdefault(x.get("grasp_type", "power"), [0, 0])
                t[0] += 1
                t[1] += y.get("status") in ok
        row["grasps_per_type"] = {k: {"closed": v[0], "usable": v[1]} for k, v in types.items()}
        row["funnel"] = funnel(recs)
        for kind in ("joints", "pose", "joints_warm", "pose_warm"):
            if kind.endswith("_warm") and not any(kind in g for g in gs):
                continue
            rel = [v for g in gs if kind in g for v in g[kind]["rel"]]
            inf = sum(g[kind]["infeasible"] for g in gs if kind in g)
            n = len(rel) + inf
            row[kind] = {"draws": n,
                         "median": float(np.median(rel)) if rel else float("nan"),
                         "q90": float(np.percentile(rel, 90)) if rel else float("nan"),
                         "infeasible_share": inf / n if n else float("nan")}
        rows.append(row)
    return rows


def goal_eligible(rec: dict) -> bool | None:
    """Is the object in the yield goal's range (largest extent 4-25 cm, smallest >= 5 mm)?
    None for records without extents."""
    e = rec.get("extents_m")
    if e is None:
        return None
    return bool(0.04 <= max(e) <= 0.25 and min(e) >= 0.005)


#: the funnel's columns: sample_candidates' counts, then the holding checks' outcomes
FUNNEL_CANDIDATES = ("drawn", "no_aim", "no_pinch", "no_clear_roll", "no_standoff", "no_opposition",
                     "kept")
FUNNEL_CHECKS = ("not_checked", *CHECK_OUTCOMES)


def funnel(recs: list[dict]) -> dict:
    """Per grasp type, the sums over the objects of where the candidates ended: drawn, rejected
    before the closing check (no aim / no pinch / no approach stop / no opposition in the
    sampler's proposal closing), kept, never checked (their group filled first) and each
    holding-check outcome (``sampler.CHECK_OUTCOMES``)."""
    out: dict[str, dict[str, int]] = {}
    for r in recs:
        for src in ("candidates_by_type", "checks_by_type"):
            for t, counts in r.get(src, {}).items():
                acc = out.setdefault(t, {})
                for k, v in counts.items():
                    acc[k] = acc.get(k, 0) + int(v)
    return out


def funnel_markdown(rows: list[dict]) -> list[str]:
    cols = (*FUNNEL_CANDIDATES, *FUNNEL_CHECKS)
    lines = ["", "Where the candidates end (sums over the family's objects; before the closing "
             "check: no_aim, no_pinch, no_standoff, no_opposition; kept = candidates of the "
             "selection; then not_checked (group full) and the protocol check's outcomes):", "",
             "| family | type | " + " | ".join(cols) + " |",
             "|---|---|" + "---|" * len(cols)]
    for r in rows:
        for t, c in sorted(r.get("funnel", {}).items()):
            lines.append(f"| {r['family']} | {t} | "
                         + " | ".join(str(c.get(k, "-")) for k in cols) + " |")
    return lines


#: the family name of the rows pooled over every record
POOLED = "all"


def all_rows(records: list[dict], families: list[str], args) -> list[dict]:
    """The threshold model's rows, then (with ``--gap-window-mm`` or ``--joint-stiffness``) the
    second model's; each model's last row (family ``all``) pools every family."""
    n = getattr(args, "min_usable", 8)
    families = list(families) + ([POOLED] if len(families) > 1 else [])
    rows = summarise(records, families, min_usable=n)
    if args.gap_window_mm is not None or getattr(args, "joint_stiffness", None) is not None:
        rows += summarise(records, families, "gap", min_usable=n, name=second_model_name(args))
    return rows


def markdown(rows: list[dict], args) -> str:
    def pct(v):
        return "n/a" if not np.isfinite(v) else f"{100 * v:.1f}"

    if getattr(args, "no_continuity", False):
        lines = [
            f"Settings: {args.objects_per_family} objects per family (household sequence), "
            f"{args.candidates} sampler candidates, grasp types {args.grasp_types}; every kept "
            "grasp closed by the protocol (close_and_bound); usable = F_g^max >= 0.1 N.",
            "",
            f"| family | model | objects | kept/object (mean, min) | usable/object (mean, min) "
            f"| objects with >= {args.min_usable} usable | skipped | usable per type "
            "| CPU s per usable grasp | sampling CPU s / usable | skipped, other seed "
            "| s/object |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            per_type = ", ".join(f"{k} {v['usable']}/{v['closed']}"
                                 for k, v in sorted(r["grasps_per_type"].items())) or "-"
            cpu, sc = r["cpu_s_per_usable"], r["sampling_cpu_s_per_usable"]
            lines.append(
                f"| {r['family']} | {r.get('model', 'threshold')} | {r['objects']} | "
                f"{r['yield_mean']:.1f}, {r['yield_min']} | "
                f"{r['usable_mean']:.1f}, {r['usable_min']} | {pct(r['min_usable_share'])} % | "
                f"{r['skipped']} ({pct(r['skip_share'])} %) | {per_type} | "
                f"{'n/a' if not np.isfinite(cpu) else f'{cpu:.1f}'} | "
                f"{'n/a' if not np.isfinite(sc) else f'{sc:.2f}'} | "
                f"{pct(r['other_seed_skip_share'])} % | "
                f"{r['s_per_object']:.0f} |")
        thr = [r for r in rows if r.get("model", "threshold") == "threshold"]
        n_el = sum(r.get("eligible_objects", 0) for r in thr if r["family"] != POOLED)
        n_ok = sum(r.get("eligible_min_usable", 0) for r in thr if r["family"] != POOLED)
        lines += ["", f"Goal range (largest extent 4-25 cm, smallest >= 5 mm): {n_ok} of {n_el} "
                  f"objects with >= {args.min_usable} usable grasps"
                  + (f" ({100 * n_ok / n_el:.0f} %)." if n_el else ".")]
        lines += funnel_markdown(thr)
        return "\n".join(lines) + "\n"

    lines = [
        f"Settings: {args.objects_per_family} objects per family (household sequence), "
        f"{args.candidates} sampler candidates, up to {args.grasps_per_object} grasps per object, "
        f"{args.draws} draws per perturbation, F_g = {args.load_fraction} F_g^max; joints "
        "N(0, 0.2 deg), pose N(0, 0.3 mm) + N(0, 0.2 deg). r = |tau' - tau| / |tau| (%).",
        "",
        "| family | model | new | objects | kept/object (mean, min) | grasps "
        "| skipped (F_g^max < 0.1 N) "
        "| joints: r median | r q90 | infeasible | pose: r median | r q90 | infeasible "
        "| contacts (median) | solve CPU s (median, q90) | s/object "
        "| usable | sampling CPU s/usable | + closing CPU s/usable | skipped, other seed |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        j, p = r["joints"], r["pose"]
        lines.append(
            f"| {r['family']} | {r.get('model', 'threshold')} | {'yes' if r['new'] else ''} | "
            f"{r['objects']} | "
            f"{r['yield_mean']:.1f}, {r['yield_min']} | {r['grasps']} | "
            f"{r['skipped']} ({pct(r['skip_share'])} %) | {pct(j['median'])} | {pct(j['q90'])} | "
            f"{pct(j['infeasible_share'])} % of {j['draws']} | {pct(p['median'])} | "
            f"{pct(p['q90'])} | {pct(p['infeasible_share'])} % of {p['draws']} | "
            f"{r['n_contacts_median']:.0f} | {r['solve_s_median']:.2f}, {r['solve_s_q90']:.2f} | "
            f"{r['s_per_object']:.0f} | {r['usable']} | {r['sampling_cpu_s_per_usable']:.2f} | "
            f"{r['pipeline_cpu_s_per_usable']:.2f} | "
            f"{pct(r['other_seed_skip_share'])} % |")
    warm = [r for r in rows if "joints_warm" in r]
    if warm:
        lines += ["", "Started also from the base label's dq (``--warm-from-base``):", "",
                  "| family | model | joints: r median | r q90 | infeasible | pose: r median "
                  "| r q90 | infeasible |", "|---|---|---|---|---|---|---|---|"]
        for r in warm:
            j, p = r["joints_warm"], r["pose_warm"]
            lines.append(
                f"| {r['family']} | {r['model']} | {pct(j['median'])} | {pct(j['q90'])} | "
                f"{pct(j['infeasible_share'])} % of {j['draws']} | {pct(p['median'])} | "
                f"{pct(p['q90'])} | {pct(p['infeasible_share'])} % of {p['draws']} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects-per-family", type=int, default=2)
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--grasps-per-object", type=int, default=3)
    ap.add_argument("--draws", type=int, default=4)
    ap.add_argument("--load-fraction", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gap-window-mm", type=float, default=None,
                    help="also label with the continuous contact model (gap window, mm; e.g. 3)")
    ap.add_argument("--gap-k", type=float, default=None,
                    help="contact stiffness (N/m) of the continuous model (default 1000)")
    ap.add_argument("--joint-stiffness", type=float, default=None,
                    help="the second model commands tau_c = J^T f + k_p dq (N m/rad; the "
                         "simulation's k_p is 5); without --gap-window-mm: threshold + k_p")
    ap.add_argument("--displacement-bounds", type=float, nargs=3, default=None,
                    metavar=("DQ_DEG", "DV_MM", "DW_DEG"),
                    help="the second model's box (3b): |dq_j| <= DQ_DEG, |dv| <= DV_MM, "
                         "|dw| <= DW_DEG per axis (0: that part free)")
    ap.add_argument("--warm-from-base", action="store_true",
                    help="diagnostic: also start the second model's perturbed draws from the "
                         "base label's dq")
    ap.add_argument("--families", nargs="*", default=None,
                    help="default: every family of the household sequence")
    ap.add_argument("--no-continuity", action="store_true",
                    help="yield only: close every kept grasp, skip the perturbation part")
    ap.add_argument("--other-seed-offset", type=int, default=None,
                    help="also close each kept grasp j with pose-noise seed j + this (as the "
                         "evaluation's seeds differ from the labels'); reports its skip share")
    ap.add_argument("--min-usable", type=int, default=8,
                    help="the share column: objects with at least this many usable grasps")
    ap.add_argument("--grasp-types", default="power",
                    help='sampler grasp types: "auto" or names joined by "+" (default power)')
    ap.add_argument("--sampler", nargs="*", default=None, metavar="KEY=VALUE",
                    help="SamplerConfig overrides (Python literals), e.g. pinch_partner=True")
    ap.add_argument("--sim", nargs="*", default=None, metavar="KEY=VALUE",
                    help="SimSettings overrides of the protocol (sampler check and closing)")
    ap.add_argument("--stable-rest", action="store_true",
                    help="load every object with the spec option rest=1 (its most stable "
                         "resting pose, tmd_torque.objects.loader eq. R1)")
    ap.add_argument("--save-grasps", type=Path, default=None,
                    help="also write every kept grasp (with its object_id, family, split) to "
                         "this grasp file, for sim evaluate --grasps FILE")
    ap.add_argument("--out", type=Path, default=Path("bench/data/label_continuity.json"))
    ap.add_argument("--out-md", type=Path, default=Path("bench/data/label_continuity.md"))
    args = ap.parse_args(argv)
    families = args.families or list(sp._families_v2())
    unknown = set(families) - set(sp._families_v2())
    if unknown:
        ap.error(f"unknown families {sorted(unknown)}")
    if args.objects_per_family < 1 or args.draws < 1 or not 0 < args.load_fraction <= 1:
        ap.error("need --objects-per-family >= 1, --draws >= 1, 0 < --load-fraction <= 1")
    try:
        sampler_config_arg(args, 0.00025, sim_settings_arg(args))
    except (ValueError, TypeError) as exc:
        ap.error(str(exc))
    settings = {k: getattr(args, k) for k in ("candidates", "grasps_per_object", "draws",
                                              "load_fraction", "seed")}
    if args.no_continuity or args.grasp_types != "power":
        settings.update(no_continuity=args.no_continuity, grasp_types=args.grasp_types)
    if args.gap_window_mm is not None:
        settings["gap_window_mm"] = args.gap_window_mm
        if args.gap_k is not None:
            settings["gap_k"] = args.gap_k
    if args.joint_stiffness is not None:
        if not (np.isfinite(args.joint_stiffness) and args.joint_stiffness > 0):
            ap.error("--joint-stiffness must be finite and > 0 (N m/rad)")
        settings["joint_stiffness"] = args.joint_stiffness
    if args.displacement_bounds is not None:
        if not all(np.isfinite(v) and v >= 0 for v in args.displacement_bounds) or not any(
                v > 0 for v in args.displacement_bounds):
            ap.error("--displacement-bounds must be finite, >= 0 and not all 0")
        settings["displacement_bounds"] = list(args.displacement_bounds)
    if args.warm_from_base:
        settings["warm_from_base"] = True
    if args.other_seed_offset is not None:
        settings["other_seed_offset"] = args.other_seed_offset
    if args.stable_rest:
        settings["stable_rest"] = True
    if args.save_grasps is not None:
        settings["save_grasps"] = True  # resume only from records that hold their grasps
    for k in ("sampler", "sim"):
        if getattr(args, k):
            settings[k] = sorted(getattr(args, k))
    records: list[dict] = []
    if args.out.is_file():
        old = json.loads(args.out.read_text())
        if old.get("settings") == settings:
            records = old["objects"]
    done = {r["object_id"] for r in records}
    kin = HandKinematics()
    for fam in families:
        for e in family_objects(fam, args.objects_per_family):
            if e.object_id in done:
                continue
            rec = bench_object(e, args, kin)
            records.append(rec)
            print(f"{fam:12s} {e.object_id:10s} kept {rec['n_kept']:2d} "
                  f"{[g.get('status') for g in rec['grasps']]} {rec['total_s']:.0f} s", flush=True)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_text(args.out, json.dumps(
                {"settings": settings, "objects": records,
                 "families": all_rows(records, families, args)}, indent=1))
    rows = all_rows(records, families, args)
    atomic_write_text(args.out, json.dumps({"settings": settings, "objects": records,
                                            "families": rows}, indent=1))
    md = markdown(rows, args)
    atomic_write_text(args.out_md, md)
    if args.save_grasps is not None:
        kept = [grasp_from_dict(d) for r in records for d in r["kept_grasps"]]
        save_grasps(args.save_grasps, kept)
        print(f"wrote {len(kept)} grasps to {args.save_grasps}")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
