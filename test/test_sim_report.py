"""tmd_torque.sim.report: the summary per source, family and object and its tables, the
statistics per F_g bin and the object-cluster bootstrap, against direct computations on
synthetic results documents; and ``tmd-torque sim report``."""

from __future__ import annotations

import numpy as np
import pytest
from eval_docs import synthetic_doc

from tmd_torque.sim import report as rp
from tmd_torque.sim.report import (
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


def _tight(r, m):
    """The tight hold of source m on grasp record r, computed here (no held-whole records)."""
    x = r["methods"][m]
    return (not x["broke_at_f_g"]) and x["f_prime_minus_f_g_n"] <= max(1.0, 0.25 * r["f_g_n"])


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
            held = [r for r in sel if not r["methods"][m]["broke_at_f_g"]]
            st = b["sources"][m]
            assert st["frac_tight_hold"] == np.mean([_tight(r, m) for r in sel])
            assert st["frac_hold_at_f_g"] == len(held) / len(sel)
            assert st == source_stats([r["methods"][m] for r in sel], [r["f_g_n"] for r in sel])
    md = by_load_markdown(doc, edges).splitlines()
    assert len(md) == 2 + 3 and md[0].startswith("| F_g (N) | grasps | a | b |")
    assert md[2].startswith(f"| 0-1 | {rows[0]['n_grasps']} | ")


def test_bootstrap_redraws_objects_and_matches_a_direct_loop():
    """Point = ``summary``; the interval of the tight-hold share and of the rotation q90 equal
    a loop that redraws the objects with the same generator; a source minus itself is exactly 0."""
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
        assert b["sources"][m]["tight_hold"]["point"] == s[m]["frac_tight_hold"]
        assert b["sources"][m]["rot_q90_deg"]["point"] == s[m]["rotation_deg"]["q90"]
    recs = [r for r in doc["grasps"].values() if not r["skipped"]]
    objs = sorted({r["object_id"] for r in recs})
    draws = np.random.default_rng(5).integers(0, 7, (300, 7))
    within, rot, diff = [], [], []
    for row in draws:
        sel = [r for j in row for r in recs if r["object_id"] == objs[j]]
        within.append(np.mean([_tight(r, "b") for r in sel]))
        ra = [r["methods"]["a"]["rotation_deg"] for r in sel
              if not r["methods"]["a"]["broke_at_f_g"]]
        rot.append(np.percentile(ra, 90))
        diff.append(within[-1] - np.mean([_tight(r, "a") for r in sel]))
    assert b["sources"]["b"]["tight_hold"]["interval"] == pytest.approx(
        list(np.percentile(within, [5, 95])), abs=1e-12)
    assert b["sources"]["a"]["rot_q90_deg"]["interval"] == pytest.approx(
        list(np.percentile(rot, [5, 95])), abs=1e-12)
    d = b["sources"]["b"]["tight_hold"]["minus_reference"]
    assert d["interval"] == pytest.approx(list(np.percentile(diff, [5, 95])), abs=1e-12)
    assert d["p_better"] == pytest.approx(np.mean(np.array(diff) > 0))
    same = b["sources"]["c"]
    for k in ("hold", "tight_hold", "rot_q90_deg"):
        assert same[k]["minus_reference"]["interval"] == [0.0, 0.0]
        assert same[k]["minus_reference"]["p_better"] == 0.0
    assert "minus_reference" not in b["sources"]["a"]["hold"]
    assert bootstrap_markdown(b).count("\n| ") == 1 + 3
    with pytest.raises(ValueError):
        bootstrap(doc, level=1.0)


def test_summary_per_source_family_and_object():
    s = rp.summary(synthetic_doc())
    assert (s["n_grasps"], s["n_skipped"], s["n_objects"]) == (3, 1, 2)
    s1, s2 = s["methods"]["s1"], s["methods"]["s2"]
    assert s1["n"] == 3 and s1["frac_hold_at_f_g"] == 1.0
    assert s1["frac_tight_hold"] == pytest.approx(2 / 3) and s2["frac_tight_hold"] == 0.5
    assert s1["f_prime_minus_f_g_n"]["q50"] == pytest.approx(0.5)
    assert s1["translation_mm"]["q50"] == pytest.approx(3.0)
    assert s1["translation_mm"]["q90"] == pytest.approx(np.percentile([1, 3, 5], 90))
    assert s1["mean_abs_tau_nm"] == pytest.approx((1 + 1 + 3) / 3)
    assert s1["frac_held_whole_interval"] == pytest.approx(1 / 3)
    # s2: one error, one break: holding over the answered grasps, movement of the holding one
    assert (s2["n"], s2["n_error"]) == (2, 1)
    assert s2["frac_hold_at_f_g"] == 0.5 and s2["frac_hold_at_f_g_incl_errors"] == pytest.approx(
        1 / 3)
    assert s2["translation_mm"] == {"q50": 7.0, "q90": 7.0}
    assert s["methods"]["s3"]["n"] == 0 and s["methods"]["s3"]["frac_tight_hold"] is None
    assert s1["compute_s"] == {"q50": None, "q99": None}
    assert set(s["by_family"]) == {"ycb", "box"} and set(s["by_object"]) == {"ycb-a", "proc-7"}
    fam = s["by_family"]["ycb"]
    assert fam["n_grasps"] == 2 and fam["n_objects"] == 1
    assert fam["methods"]["s1"]["f_prime_minus_f_g_n"]["q50"] == pytest.approx(-0.75)
    assert s["by_object"]["proc-7"]["methods"]["s2"]["translation_mm"]["q90"] == 7.0
    assert s["by_object"]["proc-7"]["family"] == "box"
    md = rp.summary_markdown(synthetic_doc())
    assert md == rp.summary_markdown(s)
    lines = md.splitlines()
    assert "| s1 | 3 | 100 % | 67 % | " in md and "| s2 | 2 (+1 err) | 50 % |" in md
    assert "| proc-7 | s2 | 1 | 100 % | 100 % |" in md and "| ycb | s1 | 2 |" in md
    assert not any(line.startswith("| s3 ") for line in lines)   # no records: no row
    assert "proc-7" not in rp.summary_markdown(s, per_object=False)
    assert rp.sources_present(synthetic_doc()) == ["s1", "s2"]


def test_cli_sim_report_prints_and_writes_the_tables(tmp_path, capsys):
    import argparse
    import json

    from tmd_torque.sim import cli as sim_cli
    from tmd_torque.sim.results import RESULTS_NAME

    doc = _doc(np.random.default_rng(3), n=40, n_objects=4)
    doc["config"] = {"methods": ["a", "b"], "extra_n": 10.0}
    doc["format"] = "tmd_torque/sim-evaluate"
    (tmp_path / RESULTS_NAME).write_text(json.dumps(doc))
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "report", str(tmp_path), "all", "--n-boot", "50",
                              "--reference", "a", "--json", str(tmp_path / "n.json")])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert by_load_markdown(doc) in out and rp.summary_markdown(doc, per_object=False) in out
    b = bootstrap(doc, n_boot=50, reference="a")
    assert bootstrap_markdown(b) in out
    numbers = json.loads((tmp_path / "n.json").read_text())
    assert numbers["bootstrap"] == json.loads(json.dumps(b))
    args = parser.parse_args(["sim", "report", str(tmp_path), "by-load", "--edges", "2", "1"])
    with pytest.raises(ValueError, match="increasing"):
        args.func(args)
    args = parser.parse_args(["sim", "report", str(tmp_path / "none")])
    with pytest.raises(FileNotFoundError):
        args.func(args)


