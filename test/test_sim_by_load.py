"""tmd_torque.sim.evaluate.by_load: the evaluation's statistics per F_g bin, against a direct
count on a synthetic results document."""

from __future__ import annotations

import numpy as np

from tmd_torque.sim.evaluate import by_load, by_load_markdown, source_stats


def _rec(f_g, dev, broke, rot):
    return {"f_prime_minus_f_g_n": dev, "broke_at_f_g": broke, "translation_mm": 1.0,
            "rotation_deg": rot, "held_whole_interval": False, "tau_nm": [0.1] * 12}


def _doc(rng, n=60):
    grasps = {}
    for i in range(n):
        f = float(rng.choice([0.5, 1.0, 3.0, 20.0, rng.uniform(0.1, 20)]))
        grasps[str(i)] = {"f_g_n": f, "skipped": False, "object_spec": "box", "family": "box",
                          "methods": {"a": _rec(f, float(rng.normal(0, 2)), bool(rng.random() < .3),
                                                float(rng.uniform(0, 9))),
                                      "b": _rec(f, float(rng.normal(1, 1)), False, 2.0)}}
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
