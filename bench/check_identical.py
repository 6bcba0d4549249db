"""Behaviour check: the label generator's and the evaluation's outputs, bit for bit.

Computes, through the package's real code paths,

* ``labels``: ``tmd_torque.data.labels.label_object`` of a fixed set of procedural objects
  (``split.procedural_entry`` of ``LABEL_OBJECTS``) with a small ``LabelConfig`` (few sampler
  candidates, two labels per grasp): every array of the label shard;
* ``grasp_set``: ``sample_object_grasps`` of one test-split object with few candidates (the
  test-split grasp set's per-object step);
* ``evaluation``: ``tmd_torque.sim.evaluate.evaluate`` of ``EVAL_GRASPS`` grasps of the
  committed benchmark set ``bench/data/grasp_set_v1.json`` (round-robin order) for the sources
  optimizer, baseline-scaled and baseline-constant: the results document;

canonicalises them (JSON with sorted keys; every float written as its ``repr``, so that a
difference in the last bit shows; NaN/inf as text; arrays with dtype and shape; wall-time fields
(``wall_time_s``, ``wall_s``, ``times``, ``started_utc``) and the run log dropped) and compares
them, part by part, with the golden file ``test/data/behaviour_golden.json`` (SHA-256 of each
part's canonical text, and the first differing values where one differs).

    OMP_NUM_THREADS=1 python bench/check_identical.py            # check (exit 1 on a difference)
    OMP_NUM_THREADS=1 python bench/check_identical.py --write    # regenerate the golden file
    OMP_NUM_THREADS=1 python bench/check_identical.py --workers 2   # evaluation on Ray

``--workers N`` / ``--address A`` run the evaluation through the Ray engine instead of the
serial one; its results must equal the serial golden (a grasp's record depends on the grasp,
its index and the configuration only).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "test" / "data" / "behaviour_golden.json"
GRASP_SET_V1 = ROOT / "bench" / "data" / "grasp_set_v1.json"

#: procedural objects of the label check (train-range indices of ``split.procedural_entry``)
LABEL_OBJECTS = (3, 11, 20)
LABEL_CONFIG = dict(seed=0, n_candidates=32, labels_per_grasp=2, fg_max_solves=4)
#: test-split object and settings of the grasp-set check
GRASP_SET_OBJECT = "ycb:005_tomato_soup_can"
GRASP_SET_SETTINGS = dict(kind="test-split", version=2, seed=0, n_candidates=8,
                          min_contacts=1, max_contacts=40, min_grasps_per_object=0,
                          max_candidates=8)
EVAL_GRASPS = 3
EVAL_SOURCES = ("optimizer", "baseline-scaled", "baseline-constant")
EVAL_CONFIG = dict(seed=0, step_n=1.0, extra_n=3.0)
#: fields that measure the machine, not the behaviour
WALL_KEYS = {"wall_time_s", "wall_s", "times", "started_utc"}


def canonical(x):
    """``x`` as JSON-able data with every float as its repr (module docstring)."""
    if isinstance(x, dict):
        return {str(k): canonical(v) for k, v in x.items() if k not in WALL_KEYS}
    if isinstance(x, (list, tuple)):
        return [canonical(v) for v in x]
    if isinstance(x, np.ndarray):
        return {"dtype": x.dtype.str, "shape": list(x.shape),
                "values": canonical(x.ravel().tolist())}
    if isinstance(x, np.generic):
        return canonical(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        return {"float": repr(x)} if not math.isfinite(x) else repr(x)
    raise TypeError(f"cannot canonicalise {type(x).__name__}")


def digest(part) -> str:
    return hashlib.sha256(json.dumps(part, sort_keys=True).encode("utf-8")).hexdigest()


def labels_part() -> dict:
    from tmd_torque.data import split
    from tmd_torque.data.labels import LabelConfig, label_object

    cfg = LabelConfig(**LABEL_CONFIG)
    out = {}
    for k in LABEL_OBJECTS:
        entry = split.procedural_entry(k)
        arrays, summary = label_object(entry, cfg)
        arrays = dict(arrays)
        # the summary's JSON holds the wall times: compare its other fields
        arrays["summary_json"] = json.loads(str(arrays["summary_json"]))
        out[entry.object_id] = canonical({"arrays": arrays, "summary": summary})
    return out


def _sample_object_grasps():
    try:  # the grasp sets' home after the re-layering
        from tmd_torque.data.grasp_sets import sample_object_grasps
    except ImportError:
        from tmd_torque.sim.evaluate import sample_object_grasps
    return sample_object_grasps


def grasp_set_part() -> dict:
    from tmd_torque.data.split import ObjectEntry

    entry = ObjectEntry(object_id="ycb-005_tomato_soup_can", spec=GRASP_SET_OBJECT, split="test",
                        family="ycb")
    res = _sample_object_grasps()(entry.to_dict(), dict(GRASP_SET_SETTINGS), 0)
    return canonical(res)


def evaluation_part(workers: int | None = None, address: str | None = None) -> dict:
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.sim import evaluate as ev

    grasps = load_grasps(GRASP_SET_V1)
    cfg = ev.EvalConfig(methods=EVAL_SOURCES, **EVAL_CONFIG)
    with tempfile.TemporaryDirectory() as tmp:
        kw = {}
        if workers is not None or address is not None:
            import inspect

            if "executor" in inspect.signature(ev.evaluate).parameters:  # one runner
                from tmd_torque.parallel import RayExecutor

                kw = {"executor": RayExecutor(workers, address)}
            else:  # the base code's runner
                kw = {"workers": workers, "address": address}
        doc = ev.evaluate(grasps, tmp, n_grasps=EVAL_GRASPS, config=cfg, **kw)
        on_disk = json.loads((Path(tmp) / "results.json").read_text(encoding="utf-8"))
    if on_disk["grasps"] != json.loads(json.dumps(doc["grasps"])):
        raise RuntimeError("results.json differs from the returned document")
    doc = {k: v for k, v in on_disk.items() if k not in ("runs", "grasp_ids")}
    return canonical(doc)


def compute(workers=None, address=None) -> dict:
    parts = {"labels": labels_part(), "grasp_set": grasp_set_part(),
             "evaluation": evaluation_part(workers, address)}
    return {"sha256": {k: digest(v) for k, v in parts.items()}, "parts": parts}


def first_differences(a, b, where="", out=None, limit=10) -> list[str]:
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}/{k}: only in {'golden' if k in a else 'now'}")
            else:
                first_differences(a[k], b[k], f"{where}/{k}", out, limit)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            first_differences(x, y, f"{where}[{i}]", out, limit)
    elif a != b:
        out.append(f"{where}: golden {str(a)[:80]} != now {str(b)[:80]}")
    return out


def check(now: dict, golden: dict) -> list[str]:
    """Lines naming every part whose hash differs (with its first differing values)."""
    bad = []
    for name, h in golden["sha256"].items():
        if now["sha256"].get(name) != h:
            bad.append(f"{name}: sha256 {now['sha256'].get(name)} != golden {h}")
            bad += ["  " + s for s in first_differences(golden["parts"][name],
                                                        now["parts"][name])]
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="regenerate the golden file")
    ap.add_argument("--golden", type=Path, default=GOLDEN)
    ap.add_argument("--workers", type=int, default=None, help="evaluation on local Ray")
    ap.add_argument("--address", default=None, help="evaluation on the Ray cluster at A")
    args = ap.parse_args(argv)
    import logging

    logging.getLogger("tmd_torque").setLevel(logging.ERROR)
    now = compute(args.workers, args.address)
    if args.write:
        from tmd_torque.atomic import atomic_write_text

        atomic_write_text(args.golden, json.dumps(now, indent=0, sort_keys=True) + "\n")
        print(json.dumps(now["sha256"], indent=1))
        return 0
    golden = json.loads(args.golden.read_text(encoding="utf-8"))
    bad = check(now, golden)
    print(json.dumps({"identical": not bad, "sha256": now["sha256"]}, indent=1))
    if bad:
        print("\n".join(bad), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
