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

Variants (``--variant``): ``default``; ``slow`` (the net weight ramps from 0 to F over
``--ramp-s`` seconds after the table removal, then holds); ``mjc`` (the optimizer on MuJoCo's
contacts, ``OptimizerTorques(contacts='mujoco')``).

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
        out.append({
            "finger": ["f1", "f2", "f3", "f4"][fi] if fi >= 0 else "palm",
            "geom": mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or str(int(g)),
            "fn": float(f6[0]), "ft": float(np.linalg.norm(f6[1:3])),
            "mu": float(c.friction[0]),
            "n_out_world": (sgn * frame[0]).tolist(),
            "f_hand_on_obj_world": f_hand_on_obj.tolist(),
        })
    return out


def hold_traced(sim, f_test_n: float, ramp_s: float = 0.0) -> dict:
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
    while n_done < n_total:
        t = n_done * st.timestep_s
        f = f_test_n * (min(1.0, t / ramp_s) if ramp_s > 0 else 1.0)
        d.xfrc_applied[sc.object_body_id] = [0, 0, mass * st.gravity_m_s2 - f, 0, 0, 0]
        sim._step(chunk)
        n_done += chunk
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
            "contacts_end": cs,
            "max_ft_over_mu_fn": max([c["ft"] / max(c["mu"] * c["fn"], 1e-9) for c in cs
                                      if c["fn"] > 1e-3], default=None)}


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
        mrec = {"tau_nm": tau.tolist(), "hold": h, "broke_at_0": h0["broke"],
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
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    from tmd_torque.objects import load_object
    from tmd_torque.torques import get_torque_source

    grasps = grasp_set(DATA)
    cfg = ev.EvalConfig()
    sources = {}
    for name in args.methods.split(","):
        if name == "optimizer" and args.variant == "mjc":
            from tmd_torque.torques.optimizer import OptimizerTorques
            sources[name] = OptimizerTorques(contacts="mujoco")
        else:
            sources[name] = get_torque_source(name)
    ramp = args.ramp_s if args.variant == "slow" else 0.0
    out, objs, t0 = [], {}, time.monotonic()
    for i in ev.round_robin(grasps)[:args.n]:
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
