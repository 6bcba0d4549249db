"""Settle objects of a family without a hand: how far they move and tip on the table and on a
pedestal (docs/GROUND_TRUTH.md, section 18).

    OMP_NUM_THREADS=1 scripts/tmd python bench/diagnose_rest.py small --n 6 --rim 0.016 [--rest]

The first ``--n`` train/val objects of the family in the household sequence; each is closed by
the protocol (``GraspSimulation.close``) with the hand parked 0.85 m away, pose-noise seed 0;
printed: the settled drift (mm) and tilt (deg) on the table and on the pedestal of rim
``--rim`` (m). ``--rest``: the objects with the spec option ``rest=1``.
"""

from __future__ import annotations

import argparse

import numpy as np
from scipy.spatial.transform import Rotation

from tmd_torque.data import split as sp
from tmd_torque.grasps.format import Grasp
from tmd_torque.grasps.sampler import hand_rotation
from tmd_torque.objects import load_object
from tmd_torque.sim.protocol import GraspSimulation
from tmd_torque.sim.scene import support_box
from tmd_torque.sim.settings import SimSettings


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("family")
    ap.add_argument("--n", type=int, default=6)
    ap.add_argument("--rim", type=float, default=0.016)
    ap.add_argument("--rest", action="store_true")
    args = ap.parse_args(argv)
    if args.n < 1 or not (np.isfinite(args.rim) and args.rim > 0):
        ap.error("need --n >= 1 and a finite --rim > 0")
    k = got = 0
    while got < args.n:
        e = sp.household_entry(k)
        k += 1
        if e.family != args.family or e.split not in ("train", "val"):
            continue
        got += 1
        obj = load_object(e.spec + (";rest=1" if args.rest else ""))
        grasp = Grasp(object_spec=obj.spec, p_object_hand_m=np.array([0.6, 0.6, 0.5]),
                      quat_xyzw_object_hand=Rotation.from_matrix(
                          hand_rotation([0.0, 0.0, -1.0], 0.0)).as_quat(),
                      q_rad=np.zeros(12), approach_dir_object=np.array([0.0, 0.0, -1.0]),
                      group=0, score=0.0, score_kind="none", meta={})
        out = []
        for rim in (0.0, args.rim):
            st = SimSettings(pedestal_rim_m=rim)
            _, half = support_box(obj, st)
            closed = GraspSimulation(grasp, obj, seed=0, settings=st).close()
            where = "table" if rim == 0.0 else f"pedestal {np.round(1e3 * half, 1)} mm"
            out.append(f"{where}: drift {1e3 * closed.object_settle_drift_m:.1f} mm, "
                       f"tilt {closed.object_settle_tilt_deg:.1f} deg")
        print(e.object_id, e.split, np.round(np.sort(obj.extents_m), 3), " | ".join(out),
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
