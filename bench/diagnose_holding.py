"""Diagnose why grasps break below F_g in the simulated evaluation (paper Sec. V-A/B).

For the first ``--n`` grasps of the evaluation order (``tmd_torque.sim.evaluate.round_robin`` over
``bench/data/grasp_set_v1.json``; same seeds and F_g draws as ``evaluate``) it records per grasp:

* contacts: the optimizer's contacts (potential points within 1 mm, Sec. IV-B) vs MuJoCo's
  contacts at the closed grasp, per finger; the angle between the force-weighted mean normals of
  each finger (model vs MuJoCo);
* sampler score (epsilon quality; 0 = no force closure) and F_g^max of the closed grasp;
* for every torque source: broke at F_g? max drop, time of break; and the breaking mode at F_g
  (object drop, finger joint motion |q - q_closed| (rad), the largest tangential/normal force
  ratio of a MuJoCo contact at the end or at the break (sliding), the links in contact);
* for the optimizer, the check of hypothesis 6: the predicted contact forces per finger
  (sum of f_i of the elastic solution) vs MuJoCo's per-finger contact force after the weight
  phase with the object held (hand frame, N), and the net force of the hand on the object
  predicted (= -w) vs MuJoCo's.

With ``--grasps FILE`` another grasp file is diagnosed (``--indices``: only those indices of
the evaluation order, e.g. the grasps that broke in a ``sim evaluate`` run of the same file;
the index is the evaluation's, so seeds and F_g are the evaluation's). Per grasp it then also
records ``contact_match`` (each planned contact against the MuJoCo contacts of the closed
grasp on the same link: distance, normal angle, geom; planned contacts with no MuJoCo contact
within 3 mm on their link are "unmatched"), the object's motion in the weight phase in the
hand frame (``slip``: com displacement and rotation vector at the break or the end), the
torques at their limits and F_g / F_g^max.

Variants (``--variant``): ``default``; ``slow`` (the net weight ramps from 0 to F over
``--ramp-s`` seconds after the table removal, then holds); ``mjc`` (the optimizer on MuJoCo's
contacts, ``OptimizerTorques(contacts='mujoco')``); ``--friction-factor f`` plans the optimizer with
another friction factor.

    OMP_NUM_THREADS=1 python bench/diagnose_holding.py --n 20 --out out/diag.json
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from pathlib import Path

import mujoco
import numpy as np

from tmd_torque.data.grasp_sets import grasp_set
from tmd_torque.sim import evaluate as ev

DATA = Path(__file__).resolve().parent / "data" / "grasp_set_v1.json"
log = logging.getLogger("diagnose_holding")


def _finger_of_link(name: str) -> str:
    return name.split("_")[0] if name.startswith("f") else "palm"


def mujoco_contact_state(sim) -> list[dict]:
    """MuJoCo's hand-object contacts now: finger, geom, normal/tangential force (N), pos, normal
    (world frame; normal = outward object normal)."""
    m, d, sc = sim.model, sim.data, sim.scene
    idx, hg = sim._hand_object_contacts()
    out = []
    f6 = np.zeros(6)
    for i, g in zip(idx, hg, strict=True):
        c = d.contact[int(i)]
        mujoco.mj_contactForce(m, d, int(i), f6)
        frame = np.asarray(c.frame).reshape(3, 3)
        sgn = 1.0 if c.geom2 == g else -1.0
        # mj_contactForce: the force of geom1 on geom2 in the contact frame (rows of
        # ``frame``: normal from geom1 to geom2, two tangents); to world, then the hand's force
        # on the object
        f_world_12 = frame.T @ f6[:3]
        f_hand_on_obj = -f_world_12 if c.geom2 == g else f_world_12
        fi = int(sc.geom_finger[g])
        g_obj = int(c.geom1) if c.geom2 == g else int(c.geom2)
        out.append({
            "finger": ["f1", "f2", "f3", "f4"][fi] if fi >= 0 else "palm",
            "object_geom": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g_obj) or str(g_obj),
            "pos_world": np.asarray(c.pos).tolist(),
            "geom": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or str(int(g)),
            "fn": float(f6[0]), "ft": float(np.linalg.norm(f6[1:3])),
            "mu": float(c.friction[0]),
            "n_out_world": (sgn * frame[0]).tolist(),
            "f_hand_on_obj_world": f_hand_on_obj.tolist(),
        })
    return out


def hold_traced(sim, f_test_n: float, ramp_s: float = 0.0, early_s: float = 0.02) -> dict:
    """Protocol step 5 like ``GraspSimulation.hold`` but traced: optional weight ramp, joint
    motion, contact state at the break or the end."""
    from scipy.spatial.transform import Rotation

    st, sc, d = sim.settings, sim.scene, sim.data
    sim._set_state(sim._state_torqued)
    q0 = sim.q_measured_rad()
    d.mocap_pos[sc.table_mocap_id, 2] -= st.table_drop_m
    mass = sc.object_mass_kg
    n_total = max(1, round((st.hold_time_s + ramp_s) / st.timestep_s))
    z0 = float(sim._com0_world_m[2])
    com_off = np.asarray(sim.obj.com_object_m, dtype=float)
    a = sc.object_qpos_adr
    max_drop, t_break, dq_max = 0.0, None, 0.0
    n_done, chunk = 0, st.control_steps
    early = None
    while n_done < n_total:
        t = n_done * st.timestep_s
        f = f_test_n * (min(1.0, t / ramp_s) if ramp_s > 0 else 1.0)
        d.xfrc_applied[sc.object_body_id] = [0, 0, mass * st.gravity_m_s2 - f, 0, 0, 0]
        sim._step(chunk)
        n_done += chunk
        if early is None and n_done * st.timestep_s >= early_s:
            mujoco.mj_forward(sim.model, d)
            early = {"t_s": n_done * st.timestep_s, "contacts": mujoco_contact_state(sim),
                     "slip": _slip(sim)}
        R = Rotation.from_quat(np.roll(d.qpos[a + 3:a + 7], -1)).as_matrix()
        drop = z0 - float((d.qpos[a:a + 3] + R @ com_off)[2])
        max_drop = max(max_drop, drop)
        dq_max = max(dq_max, float(np.abs(sim.q_measured_rad() - q0).max()))
        if drop > st.break_drop_m:
            t_break = n_done * st.timestep_s
            break
    mujoco.mj_forward(sim.model, d)
    cs = mujoco_contact_state(sim)
    return {"f": f_test_n, "broke": t_break is not None, "t_break_s": t_break,
            "max_drop_mm": 1e3 * max_drop, "dq_max_rad": dq_max,
            "dq_end_rad": (sim.q_measured_rad() - q0).tolist(),
            "contacts_end": cs, "slip": _slip(sim), "early": early,
            "max_ft_over_mu_fn": max([c["ft"] / max(c["mu"] * c["fn"], 1e-9) for c in cs
                                      if c["fn"] > 1e-3], default=None)}


def _slip(sim) -> dict:
    """The object's motion from the closed pose P_0 now, in the hand frame (mm, deg)."""
    from scipy.spatial.transform import Rotation

    d, sc = sim.data, sim.scene
    a = sc.object_qpos_adr
    R1 = Rotation.from_quat(np.roll(d.qpos[a + 3:a + 7], -1)).as_matrix()
    com_off = np.asarray(sim.obj.com_object_m, dtype=float)
    com1 = d.qpos[a:a + 3] + R1 @ com_off
    R_wh = Rotation.from_quat(sim.closed.quat_xyzw_world_hand).as_matrix()
    dcom = R_wh.T @ (com1 - sim._com0_world_m)
    rotvec = R_wh.T @ Rotation.from_matrix(R1 @ sim._R0_world_object.T).as_rotvec()
    return {"dcom_hand_mm": (1e3 * dcom).tolist(), "rot_hand_deg": np.degrees(rotvec).tolist()}


