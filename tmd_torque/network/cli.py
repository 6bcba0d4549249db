"""``tmd-torque network``: train, ship, predict, accuracy on a split, latency bench."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tmd_torque.bounds import force_arg
from tmd_torque.network.serving import DEFAULT_RUNTIME, RUNTIMES


def _cmd_train(args: argparse.Namespace) -> int:
    from tmd_torque.network.train import TrainConfig, train

    cfg = TrainConfig(net=args.net, steps=args.steps, batch=args.batch, lr=args.lr,
                      seed=args.seed, eval_every=args.eval_every, threads=args.threads,
                      held_only=not args.all_labels, weight_decay=args.weight_decay,
                      observed_fraction=args.observed_fraction, loss=args.loss,
                      dropout=args.dropout, ema=args.ema, train_fraction=args.train_fraction)
    doc = train(args.data, args.out, cfg, max_wall_s=args.max_wall_s)
    best = doc["best"] or {}
    print(json.dumps({"step": doc["step"], "finished": doc["finished"], "n_train": doc["n_train"],
                      "n_val": doc["n_val"], "best_step": best.get("step"),
                      "val_mae_exact_nm": best.get("val_exact", {}).get("mae_nm"),
                      "val_mae_observed_nm": best.get("val_observed", {}).get("mae_nm"),
                      "weights": str(Path(args.out) / "best.safetensors")}, indent=1))
    return 0


def _cmd_ship(args: argparse.Namespace) -> int:
    """The run's best weights, stored in float16 (half the size), as the package's weights."""
    import torch

    from tmd_torque.network.weights import (
        CARD_FORMAT,
        DEFAULT_NAME,
        WEIGHTS_DIR,
        load_weights,
        save_weights,
    )

    model, card = load_weights(Path(args.run) / "best")  # hash-checked before anything is written
    keep = {k: v for k, v in card.items() if k not in (
        "format", "version", "config", "x_mean", "x_std", "weights_file", "sha256",
        "stored_dtype")}
    keep["shipped_from"] = str(Path(args.run) / "best.safetensors")
    save_weights(model, WEIGHTS_DIR / DEFAULT_NAME, keep, dtype=torch.float16)
    shipped, card2 = load_weights()
    assert card2["format"] == CARD_FORMAT
    diff = max(float((a - b).abs().max()) for a, b in zip(
        model.state_dict().values(), shipped.state_dict().values(), strict=True))
    print(json.dumps({"shipped": str(WEIGHTS_DIR / DEFAULT_NAME), "sha256": card2["sha256"],
                      "max_abs_weight_change_float16": diff}, indent=1))
    return 0


def choose_scale(summary: dict, sha256: str, hold_margin: float = 0.05) -> dict:
    """The output scale chosen from a simulated evaluation on the VALIDATION split
    (``tmd-torque sim evaluate --grasp-set val --sources optimizer network_x<s> ...``):

        s* = argmax_s  tight(s)   subject to   hold(s) >= hold(optimizer) - m,

    tight(s) the tight-hold share (held at F_g and F'_g <= F_g + max(1 N, 0.25 F_g),
    ``sim.report.tight_hold``; it replaced the share with |F'_g - F_g| <= 1 N, which rewarded
    dropping light objects just above F_g)

    over the ``network_x<s>`` sources of ``summary`` (``sim.report.summary`` of the results,
    with ``source_ids`` of the results file under ``"source_ids"``), the smallest s on ties;
    m = ``hold_margin`` (0.05: half of the goal's 10-point allowance, for the step from the
    validation to unseen objects). If no scale holds that often, the one that holds most.
    ValueError if the evaluation lacks the optimizer or scaled sources, or was made with
    other weights than ``sha256``."""
    from tmd_torque.torques.registry import SCALED_NETWORK

    def records(st: dict) -> int:
        """A source's records of the evaluated grasps: its errors (no torques) count too."""
        return st["n"] + st.get("n_error", 0)

    methods = summary["methods"]
    if "optimizer" not in methods or not methods["optimizer"]["n"]:
        raise ValueError("the evaluation has no optimizer results (the reference hold rate)")
    ids = summary.get("source_ids", {})
    rows = []
    for name, st in methods.items():
        m = SCALED_NETWORK.match(name)
        if m is None or m.group(1) != "network" or not st["n"]:
            continue
        if sha256 not in str(ids.get(name, "")):
            raise ValueError(f"{name} was evaluated with other weights ({ids.get(name)}), "
                             f"not sha256 {sha256}")
        rows.append({"source": name, "output_scale": float(m.group(2)),
                     "n": records(st),
                     "hold": st["frac_hold_at_f_g"], "tight_hold": st["frac_tight_hold"],
                     "f_prime_minus_f_g_q50_n": st["f_prime_minus_f_g_n"]["q50"]
                     if st["f_prime_minus_f_g_n"] else None,
                     "translation_q90_mm": (st["translation_mm"] or {}).get("q90"),
                     "rotation_q90_deg": (st["rotation_deg"] or {}).get("q90")})
    if not rows:
        raise ValueError("the evaluation has no network_x<s> sources")
    if len({r["n"] for r in rows} | {records(methods["optimizer"])}) != 1:  # the same grasps
        raise ValueError("the sources were evaluated on different numbers of grasps: finish "
                         "the evaluation first")
    ref = methods["optimizer"]["frac_hold_at_f_g"]
    ok = [r for r in rows if r["hold"] >= ref - hold_margin]
    if ok:
        best = min(ok, key=lambda r: (-r["tight_hold"], r["output_scale"]))
        rule = f"max tight-hold share with hold >= optimizer {ref:.3f} - {hold_margin}"
    else:
        best = min(rows, key=lambda r: (-r["hold"], r["output_scale"]))
        rule = f"no scale holds >= optimizer {ref:.3f} - {hold_margin}: the one holding most"
    return {"output_scale": best["output_scale"], "method": "simulated", "split": "val",
            "rule": rule, "optimizer_hold": ref, "hold_margin": hold_margin,
            "n_grasps": best["n"], "candidates": sorted(rows, key=lambda r: r["output_scale"])}