def _graspdoc(cases):
    """A results document of one source ``m``, one object per grasp, from (F_g, F'_g, broke at
    F_g, held the whole interval) per grasp (the record's F'_g - F_g as the evaluation writes
    it: +10 N for a whole-interval hold)."""
    grasps = {}
    for i, (f_g, f_prime, broke, held_all) in enumerate(cases):
        m = {"f_prime_n": f_prime, "f_prime_minus_f_g_n": 10.0 if held_all else f_prime - f_g,
             "broke_at_f_g": broke, "held_whole_interval": held_all, "translation_mm": 1.0,
             "rotation_deg": 1.0, "tau_nm": [0.1] * 12}
        grasps[str(i)] = {"f_g_n": f_g, "skipped": None, "object_spec": f"box:{i}",
                          "object_id": f"o{i}", "family": "box", "methods": {"m": m}}
    return {"config": {"methods": ["m"], "extra_n": 10.0}, "grasps": grasps}


def test_tight_hold_share_on_hand_made_grasps():
    """Tight hold: held at F_g and F'_g <= F_g + max(1 N, 0.25 F_g); each case decided by hand.
    The retired +-1 N share would count cases 2 and 5 (a grasp dropped at 0.5 N above or
    below F_g) and miss case 3."""
    cases = [  # (F_g, F'_g, broke at F_g, held whole interval) -> tight?
        (0.5, 1.5, False, False),   # 1: dev 1.0 = the 1 N floor                 -> yes
        (0.5, 2.0, False, False),   # 2: dev 1.5 > 1 N                           -> no
        (8.0, 10.0, False, False),  # 3: dev 2.0 = 0.25 * 8 N                    -> yes
        (8.0, 10.5, False, False),  # 4: dev 2.5 > 2.0                           -> no
        (12.0, 11.5, True, False),  # 5: broke at F_g (dev -0.5)                 -> no
        (16.0, 26.0, False, True),  # 6: held the whole interval (+10 N)         -> no
        (4.0, 4.0, False, False),   # 7: dev 0                                   -> yes
        (3.0, 3.5, False, False),   # 8: dev 0.5                                 -> yes
    ]
    want = [True, False, True, False, False, False, True, True]
    doc = _graspdoc(cases)
    got = [rp.tight_hold(r["methods"]["m"], r["f_g_n"]) for r in doc["grasps"].values()]
    assert got == want
    st = summary(doc)["methods"]["m"]
    assert st["frac_tight_hold"] == pytest.approx(4 / 8)
    assert st["frac_hold_at_f_g"] == pytest.approx(7 / 8)
    assert "frac_within_1n" not in st
    md = rp.summary_markdown(doc)
    assert "| tight hold |" in md and "+-1 N" not in md
    assert "| m | 8 | 88 % | 50 % | " in md
    rows = by_load(doc, (0.0, 1.0, 5.0, 20.0))
    assert [b["sources"]["m"]["frac_tight_hold"] for b in rows] == [0.5, 1.0, 0.25]
    assert "| 0-1 | 2 | 50 % / 100 % / " in by_load_markdown(doc, (0.0, 1.0, 5.0, 20.0))
    b = bootstrap(doc, n_boot=200, seed=2, reference=None)
    assert b["sources"]["m"]["tight_hold"]["point"] == pytest.approx(0.5)
    draws = np.random.default_rng(2).integers(0, 8, (200, 8))
    objs = sorted(f"o{i}" for i in range(8))
    reps = [np.mean([want[int(objs[j][1:])] for j in row]) for row in draws]
    assert b["sources"]["m"]["tight_hold"]["interval"] == pytest.approx(
        list(np.percentile(reps, [5, 95])), abs=1e-12)
    assert "Sensor noise" not in md
    doc["config"]["sensor_noise"] = {"level": "nominal"}
    assert summary(doc)["sensor_noise"] == "nominal"
    assert "Sensor noise of the network sources' inputs: nominal" in rp.summary_markdown(doc)
    with pytest.raises(ValueError, match="one F_g per record"):
        source_stats([doc["grasps"]["0"]["methods"]["m"]], [])


