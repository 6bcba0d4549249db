"""tmd_torque.data.grasp_sets: the test-split objects, the test-split grasp set (cached,
resumable, labelled) and the per-object sampling's escalation of candidates."""

from __future__ import annotations

import json

import pytest

from tmd_torque.data import grasp_sets as gs


def test_test_split_objects_are_only_test_objects():
    from tmd_torque.data import split as sp

    es = gs.test_split_objects(5)
    assert len(es) == len(sp.YCB_TEST) + 5 >= 20 + 5
    assert all(e.split == "test" for e in es)
    assert [e.object_id for e in es[-5:]] == [f"proc-{k}" for k in range(2_000_000, 2_000_005)]
    assert {e.object_id for e in es[:len(sp.YCB_TEST)]} == {f"ycb-{n}" for n in sp.YCB_TEST}
    assert not {e.object_id for e in es} & {f"ycb-{n}" for n in sp.YCB_VAL}
    for bad in ((3, 1_999_999), (2, 2_999_999), (-1, None)):  # val range, past the end
        with pytest.raises(ValueError):
            gs.test_split_objects(*bad)
    few = gs.test_split_objects(2, n_ycb=3)      # a smaller set: the first YCB test objects
    assert [e.object_id for e in few] == [f"ycb-{n}" for n in sp.YCB_TEST[:3]] + [
        "proc-2000000", "proc-2000001"]
    assert gs.test_split_objects(5, n_ycb=None) == es
    for bad in (-1, len(sp.YCB_TEST) + 1):
        with pytest.raises(ValueError, match="n_ycb"):
            gs.test_split_objects(2, n_ycb=bad)


def test_test_split_grasp_set_is_cached_resumable_and_labelled(tmp_path, monkeypatch):
    """Two objects (the YCB list patched to one sponge-sized entry is too slow; two procedural
    test objects, few candidates): meta, order, cache, resume from the partial file."""
    from tmd_torque.data import split as sp
    from tmd_torque.grasps.format import load_grasps

    monkeypatch.setattr(sp, "YCB_TEST", ())
    path = tmp_path / "set.json"
    calls = []
    real = gs.sample_object_grasps

    def fake(entry, settings, k):  # a cheap first object, a real sampling of the second one
        calls.append(entry["object_id"])    # (the cup: the ellipsoid keeps no grasp at 24)
        if k == 0:
            return {"object_id": entry["object_id"], "grasps": [], "n_sampled": 0,
                    "skipped": "test", "wall_s": 0.0}
        return real(entry, settings, k)

    monkeypatch.setattr(gs, "sample_object_grasps", fake)
    grasps = gs.grasp_set_test_split(path, n_procedural=2, n_candidates=24, min_contacts=1,
                                   min_grasps_per_object=0)
    assert calls == ["proc-2000000", "proc-2000001"] and grasps
    for g in grasps:
        assert g.meta["object_id"] == "proc-2000001" and g.meta["split"] == "test"
        assert g.meta["family"] == "cup" and g.meta["object_index"] == 1
        assert g.object_spec == sp.procedural_entry(2_000_001).spec
    assert not (tmp_path / "set.json.partial.json").exists()
    assert [g.to_dict() for g in load_grasps(path)] == [g.to_dict() for g in grasps]
    again = gs.grasp_set_test_split(path, n_procedural=2, n_candidates=24, min_contacts=1,
                                   min_grasps_per_object=0)
    assert len(calls) == 2 and [g.to_dict() for g in again] == [g.to_dict() for g in grasps]
    # an interrupted sampling resumes: a partial file with the second object done
    path2 = tmp_path / "set2.json"
    settings = grasps[0].meta["grasp_set"]
    (tmp_path / "set2.json.partial.json").write_text(json.dumps(
        {"settings": settings, "objects": {"proc-2000001": {
            "object_id": "proc-2000001", "grasps": [grasps[0].to_dict()], "n_sampled": 1,
            "skipped": None, "wall_s": 0.0}}}))
    part = gs.grasp_set_test_split(path2, n_procedural=2, n_candidates=24, min_contacts=1,
                                   min_grasps_per_object=0)
    assert calls[2:] == ["proc-2000000"] and len(part) == 1


