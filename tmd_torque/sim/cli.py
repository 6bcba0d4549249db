"""``tmd-torque sim ...``: the simulated evaluation of the paper (Sec. V-A, V-B).

``tmd-torque sim run GRASP_FILE --torques NAME --f-g N [--index I] [--seed S] [--json]``
    one protocol run: close the grasp, apply the source's torques for F_g via Eq. (8), remove
    the table; prints broke, translation (mm), rotation (deg), q_closed, contacts, sim time.
``tmd-torque sim sweep GRASP_FILE --torques NAME --f-g N [--index I] [--step 0.5] [--json]``
    the F'_g sweep: the largest tested F' in [0, F_g + 10 N] the grasp holds.

``tmd-torque sim evaluate [--grasps FILE] [--out out/eval] [--n-grasps 100] [--max-wall-s T]``
    the validation of Sec. V-B/V-C (``tmd_torque.sim.evaluate``): F_g ~ U(0.1, min(20, F_g^max))
    per grasp, F'_g - F_g and the object movement for the optimizer and both baselines;
    results.json (resumable) and the Fig. 5 / Fig. 7 plots in the output folder.

``--torques`` names a registered torque source (``tmd_torque.torques.registry``: underscores,
e.g. ``baseline_constant``; the old spellings ``baseline-constant``, ``baseline-scaled``,
``network-observed`` are accepted and printed in the new one); the object is built from the
grasp's ``object_spec``. ``evaluate --methods`` takes either spelling too; the results file
keeps its method keys (``baseline-constant``...: ``tmd_torque.torques.registry.results_key``),
so results written before and after the single registry resume into one another.
"""

from __future__ import annotations

import argparse
import json
import logging

LOG = logging.getLogger(__name__)


def _force(text: str) -> float:
    """A force argument (N) within ``tmd_torque.bounds.FORCE_N`` (one line otherwise)."""
    from tmd_torque.bounds import force_arg
    return force_arg(text)


def _load(args):
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.objects.loader import load_object
    from tmd_torque.torques import canonical_name, get_torque_source

    grasps = load_grasps(args.grasp_file)
    if not grasps:
        raise ValueError(f"{args.grasp_file}: holds no grasps")
    if not (0 <= args.index < len(grasps)):
        raise ValueError(f"--index {args.index} outside 0..{len(grasps) - 1}")
    grasp = grasps[args.index]
    source = get_torque_source(args.torques)
    args.torques = canonical_name(args.torques)
    obj = load_object(grasp.object_spec)
    return grasp, obj, source


def _settings(args):
    from dataclasses import replace

    from tmd_torque.sim.settings import SimSettings

    st = SimSettings()
    if args.hold_time is not None:
        st = replace(st, hold_time_s=args.hold_time)
    return st


def _emit(d: dict, as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(d, indent=1, allow_nan=False))
    else:
        print("\n".join(lines))


