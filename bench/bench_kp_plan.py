"""What the joint stiffness does to the plans: the optimizer's solutions with and without K_p on
the closed grasps of a ``sim evaluate`` run (docs/GROUND_TRUTH.md section 15).

For the first ``--n`` evaluated grasps of ``--eval-dir`` (a run with ``--methods optimizer
optimizer_kp ...``): the grasp closed again in the protocol (the run's seed + index), the
threshold model's solution at the run's F_g without joint stiffness (``optimizer``) and with
the simulation's k_p (``optimizer_kp``, Eq. 2a of ``optimizer.model``: tau_c = J^T f + K_p dq),
and per grasp: |tau|, the two parts |J^T f| and |K_p dq| of tau_c, their cosine
(J^T f . K_p dq / (|J^T f| |K_p dq|): < 0 where the controller's spring carries part of the
load instead of the command), max |dq| (deg), the planned object motion |dv| (mm) and |dw|
(deg), and the run's verdicts (broke at F_g, translation / rotation in the simulation).

    OMP_NUM_THREADS=1 scripts/tmd python bench/bench_kp_plan.py --eval-dir out/eval_kp --n 40 \\
        --out bench/data/kp_plan.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tmd_torque.atomic import atomic_write_text
from tmd_torque.data.grasp_sets import load_grasp_set
from tmd_torque.objects import load_object
from tmd_torque.sim.protocol import GraspSimulation
from tmd_torque.sim.settings import SimSettings
from tmd_torque.torques.optimizer import OptimizerKpTorques, OptimizerTorques


def plan(src, closed, f_g) -> dict | None:
    pb, _, _ = src.problem_closed(closed)
    sol = src.solve_closed(closed, f_g)
    if sol.status != "optimal":
        return {"status": sol.reason}
    jtf = sol.f_contacts.reshape(-1) @ pb.J_hand
    kdq = np.asarray(sol.tau_nm) - jtf
    nj, nk = float(np.linalg.norm(jtf)), float(np.linalg.norm(kdq))
    return {"status": "optimal", "tau_norm_nm": float(np.linalg.norm(sol.tau_nm)),
            "jtf_norm_nm": nj, "kpdq_norm_nm": nk,
            "cos_jtf_kpdq": float(jtf @ kdq / (nj * nk)) if nj > 0 and nk > 0 else 0.0,
            "max_dq_deg": float(np.degrees(np.max(np.abs(sol.dq)))),
            "dv_mm": float(1e3 * np.linalg.norm(sol.dx[:3])),
            "dw_deg": float(np.degrees(np.linalg.norm(sol.dx[3:]))),
            "n_contacts": int(pb.n_contacts), "n_loaded": int(sol.n_in_contact)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eval-dir", type=Path, default=Path("out/eval_kp"))
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    doc = json.loads((args.eval_dir / "results.json").read_text())
    settings = SimSettings()
    grasps = load_grasp_set("v1")[0]
    sources = {"optimizer": OptimizerTorques(), "optimizer_kp": OptimizerKpTorques()}
    sources["optimizer_kp"].set_sim_settings(settings)
    recs = sorted((r for r in doc["grasps"].values()
                   if not r.get("skipped") and "optimizer_kp" in r.get("methods", {})),
                  key=lambda r: r["index"])[: args.n]
    rows = []
    for r in recs:
        g = grasps[r["index"]]
        obj = load_object(g.object_spec)
        closed = GraspSimulation(g, obj, seed=doc["config"]["seed"] + r["index"],
                                 settings=settings).close()
        row = {"index": r["index"], "object": g.object_spec.split(";")[0][:24],
               "f_g_n": r["f_g_n"]}
        for name, src in sources.items():
            row[name] = plan(src, closed, r["f_g_n"])
            m = r["methods"][name]
            row[name]["sim"] = ({"error": m["error"]} if "error" in m else
                                {"broke": m["broke_at_f_g"], "translation_mm": m["translation_mm"],
                                 "rotation_deg": m["rotation_deg"]})
        rows.append(row)
    print("| grasp | object | F_g (N) | source | abs tau | abs J^T f | abs K_p dq | cos "
          "| max abs dq "
          "(deg) | planned dv (mm) / dw (deg) | sim: broke | transl. (mm) | rot. (deg) |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        for name in sources:
            p, s = row[name], row[name]["sim"]
            if p["status"] != "optimal":
                print(f"| {row['index']} | {row['object']} | {row['f_g_n']:.2f} | {name} | "
                      f"{p['status']} | | | | | | | | |")
                continue
            sim = ("error | | " if "error" in s else
                   f"{s['broke']} | {s['translation_mm']:.2f} | {s['rotation_deg']:.2f}")
            print(f"| {row['index']} | {row['object']} | {row['f_g_n']:.2f} | {name} | "
                  f"{p['tau_norm_nm']:.3f} | {p['jtf_norm_nm']:.3f} | {p['kpdq_norm_nm']:.3f} | "
                  f"{p['cos_jtf_kpdq']:.2f} | {p['max_dq_deg']:.1f} | {p['dv_mm']:.1f} / "
                  f"{p['dw_deg']:.1f} | {sim} |")
    kp = [row["optimizer_kp"] for row in rows if row["optimizer_kp"]["status"] == "optimal"]
    if kp:
        cos = np.array([p["cos_jtf_kpdq"] for p in kp])
        share = np.array([p["kpdq_norm_nm"] / max(p["jtf_norm_nm"], 1e-12) for p in kp])
        broke = np.array([bool(p["sim"].get("broke", True)) for p in kp])
        print(f"\noptimizer_kp, {len(kp)} plans: |K_p dq| / |J^T f| median "
              f"{np.median(share):.2f}; cos(J^T f, K_p dq) median {np.median(cos):.2f}, "
              f"< 0 on {int(np.sum(cos < 0))}; broke on {int(broke.sum())} "
              f"(of them cos < 0: {int(np.sum(broke & (cos < 0)))})")
    if args.out is not None:
        atomic_write_text(args.out, json.dumps({"eval_dir": str(args.eval_dir),
                                                "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
