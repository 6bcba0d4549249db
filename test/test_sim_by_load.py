"""tmd_torque.sim.evaluate.by_load and .bootstrap: the evaluation's statistics per F_g bin, and
its object-cluster bootstrap, against direct computations on a synthetic results document."""

from __future__ import annotations

import numpy as np
import pytest

from tmd_torque.sim.evaluate import (
    bootstrap,
    bootstrap_markdown,
    by_load,
    by_load_markdown,
    source_stats,
    summary,
)


def _rec(f_g, dev, broke, rot):
    return {"f_prime_minus_f_g_n": dev, "broke_at_f_g": broke, "translation_mm": 1.0,
            "rotation_deg": rot, "held_whole_interval": False, "tau_nm": [0.1] * 12}


def _doc(rng, n=60, n_objects=1):
    grasps = {}
    for i in range(n):
        oid = f"obj{i % n_objects}"
        f = float(rng.choice([0.5, 1.0, 3.0, 20.0, rng.uniform(0.1, 20)]))
        a = _rec(f, float(rng.normal(0, 2)), bool(rng.random() < .3), float(rng.uniform(0, 9)))
        grasps[str(i)] = {"f_g_n": f, "skipped": False, "object_spec": "box", "family": "box",
                          "object_id": oid,
                          "methods": {"a": a, "b": _rec(f, float(rng.normal(1, 1)), False, 2.0)}}
    grasps["skip"] = {"f_g_n": 5.0, "skipped": True, "object_spec": "box", "methods": {}}
    return {"config": {"methods": ["a", "b"]}, "grasps": grasps}


def test_bins_partition_the_grasps_and_match_a_direct_count():
    rng = np.random.default_rng(0)
    doc = _doc(rng)
    edges = (0.0, 1.0, 4.0, 20.0)
    rows = by_load(doc, edges)
    recs = [r for r in doc["grasps"].values() if not r["skipped"]]
    assert sum(b["n_grasps"] for b in rows) == len(recs)          # each grasp in one bin
    for b, (lo, hi) in zip(rows, [(0, 1), (1, 4), (4, 20)], strict=True):
        sel = [r for r in recs if lo <= r["f_g_n"] < hi or (hi == 20 and r["f_g_n"] == 20)]
        assert b["n_grasps"] == len(sel)
        for m in ("a", "b"):
            devs = np.array([r["methods"][m]["f_prime_minus_f_g_n"] for r in sel])
            held = [r for r in sel if not r["methods"][m]["broke_at_f_g"]]
            st = b["sources"][m]
            assert st["frac_within_1n"] == np.mean(np.abs(devs) <= 1.0)
            assert st["frac_hold_at_f_g"] == len(held) / len(sel)
            assert st == source_stats([r["methods"][m] for r in sel])
    md = by_load_markdown(doc, edges).splitlines()
    assert len(md) == 2 + 3 and md[0].startswith("| F_g (N) | grasps | a | b |")
    assert md[2].startswith(f"| 0-1 | {rows[0]['n_grasps']} | ")


def test_bootstrap_redraws_objects_and_matches_a_direct_loop():
    """Point = ``summary``; the interval of the +-1 N share and of the rotation q90 equal a loop
    that redraws the objects with the same generator; a source minus itself is exactly 0."""
    rng = np.random.default_rng(1)
    doc = _doc(rng, n=80, n_objects=7)
    for r in doc["grasps"].values():          # c: a copy of a
        if not r["skipped"]:
            r["methods"]["c"] = dict(r["methods"]["a"])
    doc["config"]["methods"] = ["a", "b", "c"]
    b = bootstrap(doc, n_boot=300, seed=5, reference="a")
    s = summary(doc)["methods"]
    assert b["n_objects"] == 7 and b["n_grasps"] == 80
    for m in "abc":
        assert b["sources"][m]["within_1n"]["point"] == s[m]["frac_within_1n"]
        assert b["sources"][m]["rot_q90_deg"]["point"] == s[m]["rotation_deg"]["q90"]
    recs = [r for r in doc["grasps"].values() if not r["skipped"]]
    objs = sorted({r["object_id"] for r in recs})
    draws = np.random.default_rng(5).integers(0, 7, (300, 7))
    within, rot, diff = [], [], []
    for row in draws:
        sel = [r for j in row for r in recs if r["object_id"] == objs[j]]
        da = np.array([r["methods"]["b"]["f_prime_minus_f_g_n"] for r in sel])
        within.append(np.mean(np.abs(da) <= 1.0))
        ra = [r["methods"]["a"]["rotation_deg"] for r in sel
              if not r["methods"]["a"]["broke_at_f_g"]]
        rot.append(np.percentile(ra, 90))
        diff.append(within[-1] - np.mean(np.abs(np.array(
            [r["methods"]["a"]["f_prime_minus_f_g_n"] for r in sel])) <= 1.0))
    assert b["sources"]["b"]["within_1n"]["interval"] == pytest.approx(
        list(np.percentile(within, [5, 95])), abs=1e-12)
    assert b["sources"]["a"]["rot_q90_deg"]["interval"] == pytest.approx(
        list(np.percentile(rot, [5, 95])), abs=1e-12)
    d = b["sources"]["b"]["within_1n"]["minus_reference"]
    assert d["interval"] == pytest.approx(list(np.percentile(diff, [5, 95])), abs=1e-12)
    assert d["p_better"] == pytest.approx(np.mean(np.array(diff) > 0))
    same = b["sources"]["c"]
    for k in ("hold", "within_1n", "rot_q90_deg"):
        assert same[k]["minus_reference"]["interval"] == [0.0, 0.0]
        assert same[k]["minus_reference"]["p_better"] == 0.0
    assert "minus_reference" not in b["sources"]["a"]["hold"]
    assert bootstrap_markdown(b).count("\n| ") == 1 + 3
    with pytest.raises(ValueError):
        bootstrap(doc, level=1.0)
