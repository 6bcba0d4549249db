"""The re-layered code computes what the base code computed: ``bench/check_identical.py``.

Labels of three procedural objects, one test-split object's sampled grasps and a three-grasp
evaluation (optimizer and both baselines) are recomputed and compared, bit for bit (floats as
repr), with ``test/data/behaviour_golden.json``, which the check wrote on the code before the
re-layering.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _check_module():
    spec = importlib.util.spec_from_file_location("check_identical",
                                                  ROOT / "bench" / "check_identical.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_labels_grasp_set_and_evaluation_are_identical_to_the_golden():
    ci = _check_module()
    golden = json.loads(ci.GOLDEN.read_text(encoding="utf-8"))
    now = ci.compute()
    assert ci.check(now, golden) == []
    assert now["sha256"] == golden["sha256"]
    # the check can fail: one changed float's last bit is a difference
    part = golden["parts"]["evaluation"]
    rec = next(r for r in part["grasps"].values() if r.get("f_g_n"))
    rec["f_g_n"] = repr(float(rec["f_g_n"]) * (1 + 2.0**-52))
    assert ci.digest(part) != golden["sha256"]["evaluation"]