def _family_doc(rng):
    """A results document over 3 families (2-4 objects each, 5 grasps per object): skipped
    grasps, errors of source ``a``, records without source ``b``; rotation / translation drawn
    per grasp."""
    grasps, i = {}, 0
    for fam, n_obj in (("rock", 2), ("tool", 3), ("bowl", 4)):
        for o in range(n_obj):
            for _ in range(5):
                rec = {"object_spec": f"{fam}:{o}", "object_id": f"hh-{fam}-{o}",
                       "family": fam, "split": "family_test"}
                if rng.random() < 0.25:
                    rec["skipped"] = "F_g^max < 0.1 N"
                else:
                    f = float(rng.uniform(0.1, 20.0))
                    a = {"f_prime_minus_f_g_n": float(rng.normal(0.5, 2.0)),
                         "broke_at_f_g": bool(rng.random() < 0.2),
                         "translation_mm": float(rng.uniform(0, 4)),
                         "rotation_deg": float(rng.uniform(0, 6)),
                         "held_whole_interval": bool(rng.random() < 0.1), "tau_nm": [0.1] * 12}
                    ms = {"a": {"error": "no torques"} if rng.random() < 0.1 else a}
                    if rng.random() < 0.5:
                        ms["b"] = dict(a)
                    rec.update(skipped=None, f_g_n=f, methods=ms)
                grasps[str(i)] = rec
                i += 1
    return {"config": {"methods": ["a", "b"], "extra_n": 10.0}, "grasps": grasps}