def _cmd_calibrate(args: argparse.Namespace) -> int:
    import numpy as np

    from tmd_torque.atomic import atomic_write_text
    from tmd_torque.network.runtime import OUTPUT_SCALE_RANGE
    from tmd_torque.network.train import load_data, predict
    from tmd_torque.network.weights import load_weights, weights_paths

    if args.from_eval is not None:
        from tmd_torque.sim.report import summary
        from tmd_torque.sim.results import RESULTS_NAME, load_results

        model, card = load_weights(args.weights)
        doc = load_results(Path(args.from_eval) / RESULTS_NAME)
        summ = summary(doc)
        summ["source_ids"] = doc.get("source_ids", {})
        card["calibration"] = {**choose_scale(summ, card["sha256"], args.hold_margin),
                               "eval": str(args.from_eval)}
        _, card_path = weights_paths(args.weights)
        atomic_write_text(card_path, json.dumps(card, indent=1))
        load_weights(args.weights)  # still loads
        print(json.dumps(card["calibration"], indent=1))
        return 0
    if args.data is None:
        raise ValueError("give --data (quantile calibration) or --from-eval")
    if not 0.5 <= args.quantile < 1.0:
        raise ValueError(f"--quantile must be in [0.5, 1), got {args.quantile}")
    model, card = load_weights(args.weights)
    data = load_data(args.data, ("val",), held_only=True)
    pred = predict(model, data, False)
    r = np.linalg.norm(data.tau_nm, axis=1) / np.maximum(np.linalg.norm(pred, axis=1), 1e-9)
    s = float(np.clip(np.quantile(r, args.quantile), *OUTPUT_SCALE_RANGE))
    card["calibration"] = {"output_scale": s, "quantile": args.quantile, "split": "val",
                           "n_labels": int(data.n), "ratio_q50": float(np.median(r)),
                           "dataset_hash": data.dataset_hash}
    _, card_path = weights_paths(args.weights)
    atomic_write_text(card_path, json.dumps(card, indent=1))
    load_weights(args.weights)  # still loads
    print(json.dumps(card["calibration"], indent=1))
    return 0


def _cmd_predict(args: argparse.Namespace) -> int:
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.network.model import pose_features
    from tmd_torque.network.runtime import NetworkPredictor
    from tmd_torque.objects import load_object
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object, sdf_for_observed
    from tmd_torque.torques.adapter import T_hand_object as _T_hand_object

    grasps = load_grasps(args.grasp_file)
    if not 0 <= args.index < len(grasps):
        raise ValueError(f"--index {args.index} out of range: the file has {len(grasps)} grasps")
    g = grasps[args.index]
    if not (args.f_g > 0 and args.f_g < 1e3):
        raise ValueError(f"--f-g must be in (0, 1000) N, got {args.f_g}")
    obj = load_object(g.object_spec)
    T = _T_hand_object(g.p_object_hand_m, g.quat_xyzw_object_hand)
    if args.sdf == "observed":
        from tmd_torque.perception.single_view import complete_object

        sdf = sdf_for_observed(complete_object(obj.mesh, obj.spec)[0], T, DEFAULT_GRID)
    else:
        sdf = sdf_for_object(obj.mesh, T, DEFAULT_GRID)
    net = NetworkPredictor(args.weights, runtime=args.runtime)
    out = net.predict(sdf, pose_features(g.p_object_hand_m, g.quat_xyzw_object_hand), g.q_rad,
                      args.f_g)
    doc = {"tau_nm": [float(v) for v in out.tau_nm], "f_g_n": args.f_g, "sdf": args.sdf,
           "compute_time_s": out.compute_s, "runtime": args.runtime, "weights_sha256": net.sha256}
    print(json.dumps(doc, indent=1) if args.json else
          " ".join(f"{v:+.4f}" for v in out.tau_nm) + f"  ({1e3 * out.compute_s:.2f} ms)")
    return 0


