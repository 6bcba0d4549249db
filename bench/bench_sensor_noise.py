"""Which part of the sensor-noise model costs the network its holds: one component at a time.

Usage: ``OMP_NUM_THREADS=1 scripts/tmd python bench/bench_sensor_noise.py [--grasps FILE]
[--n-grasps 50] [--out out/noise_ablation] [--only NAME ...]``

Runs ``sim.evaluate`` (serial, this process) on the grasp file with the ``nominal`` level of
``perception.noise`` reduced to one component (levels registered in this process only, not on
the command line):

=====================  ===================================================  ==================
run                    what is perturbed                                    sources
=====================  ===================================================  ==================
``none``               nothing (the baseline of the others)                 both networks
``joints``             joint-encoder noise (0.5 deg)                        network
``pose``               hand-pose calibration error (2 mm, 0.6 deg per axis)  network
``view``               depth noise, edge dropout, mask bleed                network-observed
``view_no_bleed``      depth noise and edge dropout only                    network-observed
=====================  ===================================================  ==================

Each run writes ``OUT/<run>/results.json`` (resumable) and the script prints one JSON line per
run and source: hold at F_g, tight-hold share, translation / rotation q90
(``sim.report.summary``) and the hold and tight-hold differences to the ``none`` run of the same
source (run first; same grasps, F_g and seeds). docs/SENSOR_NOISE.md has the numbers.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import replace


def ablations():
    from tmd_torque.perception.noise import LEVELS, SensorNoise

    nom = LEVELS["nominal"]
    view = {"depth_scale": nom.depth_scale, "lateral_px": nom.lateral_px,
            "edge_jump_m": nom.edge_jump_m, "edge_dropout_p": nom.edge_dropout_p}
    return {
        "none": (SensorNoise(), ("network", "network-observed")),
        "joints": (replace(SensorNoise(), joint_deg=nom.joint_deg), ("network",)),
        "pose": (replace(SensorNoise(), pose_trans_m=nom.pose_trans_m,
                         pose_rot_deg=nom.pose_rot_deg), ("network",)),
        "view": (replace(SensorNoise(), mask_bleed_px=nom.mask_bleed_px, **view),
                 ("network-observed",)),
        "view_no_bleed": (replace(SensorNoise(), **view), ("network-observed",)),
    }


def main(argv=None) -> int:
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.perception.noise import LEVELS
    from tmd_torque.sim import evaluate as ev
    from tmd_torque.sim import report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", default="out/grasps_test_ds_v3.json")
    ap.add_argument("--n-grasps", type=int, default=50)
    ap.add_argument("--out", default="out/noise_ablation")
    ap.add_argument("--only", nargs="+", default=None, help="runs to do (default: all)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    grasps = load_grasps(args.grasps)
    runs = ablations()
    names = args.only or list(runs)
    bad = [n for n in names if n not in runs]
    if bad:
        raise SystemExit(f"unknown run(s) {bad}; runs: {list(runs)}")
    names = ["none"] + [n for n in names if n != "none"]  # the baseline first
    base: dict = {}
    for name in names:
        noise, sources = runs[name]
        level = "none" if name == "none" else f"ablation-{name}"
        if level != "none":
            LEVELS[level] = replace(noise, level=level)  # this process only
        cfg = ev.EvalConfig(methods=sources, sensor_noise=level)
        doc = ev.evaluate(grasps, f"{args.out}/{name}", n_grasps=args.n_grasps, config=cfg)
        s = report.summary(doc)
        for m in sources:
            st = s["methods"][m]
            row = {"run": name, "source": m, "n": st["n"], "hold": st["frac_hold_at_f_g"],
                   "tight_hold": st["frac_tight_hold"],
                   "transl_q90_mm": st["translation_mm"]["q90"],
                   "rot_q90_deg": st["rotation_deg"]["q90"]}
            if name == "none":
                base[m] = row
            else:
                row["hold_minus_none"] = row["hold"] - base[m]["hold"]
                row["tight_hold_minus_none"] = row["tight_hold"] - base[m]["tight_hold"]
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
