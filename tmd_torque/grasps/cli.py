"""``tmd-torque grasps ...``: sample grasps of an object, inspect grasp files.

``tmd-torque grasps sample OBJECT -o FILE [--seed S] [--candidates N] [--grasp-types T]``
samples grasps (``tmd_torque.grasps.sampler``; T: ``power``, ``auto`` or type names joined by
``+``, ``tmd_torque.grasps.grasp_types``) of the object spec OBJECT
(``tmd_torque.objects.loader``) and writes them atomically to FILE (docs/GRASP_FORMAT.md). On
a terminal, with tqdm installed, a progress bar over the candidates shows the rate and the time
left (``--no-progress``: off). ``tmd-torque grasps info FILE`` validates a grasp file and prints
one line per grasp with its contacts (points within 0.25 mm; Sec. IV-B: 1 mm).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

LOG = logging.getLogger(__name__)


def candidate_progress(total: int, enabled: bool = True):
    """(callback, bar): a tqdm bar over ``total`` candidates (rate, ETA) and the sampler's
    ``progress(done, total)`` callback that advances it; (None, None) when disabled or tqdm is
    not installed. The bar shows only on a terminal (tqdm's ``disable=None``)."""
    if not enabled:
        return None, None
    try:
        from tqdm import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=total, desc="grasp candidates", unit="cand", disable=None, leave=True)

    def advance(done: int, _total: int) -> None:
        bar.update(done - bar.n)

    return advance, bar


def _cmd_sample(args: argparse.Namespace) -> int:
    from tmd_torque.grasps.format import save_grasps
    from tmd_torque.grasps.sampler import SamplerConfig, sample_grasp_set
    from tmd_torque.objects import load_object

    out = Path(args.output)
    if out.is_dir():
        raise ValueError(f"{out} is a directory: give a file name, e.g. {out / 'grasps.json'}")
    if not out.parent.is_dir():
        raise FileNotFoundError(f"output folder {out.parent} does not exist")
    if args.candidates < 1:
        raise ValueError(f"--candidates must be >= 1, got {args.candidates}")
    gtypes = getattr(args, "grasp_types", "power")
    config = SamplerConfig(grasp_types="auto" if gtypes == "auto" else tuple(gtypes.split("+")))
    rng = np.random.default_rng(args.seed)
    obj = load_object(args.object, rng=rng)
    LOG.info("object %s: %.3f kg, extents %s m, mesh %s", obj.spec, obj.mass_kg,
             np.round(obj.extents_m, 3), obj.mesh_status)
    score = {}
    if args.score == "fg-max":
        from tmd_torque.grasps.problem import fg_max_score_fn

        score = {"score_fn": fg_max_score_fn(args.seed), "score_kind": "fg_max_n"}
    progress, bar = candidate_progress(args.candidates, args.progress)
    try:
        grasps, _ = sample_grasp_set(obj, rng, n_candidates=args.candidates, progress=progress,
                                     config=config, **score)
    finally:
        if bar is not None:
            bar.close()
    for g in grasps:
        g.meta["seed"] = args.seed
    save_grasps(out, grasps)
    LOG.info("wrote %d grasps to %s", len(grasps), out)
    if not grasps:
        LOG.warning("no grasp found for %s; try more --candidates", obj.spec)
        return 1
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object

    grasps = load_grasps(args.file)
    print(f"{args.file}: {len(grasps)} grasps")
    kin = HandKinematics()
    objects = {}
    for i, g in enumerate(grasps):
        if g.object_spec not in objects:
            objects[g.object_spec] = load_object(g.object_spec)
        c = grasp_contacts(g, objects[g.object_spec], kin)
        print(f"{i:3d} group {g.group} {g.score_kind} {g.score:.4f} contacts {len(c):2d} "
              f"fingers {','.join(c.fingers_in_contact) or '-'}"
              f"{' palm' if c.palm_in_contact else ''} {g.object_spec}")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``grasps sample`` and ``grasps info`` on the top-level subparsers."""
    p = subparsers.add_parser("grasps", help="sample and inspect grasps (Sec. IV-B)")
    sub = p.add_subparsers(dest="grasps_command", required=True)
    s = sub.add_parser("sample", help="sample grasps of an object and write a grasp file")
    s.add_argument("object", help="object spec, e.g. box:0.06,0.10,0.18 or ycb:005_tomato_soup_can")
    s.add_argument("-o", "--output", required=True, help="grasp file to write (JSON)")
    s.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    s.add_argument("--candidates", type=int, default=512,
                   help="grasp candidates to try (default 512)")
    s.add_argument("--score", choices=("epsilon", "fg-max"), default="epsilon",
                   help="rank grasps by the Ferrari-Canny epsilon (default, fast) or by the "
                        "optimizer's F_g^max (N), the largest weight held within the limits")
    s.add_argument("--grasp-types", default="power",
                   help='grasp types: "power" (default), "auto" (power, precision, tripod and '
                        'lateral by the object\'s extents) or names joined by "+", e.g. '
                        '"precision+tripod" (tmd_torque.grasps.grasp_types)')
    s.add_argument("--no-progress", dest="progress", action="store_false",
                   help="no progress bar (shown on a terminal when tqdm is installed)")
    s.set_defaults(func=_cmd_sample)
    i = sub.add_parser("info", help="validate a grasp file and list its grasps with contacts")
    i.add_argument("file", help="grasp file (JSON)")
    i.set_defaults(func=_cmd_info)
    return p