def _cmd_accuracy(args: argparse.Namespace) -> int:
    from tmd_torque.network.evaluate import accuracy_table

    doc = accuracy_table(args.data, args.split, weights=args.weights)
    if args.out:
        from tmd_torque.atomic import atomic_write_text

        atomic_write_text(args.out, json.dumps(doc, indent=1))
    print(json.dumps(doc["summary"], indent=1))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from tmd_torque.network.evaluate import latency_table

    doc = latency_table(args.weights, n=args.n, repeats=args.repeats, threads=args.threads)
    print(json.dumps(doc, indent=1))
    return 0


#: choices of --net, spelled out so that building the parser needs no torch import (a test checks
#: them against ``model.CONFIGS``); --runtime's are ``serving.RUNTIMES`` (torch-free)
NETS = ("cpu", "cpu-contact", "cpu-contact-force", "paper")
RUNTIME_CHOICES = RUNTIMES
LOSS_CHOICES = ("tau", "linear", "unit")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("network", help="the torque network (Sec. IV)")
    sub = p.add_subparsers(dest="network_command", required=True)
    t = sub.add_parser("train", help="train on a dataset (resumable: rerun the same command)")
    t.add_argument("--data", required=True, nargs="+",
                   help="dataset folder(s) (tmd-torque data generate); several are concatenated")
    t.add_argument("--out", required=True, help="run folder (checkpoint, best weights, metrics)")
    t.add_argument("--net", choices=NETS, default="cpu")
    t.add_argument("--steps", type=int, default=8000)
    t.add_argument("--batch", type=int, default=64)
    t.add_argument("--lr", type=float, default=1e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--weight-decay", type=float, default=0.0, help="Adam's L2 weight decay")
    t.add_argument("--train-fraction", type=float, default=1.0,
                   help="train on this share of the training objects (a fixed subset by the "
                        "hash of the object id; for learning curves)")
    t.add_argument("--dropout", type=float, default=0.0,
                   help="dropout after the head's hidden layers (training only)")
    t.add_argument("--ema", type=float, default=0.0,
                   help="decay of an exponential moving average of the weights, which are then "
                        "the ones validated and kept (0: none)")
    t.add_argument("--loss", choices=LOSS_CHOICES, default="tau",
                   help="L2 on tau (the paper's), on tau / F_g (unit: every label weighted alike) "
                        "or between them (linear: weight 1 / F_g)")
    t.add_argument("--observed-fraction", type=float, default=0.5,
                   help="probability of the observed SDF for a sample whose grasp has one")
    t.add_argument("--eval-every", type=int, default=500)
    t.add_argument("--threads", type=int, default=2)
    t.add_argument("--all-labels", action="store_true",
                   help="train on every optimal label, not only those that held in the sim")
    t.add_argument("--max-wall-s", type=float, default=None,
                   help="stop after this many seconds (rerun to resume)")
    t.set_defaults(func=_cmd_train)
    s = sub.add_parser("ship", help="copy a run's best weights to the package's weights/")
    s.add_argument("run")
    s.set_defaults(func=_cmd_ship)
    c = sub.add_parser("calibrate", help="the output scale, from the validation split")
    c.add_argument("--data", nargs="+", help="dataset folder(s): the quantile calibration")
    c.add_argument("--weights", default=None, help="weights base path (default: shipped)")
    c.add_argument("--quantile", type=float, default=0.75)
    c.add_argument("--from-eval", default=None,
                   help="instead: choose among the network_x<s> sources of this simulated "
                        "evaluation folder of the validation split (choose_scale)")
    c.add_argument("--hold-margin", type=float, default=0.05,
                   help="--from-eval: hold at least the optimizer's share minus this")
    c.set_defaults(func=_cmd_calibrate)
    pr = sub.add_parser("predict", help="12 torques for a grasp of a grasp file")
    pr.add_argument("grasp_file")
    pr.add_argument("--index", type=int, default=0)
    pr.add_argument("--f-g", type=force_arg, required=True, help="gravity magnitude (N)")
    pr.add_argument("--sdf", choices=("exact", "observed"), default="exact")
    pr.add_argument("--weights", default=None, help="weights base path (default: shipped)")
    pr.add_argument("--runtime", choices=RUNTIME_CHOICES, default=DEFAULT_RUNTIME,
                    help=f"inference runtime of the encoder (default {DEFAULT_RUNTIME}: the "
                         "node's and the simulation's)")
    pr.add_argument("--json", action="store_true")
    pr.set_defaults(func=_cmd_predict)
    a = sub.add_parser("accuracy", help="torque accuracy vs the optimizer labels of a split")
    a.add_argument("--data", required=True, nargs="+", help="dataset folder(s)")
    a.add_argument("--split", default="test", choices=("train", "val", "test"))
    a.add_argument("--weights", default=None)
    a.add_argument("--out", default=None, help="write the full table as JSON")
    a.set_defaults(func=_cmd_accuracy)
    b = sub.add_parser("bench", help="batch-1 latency of every runtime (p50/p99)")
    b.add_argument("--weights", default=None)
    b.add_argument("-n", type=int, default=300)
    b.add_argument("--repeats", type=int, default=3)
    b.add_argument("--threads", type=int, default=1)
    b.set_defaults(func=_cmd_bench)
