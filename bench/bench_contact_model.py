"""Which planned contact model makes the optimizer's torques hold in the simulation (issue 8
item 1): paired runs of contact-model variants on the same closed grasps and the same F_g.

Per grasp (round-robin over the objects of ``--grasps``, default the benchmark set
``bench/data/grasp_set_v1.json``): the protocol closes the hand once (``GraspSimulation.close``,
``SimSettings()``); F_g ~ U(0.1 N, min(20 N, F_g^max)) with F_g^max of the DEFAULT contact model
(seed [seed, index]); grasps with F_g^max < 0.1 N are skipped. Each variant builds the planned
problem of the closed grasp (``closed.grasp_closed()``: q_closed and the actual hand pose) with
its contact threshold, accepted penetration, friction factor and stiffness (or MuJoCo's own
contacts, ``contacts=mujoco``), solves Eq. (6) at that F_g (``solver.solve``), applies the torques
by Eq. (8) and runs the weight phase at F_g (broke, translation, rotation) and the F'_g search of
``tmd_torque.sim.evaluate`` (top down over the paper's 0.5 N grid up to F_g + 10 N).

With ``--own-fg`` each variant instead draws its F_g from its own F_g^max with the same quantile
(F_g = 0.1 + u (min(20, F_g^max) - 0.1)), as the data pipeline would if the variant were the
default; grasps where its F_g^max < 0.1 N count as ``no_f_g``.

Printed per variant: solved (feasible) fraction, holds at F_g over the solved grasps, F'_g - F_g
q10 / median, translation and rotation q90 at F_g, planned contacts median; a variant's
infeasible grasps are not simulated (counted in ``solved``).

    OMP_NUM_THREADS=1 python bench/bench_contact_model.py [--n 30] [--grasps FILE]
        --variant default --variant threshold_m=0.0005 --variant friction_factor=0.7 ...

A variant is ``name`` or ``key=value[,key=value]`` with keys threshold_m, max_penetration_m,
friction_factor, k_n_per_m, contacts (model | mujoco | sim_links: the model's points on the links
that touch the object in MuJoCo's closed grasp only); ``default`` is the package's defaults.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from tmd_torque.grasps.contacts import (
    DEFAULT_MAX_PENETRATION_M,
    DEFAULT_THRESHOLD_M,
    grasp_contacts,
)
from tmd_torque.grasps.format import load_grasps
from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM
from tmd_torque.hand.friction import FRICTION_SAFETY_FACTOR, contact_mu
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.optimizer.fg_max import fg_max
from tmd_torque.optimizer.model import DEFAULT_K_N_PER_M, GraspProblem, gravity_wrench
from tmd_torque.optimizer.solver import solve
from tmd_torque.sim.protocol import GraspSimulation, sweep_forces_n
from tmd_torque.sim.scene import build_scene
from tmd_torque.sim.settings import SimSettings

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"
sys.path.insert(0, str(Path(__file__).resolve().parent))
DEFAULT = {"threshold_m": DEFAULT_THRESHOLD_M, "max_penetration_m": DEFAULT_MAX_PENETRATION_M,
           "friction_factor": FRICTION_SAFETY_FACTOR, "k_n_per_m": DEFAULT_K_N_PER_M,
           "contacts": "model"}


def parse_variant(text: str) -> dict:
    v = dict(DEFAULT)
    if text != "default":
        for item in text.split(","):
            key, _, val = item.partition("=")
            if key not in DEFAULT:
                raise SystemExit(f"unknown variant key {key!r}")
            v[key] = val if key == "contacts" else float(val)
    return v


def round_robin(grasps) -> list[int]:
    by_obj: dict[str, list[int]] = {}
    for i, g in enumerate(grasps):
        by_obj.setdefault(g.object_spec, []).append(i)
    lists = list(by_obj.values())
    return [v[k] for k in range(max(map(len, lists), default=0)) for v in lists if k < len(v)]


def planned_problem(closed, obj, kin, v: dict):
    gc = closed.grasp_closed()
    if v["contacts"] == "mujoco":
        from tmd_torque.torques.optimizer import mujoco_contact_problem

        return mujoco_contact_problem(closed, kin, friction_factor=v["friction_factor"],
                                      k_n_per_m=v["k_n_per_m"])[:2]
    c = grasp_contacts(gc, obj, kin, v["threshold_m"], max_penetration_m=v["max_penetration_m"])
    if v["contacts"] == "sim_links":  # only points on links that touch the object in MuJoCo
        touching = {sc.body for sc in closed.contacts}
        keep = np.array([n in touching for n in c.link_names], dtype=bool)
        idx3 = np.repeat(keep, 3)
        c = replace(c, point_indices=c.point_indices[keep],
                    link_names=tuple(n for n, k in zip(c.link_names, keep, strict=True) if k),
                    p_contact_hand_m=c.p_contact_hand_m[keep],
                    n_contact_hand=c.n_contact_hand[keep], distance_m=c.distance_m[keep],
                    J_hand=c.J_hand[idx3])
    pb = GraspProblem(c.p_contact_hand_m, c.n_contact_hand, c.J_hand, c.com_hand_m, TAU_MIN_NM,
                      TAU_MAX_NM, v["k_n_per_m"], contact_mu(c.link_names, kin.hand,
                                                              v["friction_factor"]))
    return pb, np.asarray(c.gravity_dir_hand, dtype=float)


def f_prime_top_down(sim, forces_n) -> float | None:
    for f in sorted(forces_n, reverse=True):
        if not sim.hold(f).broke:
            return float(f)
    return None


def q(values, p) -> float | None:
    v = np.asarray([x for x in values if x is not None], dtype=float)
    return round(float(np.percentile(v, p)), 2) if v.size else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=Path, default=DATA)
    ap.add_argument("--n", type=int, default=30)
    ap.add_argument("--skip", type=int, default=0, help="skip the first grasps of the order")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a SimSettings field (as bench/bench_closing.py)")
    ap.add_argument("--own-fg", action="store_true",
                    help="each variant samples F_g from its own F_g^max (same quantile u), as "
                         "the pipeline would; default: all variants at the default's F_g")
    ap.add_argument("--json", type=Path, default=None, help="write the per-grasp records here")
    args = ap.parse_args(argv)
    names = args.variant or ["default"]
    variants = {n: parse_variant(n) for n in names}
    from bench_closing import parse_set

    settings = replace(SimSettings(), **parse_set(args.set))
    kin = HandKinematics()
    grasps = load_grasps(args.grasps)
    objs, scenes, recs = {}, {}, []
    t0 = time.perf_counter()
    for i in round_robin(grasps)[args.skip:]:
        if len(recs) >= args.n:
            break
        g = grasps[i]
        if g.object_spec not in objs:
            objs[g.object_spec] = load_object(g.object_spec)
            scenes[g.object_spec] = build_scene(objs[g.object_spec], settings)
        obj = objs[g.object_spec]
        sim = GraspSimulation(g, obj, seed=args.seed + i, settings=settings,
                              scene=scenes[g.object_spec])
        closed = sim.close()
        rng = np.random.default_rng([args.seed, i])
        pb0, gd0 = planned_problem(closed, obj, kin, DEFAULT)
        fm = fg_max(pb0, gd0, rng)
        if not fm.f_g_max_n >= 0.1:
            continue
        u = float(rng.uniform())
        f_g = 0.1 + u * (min(20.0, fm.f_g_max_n) - 0.1)
        rec = {"index": i, "object_spec": g.object_spec, "f_g_n": f_g,
               "f_g_max_n": min(float(fm.f_g_max_n), 1e9), "variants": {}}
        for name, v in variants.items():
            t1 = time.perf_counter()
            pb, gd = planned_problem(closed, obj, kin, v)
            f_v = f_g
            r = {"n_contacts": pb.n_contacts}
            if args.own_fg and v != DEFAULT:
                fm_v = fg_max(pb, gd, np.random.default_rng([args.seed, i]))
                r["f_g_max_n"] = min(float(fm_v.f_g_max_n), 1e9)
                if not fm_v.f_g_max_n >= 0.1:
                    r.update(solved=False, certified=False, no_fg=True,
                             wall_s=time.perf_counter() - t1)
                    rec["variants"][name] = r
                    continue
                f_v = 0.1 + u * (min(20.0, fm_v.f_g_max_n) - 0.1)
            r["f_g_n"] = f_v
            sol = solve(pb, gravity_wrench(f_v, gd), np.random.default_rng([args.seed, i, 1]))
            r.update(solved=sol.status == "optimal", certified=bool(sol.certified_optimal))
            if sol.status == "optimal":
                sim.apply_torques(sol.tau_nm)
                h = sim.hold(f_v)
                fp = f_prime_top_down(sim, sweep_forces_n(f_v))
                r.update(broke=h.broke, translation_mm=h.translation_mm,
                         rotation_deg=h.rotation_deg,
                         f_prime_minus_f_g_n=(fp if fp is not None else 0.0) - f_v)
            r["wall_s"] = time.perf_counter() - t1
            rec["variants"][name] = r
        recs.append(rec)
    out = {"settings_overrides": args.set, "n_grasps": len(recs),
           "wall_s": round(time.perf_counter() - t0, 1), "variants": {}}
    for name in names:
        rs = [r["variants"][name] for r in recs]
        ok = [r for r in rs if r["solved"]]
        out["variants"][name] = {
            "settings": variants[name],
            "solved_frac": round(len(ok) / max(len(rs), 1), 3),
            "no_f_g_frac": round(float(np.mean([r.get("no_fg", False) for r in rs])), 3)
            if rs else None,
            "f_g_median_n": q([r.get("f_g_n") for r in rs], 50),
            "holds_at_f_g_frac": round(float(np.mean([not r["broke"] for r in ok])), 3)
            if ok else None,
            "dF_q10_n": q([r["f_prime_minus_f_g_n"] for r in ok], 10),
            "dF_median_n": q([r["f_prime_minus_f_g_n"] for r in ok], 50),
            "translation_q90_mm": q([r["translation_mm"] for r in ok], 90),
            "rotation_q90_deg": q([r["rotation_deg"] for r in ok], 90),
            "planned_contacts_median": q([r["n_contacts"] for r in rs], 50),
            "certified_frac": round(float(np.mean([r["certified"] for r in ok])), 3)
            if ok else None,
            "wall_s_per_grasp": q([r["wall_s"] for r in rs], 50),
        }
    print(json.dumps(out, indent=1))
    if args.json:
        args.json.write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
