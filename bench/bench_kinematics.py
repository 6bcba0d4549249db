"""Benchmark: vectorised contact kinematics vs a per-point Pinocchio loop (same run, same q).

    OMP_NUM_THREADS=1 python bench/bench_kinematics.py [--repeats 50] [--points 100]

Prints the time per call of ``HandKinematics.contact_points_hand`` (all P points) and
``contact_jacobian`` (N points) and the ratio against a baseline measured in the same run that
loops over the points (one ``SE3`` action / one shifted frame Jacobian per point). Bounded:
repeats x (2 + 2) calls.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from tmd_torque.hand import description as hd
from tmd_torque.hand.kinematics import HandKinematics, skew


def _loop_points(kin: HandKinematics, q12):
    kin._fk(q12)
    cp = kin.contact_points
    p_out, n_out = np.zeros((len(cp), 3)), np.zeros((len(cp), 3))
    for i in range(len(cp)):
        M = kin.data.oMf[kin._cp_frame_ids[cp.link_index[i]]]
        p_out[i] = M.act(cp.p_link_m[i])
        n_out[i] = M.rotation @ cp.n_link[i]
    return p_out, n_out


def _loop_jacobian(kin: HandKinematics, q12, idx):
    q = kin._q_pin(q12)
    pin.computeJointJacobians(kin.model, kin.data, q)
    pin.updateFramePlacements(kin.model, kin.data)
    cp = kin.contact_points
    rows = []
    for i in idx:
        fid = kin._cp_frame_ids[cp.link_index[i]]
        Jf = pin.getFrameJacobian(kin.model, kin.data, fid, pin.LOCAL_WORLD_ALIGNED)
        r = kin.data.oMf[fid].rotation @ cp.p_link_m[i]
        rows.append((Jf[:3] - skew(r) @ Jf[3:]) @ kin._C_pin)
    return np.concatenate(rows)


def _time(fn, repeats):
    fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    return (time.perf_counter() - t0) / repeats, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    ap.add_argument("--points", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    kin = HandKinematics()
    q12 = rng.uniform(hd.Q_MIN_RAD, hd.Q_MAX_RAD)
    idx = rng.choice(len(kin.contact_points), size=min(args.points, len(kin.contact_points)),
                     replace=False)
    t_vec, (p_vec, _) = _time(lambda: kin.contact_points_hand(q12), args.repeats)
    t_loop, (p_loop, _) = _time(lambda: _loop_points(kin, q12), args.repeats)
    assert np.allclose(p_vec, p_loop, atol=1e-12)
    print(f"contact_points_hand  P={len(kin.contact_points)}: vectorised {t_vec * 1e3:.3f} ms, "
          f"loop {t_loop * 1e3:.3f} ms, speed-up x{t_loop / t_vec:.1f}")
    t_vec, J_vec = _time(lambda: kin.contact_jacobian(q12, idx), args.repeats)
    t_loop, J_loop = _time(lambda: _loop_jacobian(kin, q12, idx), args.repeats)
    assert np.allclose(J_vec, J_loop, atol=1e-12)
    print(f"contact_jacobian     N={len(idx)}: vectorised {t_vec * 1e3:.3f} ms, "
          f"loop {t_loop * 1e3:.3f} ms, speed-up x{t_loop / t_vec:.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
