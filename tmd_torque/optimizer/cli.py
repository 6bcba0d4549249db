"""``tmd-torque optimize`` and ``tmd-torque fg-max``: the Sec. III optimizer on a grasp file.

``tmd-torque optimize GRASP_FILE --f-g N [--wrench fx fy fz tx ty tz] [--index I] [--json]``
solves Eqs. (1)-(6) for grasp I of the file under gravity of magnitude F_g (N, along -z of the
object frame) plus an optional extra wrench (N, N m; about the com, hand frame), and prints the
torques, objective, residuals, status, contacts and time.
``tmd-torque fg-max GRASP_FILE [--index I] [--json]`` prints F_g^max (``fg_max``): the verified
value, the final bracket's upper end ``upper_bound_n``, the rigid bound ``rigid_bound_n`` (also
under its old key ``rigid_upper_n``), which solve gave the value and why the search stopped.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from tmd_torque.bounds import check_wrench, force_arg, wrench_component_arg
from tmd_torque.hand.friction import FRICTION_SAFETY_FACTOR


def _load(args):
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp

    grasps = load_grasps(args.grasp_file)
    if not 0 <= args.index < len(grasps):
        raise ValueError(f"--index {args.index} out of range: the file has {len(grasps)} grasps")
    if args.mu is not None and not (np.isfinite(args.mu) and args.mu >= 0):
        raise ValueError(f"--mu must be >= 0, got {args.mu}")
    return problem_from_grasp(grasps[args.index], mu=args.mu)


def _finite(x: float):
    return float(x) if np.isfinite(x) else None


def _cmd_optimize(args: argparse.Namespace) -> int:
    from tmd_torque.optimizer.model import gravity_wrench, validate_wrench
    from tmd_torque.optimizer.solver import solve

    if not (np.isfinite(args.f_g) and args.f_g >= 0):
        raise ValueError(f"--f-g must be >= 0 N, got {args.f_g}")
    extra = validate_wrench(check_wrench(args.wrench if args.wrench is not None
                                         else np.zeros(6)))
    problem, g_dir = _load(args)
    w = gravity_wrench(args.f_g, g_dir) + extra
    sol = solve(problem, w, np.random.default_rng(args.seed))
    out = {
        "status": sol.status, "reason": sol.reason,
        "tau_nm": [_finite(v) for v in sol.tau_nm], "objective": _finite(sol.objective),
        "convex_objective": _finite(sol.convex_objective),
        "residual_force_n": _finite(sol.residual_force_n),
        "residual_torque_nm": _finite(sol.residual_torque_nm),
        "torque_margin_nm": _finite(sol.torque_margin_nm),
        "n_contacts": problem.n_contacts, "n_in_contact": sol.n_in_contact,
        "n_sliding": sol.n_sliding, "wrench": [float(v) for v in w],
        "iterations": sol.iterations, "wall_time_s": sol.wall_time_s,
    }
    if args.json:
        print(json.dumps(out))
    else:
        for key, val in out.items():
            print(f"{key}: {val}")
    return 0 if sol.status == "optimal" else 1


def _cmd_fg_max(args: argparse.Namespace) -> int:
    from tmd_torque.optimizer.fg_max import fg_max

    problem, g_dir = _load(args)
    res = fg_max(problem, g_dir, np.random.default_rng(args.seed))
    out = {"f_g_max_n": _finite(res.f_g_max_n), "unbounded": bool(np.isinf(res.f_g_max_n)),
           "upper_bound_n": _finite(res.upper_bound_n), "rigid_bound_n": _finite(res.rigid_bound_n),
           "rigid_upper_n": _finite(res.rigid_bound_n),  # old key of rigid_bound_n
           "lower_from": res.lower_from, "stopped_by": res.stopped_by, "n_solves": res.n_solves,
           "n_contacts": problem.n_contacts, "message": res.message,
           "wall_time_s": res.wall_time_s}
    if args.json:
        print(json.dumps(out))
    else:
        for key, val in out.items():
            print(f"{key}: {val}")
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("grasp_file", help="grasp file (JSON, tmd_torque.grasps.format)")
    p.add_argument("--index", type=int, default=0, help="grasp index in the file (default 0)")
    p.add_argument("--mu", type=float, default=None,
                   help="one friction coefficient for all contacts (default: per contact, "
                        f"{FRICTION_SAFETY_FACTOR} x the simulated friction of its link)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def add_parser(subparsers) -> None:
    """Register ``optimize`` and ``fg-max`` on the top-level subparsers."""
    p = subparsers.add_parser("optimize", help="minimal torques for a grasp (Sec. III)")
    _common(p)
    p.add_argument("--f-g", type=force_arg, required=True,
                   help="gravity magnitude F_g (N), within bounds.FORCE_N")
    p.add_argument("--wrench", type=wrench_component_arg, nargs=6,
                   metavar=("FX", "FY", "FZ", "TX", "TY", "TZ"),
                   help="extra external wrench (N, N m) about the com, hand frame")
    p.set_defaults(func=_cmd_optimize)
    q = subparsers.add_parser("fg-max", help="largest holdable gravity magnitude (Sec. IV-B)")
    _common(q)
    q.set_defaults(func=_cmd_fg_max)