def _cmd_run(args: argparse.Namespace) -> int:
    from tmd_torque.sim.protocol import run_grasp

    grasp, obj, source = _load(args)
    res = run_grasp(grasp, obj, source, args.f_g, seed=args.seed, settings=_settings(args))
    d = {"grasp_file": str(args.grasp_file), "index": args.index, "torques": args.torques,
         "object_spec": grasp.object_spec, **res.to_dict()}
    _emit(d, args.json, [
        f"{obj.name} grasp {args.index}, {args.torques}, F_g = {args.f_g:g} N:",
        f"  broke {res.broke}  translation {res.translation_mm:.2f} mm  "
        f"rotation {res.rotation_deg:.2f} deg  max drop {res.max_drop_mm:.2f} mm",
        f"  contacts {res.n_contacts} ({', '.join(res.fingers_in_contact)})  "
        f"sim {res.sim_time_s:.2f} s in {res.wall_time_s:.2f} s wall",
    ])
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from tmd_torque.sim.protocol import sweep

    grasp, obj, source = _load(args)
    res = sweep(grasp, obj, source, args.f_g, args.step, seed=args.seed, settings=_settings(args))
    d = {"grasp_file": str(args.grasp_file), "index": args.index, "torques": args.torques,
         "object_spec": grasp.object_spec, **res.to_dict()}
    fp = "none (broke at every force)" if res.f_prime_n is None else f"{res.f_prime_n:g} N"
    _emit(d, args.json, [
        f"{obj.name} grasp {args.index}, {args.torques}, F_g = {args.f_g:g} N:",
        f"  F'_g = {fp}{'  (held the whole interval)' if res.held_whole_interval else ''}",
        f"  {len(res.forces_n)} forces, sim {res.sim_time_s:.1f} s in {res.wall_time_s:.1f} s wall",
    ])
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.sim import evaluate as ev

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.grasps is None:
        grasps = ev.grasp_set(out / "grasps.json")
    else:
        grasps = load_grasps(args.grasps)
    from tmd_torque.torques import results_key

    cfg = ev.EvalConfig(methods=tuple(results_key(m) for m in args.methods), seed=args.seed,
                        step_n=args.step)
    doc = ev.evaluate(grasps, out, n_grasps=args.n_grasps, config=cfg,
                      max_wall_s=args.max_wall_s)
    summ = ev.summary(doc)
    paths = ev.plots(doc, out) if summ["n_grasps"] else []
    summ["plots"] = [str(p) for p in paths]
    summ["results"] = str(out / ev.RESULTS_NAME)
    if args.json:
        print(json.dumps(summ, indent=1))
    else:
        print(f"{summ['n_grasps']} grasps on {summ['n_objects']} objects "
              f"({summ['n_skipped']} skipped: F_g^max < 0.1 N)")
        for name, m in summ["methods"].items():
            d = m["f_prime_minus_f_g_n"]
            fmt = {k: (None if v is None else round(v, 2)) for k, v in d.items()}
            print(f"  {name}: F'_g - F_g quantiles {fmt}; hold at F_g {m['frac_hold_at_f_g']}; "
                  f"translation q90 {m['translation_mm']['q90']} mm, rotation q90 "
                  f"{m['rotation_deg']['q90']} deg")
        print("plots:", ", ".join(summ["plots"]))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sim`` and its subcommands on the top-level ``subparsers``."""
    sim = subparsers.add_parser("sim", help="MuJoCo evaluation protocol (paper Sec. V)")
    sub = sim.add_subparsers(dest="sim_command", required=True)
    for name, func, help_ in (("run", _cmd_run, "one protocol run of a grasp"),
                              ("sweep", _cmd_sweep, "F'_g sweep of a grasp (Sec. V-B)")):
        p = sub.add_parser(name, help=help_)
        p.add_argument("grasp_file", help="grasp file (tmd_torque/grasps JSON)")
        p.add_argument("--torques", required=True,
                       help="torque source: baseline_constant, baseline_scaled, zero, optimizer, "
                            "network, network_observed, or any registered name (old spellings "
                            "such as baseline-constant accepted)")
        p.add_argument("--f-g", type=_force, required=True, dest="f_g",
                       help="gravitational force magnitude F_g the torques are for (N)")
        p.add_argument("--index", type=int, default=0, help="grasp index in the file")
        p.add_argument("--seed", type=int, default=0, help="seed of the object pose noise")
        p.add_argument("--hold-time", type=float, default=None,
                       help="settle time after the table is removed (s, default 1.0)")
        p.add_argument("--json", action="store_true", help="print the metrics as JSON")
        if name == "sweep":
            p.add_argument("--step", type=_force, default=0.5, help="force step (N)")
        p.set_defaults(func=func)
    from tmd_torque.sim.evaluate import METHODS

    e = sub.add_parser("evaluate", help="validation over many grasps (Sec. V-B Fig. 5, V-C Fig. 7)")
    e.add_argument("--grasps", default=None,
                   help="grasp file (default: the fixed sampled set, cached as OUT/grasps.json)")
    e.add_argument("--out", default="out/eval", help="output folder (results.json, plots)")
    e.add_argument("--n-grasps", type=int, default=100, help="grasps to evaluate")
    e.add_argument("--methods", nargs="+", default=list(METHODS),
                   help="torque sources (either spelling; results keep the keys "
                        "baseline-constant, baseline-scaled, network-observed)")
    e.add_argument("--seed", type=int, default=0, help="seed of F_g and the pose noise")
    e.add_argument("--step", type=_force, default=0.5, help="force step of the F' grid (N)")
    e.add_argument("--max-wall-s", type=float, default=None,
                   help="stop after this many seconds (resume by running again)")
    e.add_argument("--json", action="store_true", help="print the summary as JSON")
    e.set_defaults(func=_cmd_evaluate)
    return sim
