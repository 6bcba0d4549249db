"""``tmd-torque sim ...``: the simulated evaluation of the paper (Sec. V-A, V-B).

``tmd-torque sim run GRASP_FILE --torques NAME --f-g N [--index I] [--seed S] [--json]``
    one protocol run: close the grasp, apply the source's torques for F_g via Eq. (8), remove
    the table; prints broke, translation (mm), rotation (deg), q_closed, contacts, sim time.
``tmd-torque sim sweep GRASP_FILE --torques NAME --f-g N [--index I] [--step 0.5] [--json]``
    the F'_g sweep: the largest tested F' in [0, F_g + 10 N] the grasp holds.

``tmd-torque sim evaluate [--grasp-set v1|test|family_test|val | --grasps FILE] [--sources S ...]
[--n-grasps 100] [--sensor-noise none|nominal|high] [--workers N | --address A] [--out out/eval]
[--max-wall-s T] [--no-progress]``
    the validation of Sec. V-B/V-C (``tmd_torque.sim.evaluate``): F_g ~ U(0.1, min(20, F_g^max))
    per grasp, F'_g - F_g and the object movement per torque source; results.json
    (resumable; sources can be added to an existing folder later), summary.json, summary.md and
    the Fig. 5 / Fig. 7 plots in the output folder. Grasp sets (``tmd_torque.data.grasp_sets``):
    ``v1`` the fixed benchmark set ``bench/data/grasp_set_v1.json`` (NOT the test split);
    ``test`` test-split objects only (``--n-procedural`` procedural test-range objects and the
    YCB test objects, cached in ``--grasp-file``; ``--sample-only`` only builds it);
    ``family_test`` the family-held-out split (``--n-per-family`` objects of each held-out
    family, cached in ``--grasp-file``, default ``out/grasp_set_family_test.json``); ``val`` the
    sampled grasps of the validation-split objects of ``--dataset`` (for the network's output
    scale: ``--sources optimizer network_x1.00 network_x1.15 ...``, then ``tmd-torque network
    calibrate --from-eval DIR``). ``--workers`` / ``--address``: the grasps (and the test set's
    sampling) as Ray tasks; neither: serial. A results file of another configuration needs
    another ``--out``.
``tmd-torque sim report EVAL_DIR [summary|by-load|by-family|bootstrap|all] [--json FILE]``
    the tables of an evaluation (``tmd_torque.sim.report``): the summary per source, family
    (``--per-object``: and object); the goal numbers per F_g bin (``--edges``); one source
    (``--method``, default optimizer) per family with yield, skip share and the goals missed
    (``--grasps FILE``: with the sampler's yield on the whole set); the
    object-cluster bootstrap (``--n-boot``, ``--reference``).

The support: every command closes a grasp on the support it was planned on, the pedestal
recorded in its ``meta["sim_support"]`` (``sim.settings.support_settings``; the sampler records
it when it plans on one), else the table; ``--pedestal-rim-m R`` sets the pedestal of grasps
that record none and must agree with a recorded one. Like the table, the pedestal is removed
before the weight phase (it is the table's geom, moved down ``table_drop_m``).

``--torques`` names a registered torque source (``tmd_torque.torques.registry``: underscores,
e.g. ``baseline_constant``; the old spellings ``baseline-constant``, ``baseline-scaled``,
``network-observed`` are accepted and printed in the new one); the object is built from the
grasp's ``object_spec``. ``evaluate --sources`` (or ``--methods``) takes either spelling too;
the results file keeps its method keys (``baseline-constant``...:
``tmd_torque.torques.registry.results_key``), so results written before and after the single
registry resume into one another.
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


def _noise_level(text: str) -> str:
    """argparse ``type=`` of a sensor-noise level name (``ArgumentTypeError`` naming the
    levels otherwise: argparse prints one line and exits 2)."""
    from tmd_torque.perception.noise import SensorNoise

    try:
        return SensorNoise.from_level(text).level
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from exc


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


def _settings(args, grasp):
    from dataclasses import replace

    from tmd_torque.sim.settings import SimSettings, support_settings

    st = SimSettings()
    if args.hold_time is not None:
        st = replace(st, hold_time_s=args.hold_time)
    return support_settings([grasp], st, args.pedestal_rim_m)


def _emit(d: dict, as_json: bool, lines: list[str]) -> None:
    if as_json:
        print(json.dumps(d, indent=1, allow_nan=False))
    else:
        print("\n".join(lines))


def _cmd_run(args: argparse.Namespace) -> int:
    from tmd_torque.sim.protocol import run_grasp

    grasp, obj, source = _load(args)
    res = run_grasp(grasp, obj, source, args.f_g, seed=args.seed, settings=_settings(args, grasp))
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
    res = sweep(grasp, obj, source, args.f_g, args.step, seed=args.seed,
                settings=_settings(args, grasp))
    d = {"grasp_file": str(args.grasp_file), "index": args.index, "torques": args.torques,
         "object_spec": grasp.object_spec, **res.to_dict()}
    fp = "none (broke at every force)" if res.f_prime_n is None else f"{res.f_prime_n:g} N"
    _emit(d, args.json, [
        f"{obj.name} grasp {args.index}, {args.torques}, F_g = {args.f_g:g} N:",
        f"  F'_g = {fp}{'  (held the whole interval)' if res.held_whole_interval else ''}",
        f"  {len(res.forces_n)} forces, sim {res.sim_time_s:.1f} s in {res.wall_time_s:.1f} s wall",
    ])
    return 0


#: the default cache files of the sampled grasp sets (``--grasp-file``)
DEFAULT_SET_FILES = {"test": "out/grasp_set_test.json",
                     "family_test": "out/grasp_set_family_test.json"}


def _grasps_for(args):
    """(grasps, grasp file) of ``evaluate``: ``--grasps FILE``, else the ``--grasp-set``."""
    from pathlib import Path

    from tmd_torque.data import grasp_sets
    from tmd_torque.grasps.format import load_grasps

    if args.grasps is not None:
        return load_grasps(args.grasps), Path(args.grasps)
    v1 = grasp_sets.V1_GRASP_FILE if grasp_sets.V1_GRASP_FILE.is_file() \
        else Path(args.out) / "grasps.json"  # outside a source checkout: cached in OUT
    return grasp_sets.load_grasp_set(
        args.grasp_set, v1_file=v1, datasets=args.dataset,
        test_file=args.grasp_file if args.grasp_file is not None
        else DEFAULT_SET_FILES.get(args.grasp_set),
        n_procedural=args.n_procedural, n_ycb=args.n_ycb, n_per_family=args.n_per_family,
        n_candidates=args.n_candidates, workers=args.workers,
        address=args.address, progress=not args.no_progress)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import time
    from dataclasses import replace
    from pathlib import Path

    from tmd_torque import parallel
    from tmd_torque.atomic import atomic_write_text
    from tmd_torque.sim import evaluate as ev
    from tmd_torque.sim import figures, report
    from tmd_torque.sim.results import RESULTS_NAME
    from tmd_torque.sim.settings import SimSettings, support_settings
    from tmd_torque.torques import results_key

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.n_grasps < 1:
        raise ValueError(f"--n-grasps must be >= 1, got {args.n_grasps}")
    logging.getLogger("tmd_torque.sim.protocol").setLevel(logging.ERROR)
    out = Path(args.out)
    t0 = time.perf_counter()
    grasps, grasp_file = _grasps_for(args)
    t_set = time.perf_counter() - t0
    if args.sample_only:
        objs = {g.meta.get("object_id", g.object_spec) for g in grasps}
        print(json.dumps({"grasp_file": None if grasp_file is None else str(grasp_file),
                          "n_grasps": len(grasps), "n_objects": len(objs), "wall_s": t_set},
                         indent=1))
        return 0
    settings = SimSettings()
    if args.noslip_iterations is not None:
        settings = replace(settings, noslip_iterations=args.noslip_iterations)
    # the support the grasps were planned on (their meta["sim_support"]: a pedestal), else
    # --pedestal-rim-m, else the table
    settings = support_settings(grasps, settings, args.pedestal_rim_m)
    cfg = ev.EvalConfig(methods=tuple(results_key(m) for m in args.sources), seed=args.seed,
                        step_n=args.step, settings=settings, sensor_noise=args.sensor_noise)
    t0 = time.perf_counter()
    doc = ev.evaluate(grasps, out, n_grasps=args.n_grasps, config=cfg,
                      max_wall_s=args.max_wall_s,
                      executor=parallel.executor_for(args.workers, args.address),
                      progress=not args.no_progress)
    wall = time.perf_counter() - t0
    summ = report.summary(doc)
    summ["plots"] = ([str(p) for p in figures.evaluation_plots(doc, out)]
                     if summ["n_grasps"] else [])
    summ["results"] = str(out / RESULTS_NAME)
    recs = report.evaluated_records(doc)
    summ["grasp_set"] = "file" if args.grasps is not None else args.grasp_set
    summ["wall_s_grasp_set"] = t_set
    summ["wall_s_this_run"] = wall
    summ["wall_s_per_grasp_recorded"] = (sum(r["wall_time_s"] for r in recs) / len(recs)
                                         if recs else None)
    atomic_write_text(out / "summary.json", json.dumps(summ, indent=1))
    atomic_write_text(out / "summary.md", report.summary_markdown(summ))
    if args.json:
        print(json.dumps(summ, indent=1))
        return 0
    brief = {k: summ[k] for k in ("n_grasps", "n_skipped", "n_objects", "methods", "runs",
                                  "plots", "wall_s_this_run", "wall_s_per_grasp_recorded")}
    print(json.dumps(brief, indent=1))
    print(report.summary_markdown(summ, per_object=False))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from tmd_torque.atomic import atomic_write_text
    from tmd_torque.sim import report
    from tmd_torque.sim.results import RESULTS_NAME, load_results
    from tmd_torque.torques import results_key

    doc = load_results(Path(args.eval_dir) / RESULTS_NAME)
    numbers: dict = {}
    parts = []
    if args.what in ("summary", "all"):
        numbers["summary"] = report.summary(doc)
        parts.append(report.summary_markdown(numbers["summary"],
                                             per_object=args.per_object).rstrip("\n"))
    if args.what in ("by-load", "all"):
        edges = tuple(args.edges)
        if len(edges) < 2 or any(b <= a for a, b in zip(edges[:-1], edges[1:], strict=True)):
            raise ValueError("--edges must be at least two increasing forces (N)")
        numbers["by_load"] = report.by_load(doc, edges)
        parts.append(report.by_load_markdown(doc, edges))
    method = results_key(args.method)
    if args.what == "by-family" or (args.what == "all" and method in report.sources_present(doc)):
        from tmd_torque.grasps.format import load_grasps

        grasps = load_grasps(args.grasps) if args.grasps is not None else None
        numbers["by_family"] = report.by_family(doc, method, grasps)
        parts.append(report.by_family_markdown(numbers["by_family"]))
    if args.what in ("bootstrap", "all"):
        numbers["bootstrap"] = report.bootstrap(doc, n_boot=args.n_boot, seed=args.seed,
                                                level=args.level, reference=args.reference)
        parts.append(report.bootstrap_markdown(numbers["bootstrap"]))
    print("\n\n".join(parts))
    if args.json is not None:
        atomic_write_text(Path(args.json), json.dumps(
            numbers if args.what == "all" else next(iter(numbers.values())), indent=1))
    return 0


#: ``--pedestal-rim-m``: the support of grasps that do not record theirs
PEDESTAL_HELP = ("the object stands on a pedestal leaving this rim (m; SimSettings.pedestal_rim_m) "
                 "instead of the table; default: the support recorded in the grasps' "
                 "meta['sim_support'] (the sampler's pedestal), else the table")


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
        p.add_argument("--pedestal-rim-m", type=float, default=None, dest="pedestal_rim_m",
                       help=PEDESTAL_HELP)
        if name == "sweep":
            p.add_argument("--step", type=_force, default=0.5, help="force step (N)")
        p.set_defaults(func=func)
    from tmd_torque.data.grasp_sets import GRASP_SETS
    from tmd_torque.sim.evaluate import METHODS
    from tmd_torque.sim.report import LOAD_EDGES_N

    e = sub.add_parser("evaluate", help="validation over many grasps (Sec. V-B Fig. 5, V-C Fig. 7)")
    e.add_argument("--grasp-set", choices=GRASP_SETS, default="v1",
                   help="v1: the fixed benchmark set (bench/data/grasp_set_v1.json); test: "
                        "test-split objects only (cached in --grasp-file); family_test: "
                        "objects of the held-out families only (rock, tool, bowl; cached in "
                        "--grasp-file); val: the sampled "
                        "grasps of the validation-split objects of --dataset")
    e.add_argument("--grasps", default=None,
                   help="a grasp file to evaluate instead of --grasp-set")
    e.add_argument("--dataset", nargs="+", default=["data/ds_v3"],
                   help="--grasp-set val: the dataset(s) whose validation-split grasps to use")
    e.add_argument("--grasp-file", default=None,
                   help="--grasp-set test / family_test: cache of the sampled grasp set "
                        "(default out/grasp_set_test.json, out/grasp_set_family_test.json)")
    e.add_argument("--n-procedural", type=int, default=40,
                   help="--grasp-set test: procedural test-range objects")
    e.add_argument("--n-ycb", type=int, default=None,
                   help="--grasp-set test: only the first N YCB test objects (default all)")
    e.add_argument("--n-per-family", type=int, default=40,
                   help="--grasp-set family_test: objects per held-out family (40: about 600 "
                        "grasps at the measured 5 per object, docs/GROUND_TRUTH.md)")
    e.add_argument("--n-candidates", type=int, default=256,
                   help="--grasp-set test / family_test: sampler candidates per object (as "
                        "the dataset)")
    e.add_argument("--sample-only", action="store_true", help="only build the grasp set")
    e.add_argument("--out", default="out/eval",
                   help="output folder (results.json, summary.json, summary.md, plots)")
    e.add_argument("--n-grasps", type=int, default=100, help="grasps to evaluate")
    e.add_argument("--sources", "--methods", nargs="+", default=list(METHODS), dest="sources",
                   help="torque sources (either spelling; results keep the keys "
                        "baseline-constant, baseline-scaled, network-observed)")
    e.add_argument("--seed", type=int, default=0, help="seed of F_g and the pose noise")
    e.add_argument("--step", type=_force, default=0.5, help="force step of the F' grid (N)")
    e.add_argument("--pedestal-rim-m", type=float, default=None, dest="pedestal_rim_m",
                   help=PEDESTAL_HELP)
    e.add_argument("--noslip-iterations", type=int, default=None,
                   help="MuJoCo noslip iterations (default: SimSettings')")
    e.add_argument("--sensor-noise", default="none", type=_noise_level,
                   help="sensor-noise level of the network sources' inputs: none, nominal, "
                        "high (tmd_torque.perception.noise; docs/SENSOR_NOISE.md); recorded "
                        "in the results' configuration")
    e.add_argument("--workers", type=int, default=None,
                   help="run the grasps (and the test set's sampling) as Ray tasks on a local "
                        "instance with N CPUs")
    e.add_argument("--address", default=None, help="Ray cluster address (e.g. auto)")
    e.add_argument("--max-wall-s", type=float, default=None,
                   help="stop after this many seconds (resume by running again)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument("--json", action="store_true", help="print the whole summary as JSON")
    e.set_defaults(func=_cmd_evaluate)
    r = sub.add_parser("report", help="tables of an evaluation's results.json: summary, "
                                      "by load, object-cluster bootstrap")
    r.add_argument("eval_dir", help="output folder of sim evaluate (holds results.json)")
    r.add_argument("what", nargs="?", choices=("summary", "by-load", "by-family", "bootstrap",
                                                "all"),
                   default="summary")
    r.add_argument("--per-object", action="store_true", help="summary: per-object rows too")
    r.add_argument("--edges", type=float, nargs="+", default=list(LOAD_EDGES_N),
                   help="by-load: F_g bin edges (N)")
    r.add_argument("--method", default="optimizer",
                   help="by-family: the torque source of the table (either spelling; "
                        "all: the table only where the source has records)")
    r.add_argument("--grasps", default=None,
                   help="by-family: the evaluated grasp file (e.g. the --grasp-file of "
                        "evaluate): adds the sampler's yield on all of the set's objects")
    r.add_argument("--n-boot", type=int, default=2000, help="bootstrap: replicates")
    r.add_argument("--seed", type=int, default=0, help="bootstrap: seed of the redraws")
    r.add_argument("--level", type=float, default=0.9, help="bootstrap: interval level")
    r.add_argument("--reference", default="baseline-scaled",
                   help="bootstrap: the source the others are compared with")
    r.add_argument("--json", default=None, help="also write the numbers to this file")
    r.set_defaults(func=_cmd_report)
    return sim