def contact_match(gc, closed, radius_m: float = 3e-3) -> list[dict]:
    """Each planned contact (``gc``) against the MuJoCo contacts of ``closed`` on its link."""
    out = []
    for i, ln in enumerate(gc.link_names):
        p, n = gc.p_contact_hand_m[i], gc.n_contact_hand[i]
        best = None
        for c in closed.contacts:
            if c.body != ln:
                continue
            dist = float(np.linalg.norm(np.asarray(c.p_hand_m) - p))
            if best is None or dist < best[0]:
                best = (dist, c)
        rec = {"link": ln, "d_mm": 1e3 * float(gc.distance_m[i]), "matched": False}
        if best is not None:
            cn = np.asarray(best[1].n_hand)
            rec.update(nearest_mm=1e3 * best[0], geom=best[1].geom,
                       normal_angle_deg=float(np.degrees(np.arccos(np.clip(
                           cn @ n / (np.linalg.norm(cn) * np.linalg.norm(n) + 1e-12), -1, 1)))),
                       matched=best[0] <= radius_m)
        out.append(rec)
    return out


def per_finger(vals: dict) -> dict:
    return {k: [float(x) for x in v] for k, v in sorted(vals.items())}


def diagnose_grasp(grasp, obj, index: int, cfg, sources: dict, ramp_s: float) -> dict:
    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.sim.protocol import close_and_bound

    opt = sources.get("optimizer")
    kin = getattr(opt, "kin", None)
    # the evaluation's step and seeds (``evaluate.evaluate_grasp``)
    b = close_and_bound(grasp, obj, seed=cfg.seed + index, settings=cfg.settings, kin=kin,
                        fg_max_rng=np.random.default_rng([cfg.seed, index]),
                        f_g_rng=np.random.default_rng([cfg.seed, index, 1]),
                        f_g_min_n=cfg.f_g_min_n, f_g_cap_n=cfg.f_g_cap_n,
                        fg_max_solves=cfg.fg_max_solves, fg_max_time_s=cfg.fg_max_time_s)
    sim, closed, fm = b.sim, b.closed, b.fg_max
    gc = grasp_contacts(closed.grasp_closed(), obj, kin)
    rec = {"index": index, "object": grasp.object_spec, "score": grasp.score,
           "f_g_max_n": fm.f_g_max_n if math.isfinite(fm.f_g_max_n) else None,
           "model_links": list(gc.link_names),
           "model_fingers": sorted({_finger_of_link(n) for n in gc.link_names}),
           "sim_contacts": [c.to_dict() for c in closed.contacts],
           "sim_fingers": sorted({c.finger for c in closed.contacts}),
           "object_shift_closing_mm": 1e3 * closed.object_shift_closing_m}
    # normal agreement per finger (hand frame)
    ang = {}
    for f in sorted(set(rec["model_fingers"]) & set(rec["sim_fingers"])):
        nm = np.mean([n for n, ln in zip(gc.n_contact_hand, gc.link_names, strict=True)
                      if _finger_of_link(ln) == f], axis=0)
        ns = np.mean([c.n_hand for c in closed.contacts if c.finger == f], axis=0)
        cosang = nm @ ns / (np.linalg.norm(nm) * np.linalg.norm(ns) + 1e-12)
        ang[f] = float(np.degrees(np.arccos(np.clip(cosang, -1, 1))))
    rec["normal_angle_deg_per_finger"] = ang
    rec["contact_match"] = contact_match(gc, closed)
    rec["sim_links"] = sorted({c.body for c in closed.contacts})
    if b.f_g_n is None:
        rec["skipped"] = True
        return rec
    f_g = b.f_g_n
    rec.update(f_g_n=f_g, skipped=False, methods={})
    R_wh = closed.quat_xyzw_world_hand
    from scipy.spatial.transform import Rotation
    R_wh = Rotation.from_quat(R_wh).as_matrix()
    for name, source in sources.items():
        try:
            tau = np.asarray(source(closed, f_g), dtype=float)
        except ValueError as exc:
            rec["methods"][name] = {"error": str(exc)}
            continue
        sim.apply_torques(tau)
        h = hold_traced(sim, f_g, ramp_s)
        h0 = hold_traced(sim, 0.0, 0.0)
        from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM
        at_lim = (tau >= np.asarray(TAU_MAX_NM) - 1e-6) | (tau <= np.asarray(TAU_MIN_NM) + 1e-6)
        mrec = {"tau_nm": tau.tolist(), "hold": h, "broke_at_0": h0["broke"],
                "n_tau_at_limit": int(at_lim.sum()),
                "f_g_over_f_g_max": (f_g / fm.f_g_max_n if math.isfinite(fm.f_g_max_n)
                                     and fm.f_g_max_n > 0 else None),
                "drop0_mm": h0["max_drop_mm"]}
        if hasattr(source, "last_solution") and source.last_solution is not None:
            sol = source.last_solution
            links = getattr(source, "last_link_names", None) or list(gc.link_names)
            pred = {}
            for fvec, ln in zip(np.asarray(sol.f_contacts).reshape(-1, 3), links, strict=False):
                pred.setdefault(_finger_of_link(ln), np.zeros(3))
                pred[_finger_of_link(ln)] += fvec
            simf = {}
            for c in h["contacts_end"]:
                simf.setdefault(c["finger"], np.zeros(3))
                simf[c["finger"]] += R_wh.T @ np.asarray(c["f_hand_on_obj_world"])
            mrec["pred_force_per_finger_hand_n"] = per_finger(pred)
            mrec["sim_force_per_finger_hand_n"] = per_finger(simf)
            sime = {}
            for c in (h["early"] or {}).get("contacts", []):
                sime.setdefault(c["finger"], np.zeros(3))
                sime[c["finger"]] += R_wh.T @ np.asarray(c["f_hand_on_obj_world"])
            mrec["sim_force_early_per_finger_hand_n"] = per_finger(sime)
            mrec["n_sliding_planned"] = int(getattr(sol, "n_sliding", -1))
            mrec["planned_f_contacts_hand_n"] = np.asarray(sol.f_contacts).reshape(-1, 3).tolist()
            mrec["planned_dx"] = np.asarray(sol.dx).tolist()
        rec["methods"][name] = mrec
    return rec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--out", type=Path, default=Path("out/diag.json"))
    ap.add_argument("--variant", choices=("default", "slow", "mjc"), default="default")
    ap.add_argument("--ramp-s", type=float, default=0.5)
    ap.add_argument("--methods", default="optimizer,baseline_constant")
    ap.add_argument("--max-wall-s", type=float, default=400.0)
    ap.add_argument("--friction-factor", type=float, default=None,
                    help="the optimizer's friction factor (default: hand.friction's)")
    ap.add_argument("--grasps", type=Path, default=DATA, help="grasp file (default: v1)")
    ap.add_argument("--indices", type=int, nargs="+", default=None,
                    help="only these grasp indices (the evaluation's), instead of the first --n")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    from tmd_torque.objects import load_object
    from tmd_torque.torques import get_torque_source

    if args.grasps == DATA:
        grasps = grasp_set(DATA)
    else:
        from tmd_torque.grasps.format import load_grasps
        grasps = load_grasps(args.grasps)
    cfg = ev.EvalConfig()
    sources = {}
    for name in args.methods.split(","):
        if name == "optimizer" and args.variant == "mjc":
            from tmd_torque.torques.optimizer import OptimizerTorques
            sources[name] = OptimizerTorques(contacts="mujoco",
                                             friction_factor=args.friction_factor)
        elif name == "optimizer" and args.friction_factor is not None:
            from tmd_torque.torques.optimizer import OptimizerTorques
            sources[name] = OptimizerTorques(friction_factor=args.friction_factor)
        else:
            sources[name] = get_torque_source(name)
    ramp = args.ramp_s if args.variant == "slow" else 0.0
    out, objs, t0 = [], {}, time.monotonic()
    order = args.indices if args.indices is not None else ev.round_robin(grasps)[:args.n]
    for i in order:
        if time.monotonic() - t0 > args.max_wall_s:
            log.info("wall budget used")
            break
        g = grasps[i]
        if g.object_spec not in objs:
            objs[g.object_spec] = load_object(g.object_spec)
        out.append(diagnose_grasp(g, objs[g.object_spec], i, cfg, sources, ramp))
        log.info("grasp %d done (%d), %.0f s", i, len(out), time.monotonic() - t0)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(out, indent=1))
        tmp.replace(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