def test_by_family_against_a_direct_computation():
    """Every number of a family row and of the split row computed here from the records."""
    doc = _family_doc(np.random.default_rng(11))
    bf = rp.by_family(doc, "a")
    recs = list(doc["grasps"].values())
    assert list(bf["families"]) == ["bowl", "rock", "tool"] and bf["splits"] == ["family_test"]
    for fam, row in [*bf["families"].items(), ("all", bf["all"])]:
        rs = [r for r in recs if fam == "all" or r["family"] == fam]
        use = [r for r in rs if not r["skipped"]]
        ok = [r for r in use if "error" not in r["methods"]["a"]]
        held = [r for r in ok if not r["methods"]["a"]["broke_at_f_g"]]
        n_obj = len({r["object_id"] for r in rs})
        assert row["n_objects"] == n_obj and row["n_sampled"] == len(rs)
        assert row["n_usable"] == len(use) and row["usable_per_object"] == len(use) / n_obj
        assert row["skip_share"] == pytest.approx(1 - len(use) / len(rs))
        st = row["stats"]
        assert st["n"] == len(ok) and st["n_error"] == len(use) - len(ok)
        assert st["frac_hold_at_f_g"] == pytest.approx(len(held) / len(ok))
        tight = [(not (m := r["methods"]["a"])["broke_at_f_g"]) and not m["held_whole_interval"]
                 and m["f_prime_minus_f_g_n"] <= max(1.0, 0.25 * r["f_g_n"]) for r in ok]
        assert st["frac_tight_hold"] == pytest.approx(np.mean(tight))
        dev = [r["methods"]["a"]["f_prime_minus_f_g_n"] for r in ok]
        for q in (10, 50, 90):
            assert st["f_prime_minus_f_g_n"][f"q{q}"] == pytest.approx(np.percentile(dev, q))
        for key in ("translation_mm", "rotation_deg"):
            v = [r["methods"]["a"][key] for r in held]
            assert st[key]["q50"] == pytest.approx(np.median(v))
            assert st[key]["q90"] == pytest.approx(np.percentile(v, 90))
        want = (["hold"] if len(held) / len(ok) < 0.9 else []) \
            + (["skip"] if 1 - len(use) / len(rs) > 0.1 else [])
        if fam == "all":
            want += (["rot. q90"] if st["rotation_deg"]["q90"] > 3.0 else []) \
                + (["transl. q90"] if st["translation_mm"]["q90"] > 2.0 else [])
        assert row["misses"] == want
    # source b: only the records that have it
    bb = rp.by_family(doc, "b")["all"]
    assert bb["n_missing_method"] == sum(1 for r in recs if not r["skipped"]
                                         and "b" not in r["methods"])
    assert bb["stats"]["n"] == sum(1 for r in recs if not r["skipped"] and "b" in r["methods"])
    md = rp.by_family_markdown(bf).splitlines()
    assert md[2].startswith("| family | objects | sampled | usable (per object) | skip share |")
    assert len(md) == 4 + 3 + 1 and md[-1].startswith("| **split (family_test)** |")
    r = bf["families"]["rock"]
    assert md[5].startswith(f"| rock | 2 | 10 | {r['n_usable']} ({r['n_usable'] / 2:.1f}) | ")
    with pytest.raises(ValueError, match="no records of the source 'zz'"):
        rp.by_family(doc, "zz")


def test_cli_sim_report_by_family_with_the_grasp_set(tmp_path, capsys):
    """``sim report DIR by-family --method --grasps``: the set's yield per family counts the
    objects that kept no grasp (from the recorded object list)."""
    import argparse
    import json

    from tmd_torque.data import split as sp
    from tmd_torque.grasps.format import Grasp, save_grasps
    from tmd_torque.sim import cli as sim_cli
    from tmd_torque.sim.results import RESULTS_NAME

    doc = _family_doc(np.random.default_rng(4))
    doc["format"] = "tmd_torque/sim-evaluate"
    (tmp_path / RESULTS_NAME).write_text(json.dumps(doc))
    ids = ["hh-2000001", "hh-2000002", "hh-2000009", "hh-2000012"]  # rock, tool, bowl, rock
    fams = [sp.entry_from_id(i).family for i in ids]
    assert fams == ["rock", "tool", "bowl", "rock"]
    settings = {"kind": "family-test-split", "objects": ids}
    gr = [Grasp("x", np.zeros(3), [0, 0, 0, 1], np.zeros(12), [0, 0, 1],
                meta={"object_id": oid, "family": fam, "grasp_set": settings})
          for oid, fam, n in zip(ids[:3], fams[:3], (3, 0, 2), strict=True) for _ in range(n)]
    save_grasps(tmp_path / "set.json", gr)
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "report", str(tmp_path), "by-family", "--method", "a",
                              "--grasps", str(tmp_path / "set.json"), "--json",
                              str(tmp_path / "f.json")])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    bf = json.loads((tmp_path / "f.json").read_text())
    assert rp.by_family_markdown(bf) in out and "| set: objects (with grasps) |" in out
    assert bf["families"]["rock"]["set"] == {"n_objects": 2, "n_objects_with_grasps": 1,
                                             "n_grasps": 3, "grasps_per_object": 1.5}
    assert bf["families"]["tool"]["set"]["n_objects_with_grasps"] == 0
    assert bf["all"]["set"] == {"n_objects": 4, "n_objects_with_grasps": 2, "n_grasps": 5,
                                "grasps_per_object": 1.25}
    assert bf["families"]["bowl"]["stats"] == rp.by_family(doc, "a")["families"]["bowl"]["stats"]