def test_sampling_escalates_candidates_for_objects_with_few_grasps(monkeypatch):
    from tmd_torque.data import split as sp
    from tmd_torque.grasps import sampler

    asked = []

    def stub(obj, rng, n_candidates, **kw):
        asked.append((n_candidates, int(rng.integers(1 << 30))))
        return []

    monkeypatch.setattr(sampler, "sample_grasps", stub)
    settings = {"seed": 0, "n_candidates": 10, "min_contacts": 1, "max_contacts": 40,
                "min_grasps_per_object": 1, "max_candidates": 200}
    res = gs.sample_object_grasps(sp.procedural_entry(2_000_003).to_dict(), settings, 3)
    assert [n for n, _ in asked] == [10, 40, 160] and res["n_candidates"] == 160
    assert len({r for _, r in asked}) == 3          # a fresh stream per attempt
    assert res["grasps"] == [] and res["skipped"] is None
    asked.clear()
    settings["min_grasps_per_object"] = 0
    gs.sample_object_grasps(sp.procedural_entry(2_000_003).to_dict(), settings, 3)
    assert [n for n, _ in asked] == [10]


def test_family_test_objects_are_the_first_of_each_held_out_family():
    """Balanced over the held-out families, in index order from the test range, all in
    ``family_test``; the same list on every call; checked against a direct scan."""
    from tmd_torque.data import split as sp

    es = gs.family_test_objects(2)
    lo = sp.PROCEDURAL_RANGE["test"][0]
    want, k = [], lo
    count = dict.fromkeys(sp.HELD_OUT_FAMILIES, 0)
    while min(count.values()) < 2:      # an independent scan of the household sequence
        e = sp.household_entry(k)
        if e.family in count and count[e.family] < 2:
            count[e.family] += 1
            want.append(e.object_id)
        k += 1
    assert [e.object_id for e in es] == want
    assert all(e.split == sp.FAMILY_TEST for e in es)
    assert sorted(e.family for e in es) == sorted(2 * list(sp.HELD_OUT_FAMILIES))
    assert [e.object_id for e in gs.family_test_objects(2)] == want
    assert [e.object_id for e in gs.family_test_objects(1)] == \
        [e.object_id for e in es if [x.family for x in es].index(e.family) == es.index(e)]
    assert gs.family_test_objects(0) == []
    for bad in ((-1, None), (1, -5), (1.5, None)):
        with pytest.raises(ValueError):
            gs.family_test_objects(*bad)


