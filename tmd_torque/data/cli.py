"""``tmd-torque data``: generate a labelled dataset on Ray, print its card, build observations."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_generate(args: argparse.Namespace) -> int:
    from tmd_torque.data.generate import card, generate
    from tmd_torque.data.labels import LabelConfig

    try:
        extra = {} if args.candidates is None else {"n_candidates": args.candidates}
        if args.contact_threshold_mm is not None:
            extra["contact_threshold_m"] = 1e-3 * args.contact_threshold_mm
        if args.gap_window_mm is not None:
            extra["gap_window_m"] = 1e-3 * args.gap_window_mm
        if args.unit_from_fg_max:
            extra["unit_from_fg_max"] = True
        if args.joint_stiffness is not None:
            extra["joint_stiffness_nm_per_rad"] = args.joint_stiffness
        if args.certify_rtol is not None:
            extra["solver_certify_rtol"] = args.certify_rtol
        if args.displacement_bounds is not None:
            extra["displacement_bounds"] = _displacement_bounds(args.displacement_bounds)
        cfg = LabelConfig(seed=args.seed, labels_per_grasp=args.labels_per_grasp,
                          wrench_labels_per_grasp=args.wrench_labels_per_grasp, **extra)
        doc = generate(args.out, args.objects, args.seed, workers=args.workers,
                       address=args.address, config=cfg, include_ycb=args.ycb == "all",
                       retry_failed=args.retry_failed, max_objects_this_run=args.max_objects,
                       sequence=args.sequence)
    except KeyboardInterrupt:
        print(f"tmd-torque: interrupted; every finished object is saved in {args.out}: run the "
              "same command again to continue", file=sys.stderr)
        return 130
    print(json.dumps(card(doc), indent=1))
    return 0


def _displacement_bounds(values) -> tuple:
    """(dq_max_deg, dv_max_mm, dw_max_deg) from the command line -> LabelConfig's (rad, m, rad);
    0 leaves that part unbounded."""
    import math

    dq, dv, dw = (float(v) for v in values)
    if not all(math.isfinite(v) and v >= 0 for v in (dq, dv, dw)):
        raise ValueError(f"--displacement-bounds must be finite and >= 0, got {values!r}")
    return (math.radians(dq) if dq > 0 else None, 1e-3 * dv if dv > 0 else None,
            math.radians(dw) if dw > 0 else None)


def _cmd_info(args: argparse.Namespace) -> int:
    from tmd_torque.data.generate import card, read_manifest

    doc = read_manifest(args.dir)
    if doc is None:
        raise FileNotFoundError(f"{args.dir}: no dataset manifest")
    out = {"label_config": doc["label_config"], **card(doc)}
    if args.stats:
        from tmd_torque.data.generate import label_statistics

        out["label_statistics"] = label_statistics(args.dir)
    print(json.dumps(out, indent=1))
    return 0


def _cmd_observations(args: argparse.Namespace) -> int:
    from tmd_torque.data.observations import build_observations

    res = build_observations(args.dir, workers=args.workers, address=args.address,
                             check=args.check, sdf_method=args.sdf_method)
    print(json.dumps(res, indent=1))
    return 0


def _cmd_migrate(args: argparse.Namespace) -> int:
    from tmd_torque.data.generate import migrate

    print(json.dumps(migrate(args.dir), indent=1))
    return 0


def _positive(v: str) -> int:
    n = int(v)
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("data", help="training data (Sec. IV-B): generate, info, SDFs")
    sub = p.add_subparsers(dest="data_command", required=True)
    g = sub.add_parser("generate", help="label objects x grasps x F_g on Ray (resumable)")
    g.add_argument("--out", required=True, help="dataset folder (created; rerun to resume)")
    g.add_argument("--objects", type=_positive, required=True,
                   help="objects in the dataset, in total: with --ycb all the 78 YCB objects "
                        "and procedural ones for the rest (so at least 78), with --ycb none "
                        "procedural ones only")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--workers", type=_positive, default=None,
                   help="local Ray CPUs (default: all cores)")
    g.add_argument("--address", default=None, help="Ray cluster address (auto | ray://...)")
    g.add_argument("--candidates", type=_positive, default=None,
                   help="sampler candidates per object (default: LabelConfig's, 256)")
    g.add_argument("--labels-per-grasp", type=_positive, default=4)
    g.add_argument("--contact-threshold-mm", type=float, default=None,
                   help="contact threshold of sampler and labels (mm; default 0.25; ds_v1 and "
                        "ds_v2 were made with 1)")
    g.add_argument("--gap-window-mm", type=float, default=None,
                   help="label with the continuous contact model: every potential point within "
                        "this window (mm, e.g. 3) with its gap (default: off, the threshold)")
    g.add_argument("--unit-from-fg-max", action="store_true",
                   help="take the unit-load optimum from F_g^max's own 1 N solve (one solve per "
                        "grasp less; other labels: default off, docs/DATASET.md)")
    g.add_argument("--certify-rtol", type=float, default=None, metavar="RTOL",
                   help="the solver's certificate for every solve (e.g. 1e-3: a search within "
                        "that share of the rigid bound stops before CMA-ES; other labels: "
                        "default off, the solver's 1e-6; docs/DATASET.md)")
    g.add_argument("--joint-stiffness", type=float, default=None, metavar="NM_PER_RAD",
                   help="label the commanded torques of the joint impedance controller, "
                        "tau_c = J^T f + k_p dq (N m/rad; the simulation's k_p is 5; default: "
                        "off, tau = J^T f)")
    g.add_argument("--displacement-bounds", type=float, nargs=3, default=None,
                   metavar=("DQ_DEG", "DV_MM", "DW_DEG"),
                   help="bound the labels' displacements, |dq_j| <= DQ_DEG, |dv| <= DV_MM per "
                        "axis, |dw| <= DW_DEG per axis (0: that part unbounded; Eq. 3b; "
                        "default: off, free displacements); use with --gap-window-mm")
    g.add_argument("--ycb", choices=("all", "none"), default="all",
                   help="all: every YCB object is in the dataset (default; ds_v1-ds_v3); "
                        "none: procedural objects only")
    g.add_argument("--no-ycb", dest="ycb", action="store_const", const="none",
                   help="the same as --ycb none")
    g.add_argument("--sequence", choices=("proc", "hh"), default="proc",
                   help="procedural objects: proc, the original families (default; ds_v1-ds_v3) "
                        "or hh, the household families (docs/OBJECTS.md; rock, tool and bowl "
                        "held out in family_test)")
    g.add_argument("--wrench-labels-per-grasp", type=int, default=0,
                   help="labels per grasp for a random external wrench (|F| <= 10 N, |T| <= "
                        "0.3 N m about the com; default 0: none, docs/DATASET.md)")
    g.add_argument("--retry-failed", action="store_true")
    g.add_argument("--max-objects", type=_positive, default=None,
                   help="stop after this many objects in this run (rerun to continue)")
    g.set_defaults(func=_cmd_generate)
    i = sub.add_parser("info", help="print the dataset card")
    i.add_argument("dir")
    i.add_argument("--stats", action="store_true",
                   help="also label statistics (reads every shard)")
    i.set_defaults(func=_cmd_info)
    o = sub.add_parser("observations", help="(re)build the SDF observations of a dataset")
    o.add_argument("dir")
    o.add_argument("--workers", type=_positive, default=None)
    o.add_argument("--address", default=None)
    o.add_argument("--check", action="store_true",
                   help="verify regenerated grids against the recorded hashes")
    o.add_argument("--sdf-method", choices=("exact", "fast"), default=None,
                   help="grid method (default: the folder's, else exact; docs/DATASET.md)")
    o.set_defaults(func=_cmd_observations)
    m = sub.add_parser("migrate", help="rewrite version-1 label shards as version 2 (same "
                       "arrays, checked bit for bit; about 30 %% smaller)")
    m.add_argument("dir")
    m.set_defaults(func=_cmd_migrate)