def test_family_test_grasp_set_is_cached_labelled_and_separate_from_the_test_set(
        tmp_path, monkeypatch):
    """One object per held-out family through ``sample_object_grasps`` with a stub sampler and
    a stub object (no meshes): meta (split family_test, family, object index), the recorded
    settings, the cache, and ``load_grasp_set`` choosing it by name."""
    import numpy as np

    import tmd_torque.objects as objects
    from tmd_torque.data import split as sp
    from tmd_torque.grasps import sampler
    from tmd_torque.grasps.format import Grasp, load_grasps

    class Obj:
        extents_m = np.array([0.05, 0.04, 0.03])

    def stub(obj, rng, n_candidates, **kw):
        calls.append(n_candidates)
        # a quaternion whose renormalisation changes its last bits: a reused object must
        # keep the sampler's own numbers, not a reloaded file's
        return [Grasp("x", np.zeros(3), [0.7590342704653731, 0.13156028815517148,
                                         -0.33165057265767617, 0.5445794381864439],
                      np.zeros(12), [0, 0, 1], meta={"n_contacts": 3})
                for _ in range(8)]  # 8: no escalation

    calls: list = []
    monkeypatch.setattr(objects, "load_object", lambda spec: Obj())
    monkeypatch.setattr(sampler, "sample_grasps", stub)
    path = tmp_path / "fam.json"
    grasps, f = gs.load_grasp_set("family_test", test_file=path, n_per_family=1, n_candidates=16)
    es = gs.family_test_objects(1)
    assert f == path and len(grasps) == 8 * len(es) == 24 and calls == [16, 16, 16]
    for k, e in enumerate(es):
        for g in grasps[8 * k:8 * k + 8]:
            assert g.meta["object_id"] == e.object_id and g.meta["object_index"] == k
            assert g.meta["split"] == sp.FAMILY_TEST and g.meta["family"] == e.family
    st = grasps[0].meta["grasp_set"]
    assert st["kind"] == "family-test-split" and st["version"] == gs.FAMILY_TEST_SET_VERSION
    assert st["objects"] == [e.object_id for e in es] and st["n_candidates"] == 16
    again, _ = gs.load_grasp_set("family_test", test_file=path, n_per_family=1, n_candidates=16)
    assert len(calls) == 3 and [g.to_dict() for g in again] == \
        [g.to_dict() for g in load_grasps(path)]  # (loading renormalises: last bits)
    assert (tmp_path / "fam.json.objects.json").is_file()
    assert not (tmp_path / "fam.json.partial.json").exists()
    # a set grown by one object per family samples only the new objects; its file equals a
    # fresh sampling of the larger set byte for byte (object index and settings as a fresh
    # sampling writes them)
    grown, _ = gs.load_grasp_set("family_test", test_file=path, n_per_family=2, n_candidates=16)
    assert len(calls) == 6 and len(grown) == 48
    fresh, _ = gs.load_grasp_set("family_test", test_file=tmp_path / "fresh.json",
                                 n_per_family=2, n_candidates=16)
    assert len(calls) == 12 and path.read_text() == (tmp_path / "fresh.json").read_text()
    # other per-object settings: nothing reused
    gs.load_grasp_set("family_test", test_file=path, n_per_family=1, n_candidates=8)
    assert len(calls) == 15
    # the test set's recorded settings keep their keys and version (cached files stay valid)
    monkeypatch.setattr(sp, "YCB_TEST", ())
    t = gs.grasp_set_test_split(tmp_path / "t.json", n_procedural=1, n_candidates=16)
    assert list(t[0].meta["grasp_set"]) == [
        "kind", "version", "seed", "contact_threshold_m", "objects", "n_candidates",
        "min_contacts", "max_contacts", "min_grasps_per_object", "max_candidates"]
    assert t[0].meta["grasp_set"]["kind"] == "test-split" and gs.TEST_SET_VERSION == 2
    assert t[0].meta["split"] == "test"
    with pytest.raises(ValueError, match="cache file"):
        gs.load_grasp_set("family_test")
    assert "family_test" in gs.GRASP_SETS


def test_cli_evaluate_picks_the_family_test_set_and_its_cache_file(monkeypatch, tmp_path):
    """``sim evaluate --grasp-set family_test``: the set's own default cache file and
    ``--n-per-family`` reach ``load_grasp_set``; ``--grasp-file`` overrides the file."""
    import argparse

    from tmd_torque.sim import cli as sim_cli

    seen = []
    monkeypatch.setattr(gs, "load_grasp_set", lambda kind, **kw: seen.append((kind, kw)) or
                        ([], None))
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    for extra, want in (([], "out/grasp_set_family_test.json"),
                        (["--grasp-file", str(tmp_path / "f.json")], str(tmp_path / "f.json"))):
        args = parser.parse_args(["sim", "evaluate", "--grasp-set", "family_test",
                                  "--n-per-family", "3", *extra])
        sim_cli._grasps_for(args)
        kind, kw = seen[-1]
        assert kind == "family_test" and kw["test_file"] == want and kw["n_per_family"] == 3
    args = parser.parse_args(["sim", "evaluate", "--grasp-set", "test", "--n-ycb", "2"])
    sim_cli._grasps_for(args)
    assert seen[-1][1]["test_file"] == "out/grasp_set_test.json" and seen[-1][1]["n_ycb"] == 2
