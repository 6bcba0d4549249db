"""Dataset generation (tmd_torque.data): split, labels, the Ray driver, resume after kill -9,
determinism across worker counts, observations and their quantisation."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from tmd_torque.data import split
from tmd_torque.data.generate import _task, card, generate, label_table, load_shard, read_manifest
from tmd_torque.data.labels import LabelConfig
from tmd_torque.data.observations import (
    build_observations,
    dequantise,
    load_observations,
    quantisation_error_mm,
    quantise,
)
from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM

#: a tiny configuration: few candidates, so that a procedural object labels in seconds
TINY = dict(n_candidates=12, labels_per_grasp=4, fg_max_solves=4)


def _labels_hash(ds: Path) -> str:
    doc = read_manifest(ds)
    h = hashlib.sha256()
    for _oid, rec in sorted(doc["objects"].items()):
        if rec["status"] != "done":
            continue
        a = load_shard(ds / rec["shard"])
        for k in ("f_g_n", "tau_nm", "held", "q_closed_rad", "f_g_max_n"):
            h.update(np.ascontiguousarray(np.nan_to_num(a[k], nan=-7.0)).tobytes())
    return h.hexdigest()


def test_split_is_fixed_and_disjoint():
    assert len(split.YCB_TEST) >= 20 and not set(split.YCB_TEST) & set(split.YCB_VAL)
    from tmd_torque.objects.loader import ycb_names

    assert set(split.YCB_TEST) <= set(ycb_names())
    entries = split.dataset_objects(120, seed=0)
    ids = [e.object_id for e in entries]
    assert len(ids) == len(set(ids))
    for e in entries:
        if e.family == "ycb":
            assert e.split == split.ycb_split(e.object_id[4:])
        else:
            k = int(e.object_id[5:])
            lo, hi = split.PROCEDURAL_RANGE[e.split]
            assert lo <= k < hi
        assert split.entry_from_id(e.object_id) == e  # the id determines the object
    assert {e.split for e in entries} == {"train", "val", "test"}
    # a different seed never moves an index into another split's range
    for e in split.dataset_objects(90, seed=3, include_ycb=False):
        assert split.procedural_split(int(e.object_id[5:])) == e.split


def test_bad_object_is_recorded_not_raised():
    entry = split.ObjectEntry("proc-x", "box:5.0,0.1,0.1", "train", "box")  # 5 m: rejected
    res = _task(entry.to_dict(), LabelConfig(**TINY).to_dict())
    assert res["ok"] is False and "range" in res["reason"]
    big = split.ObjectEntry("mesh-big", "box:0.39,0.39,0.39", "train", "box")
    res = _task(big.to_dict(), LabelConfig(**TINY).to_dict())
    assert res["ok"] is False and "too big" in res["reason"]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    ds = tmp_path_factory.mktemp("ds") / "tiny"
    generate(ds, 3, 0, workers=1, config=LabelConfig(seed=0, **TINY), include_ycb=False,
             progress=False)
    return ds


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_tiny_dataset_labels(tiny_dataset):
    doc = read_manifest(tiny_dataset)
    recs = list(doc["objects"].values())
    assert len(recs) == 3 and all(r["status"] == "done" for r in recs)
    c = card(doc)
    assert c["n_labels"] == sum(r["n_labels"] for r in recs) and c["n_labels"] > 0
    for r in recs:
        p = tiny_dataset / r["shard"]
        assert hashlib.sha256(p.read_bytes()).hexdigest() == r["sha256"]
        a = load_shard(p)
        n_g = len(a["grasp_status"])
        assert a["q_closed_rad"].shape == (n_g, 12)
        assert np.all(a["label_grasp"] < n_g)
        ok = a["status"] == "optimal"
        tau = a["tau_nm"][ok]
        assert np.all(np.isfinite(tau))
        assert np.all(tau <= TAU_MAX_NM + 1e-6) and np.all(tau >= TAU_MIN_NM - 1e-6)
        assert np.all(np.isnan(a["tau_nm"][~ok]))  # infeasible labels keep their status
        f = a["f_g_n"]
        fmax = a["f_g_max_n"][a["label_grasp"]]
        assert np.all((f >= 0.1) & (f <= np.minimum(20.0, fmax) + 1e-9))
        # labels per grasp: K for every grasp with F_g^max >= 0.1 N
        counts = np.bincount(a["label_grasp"], minlength=n_g)
        assert set(counts[a["grasp_status"] == "ok"].tolist()) <= {TINY["labels_per_grasp"]}
        assert np.all(a["sim_verified"] == ok)
    t = label_table(tiny_dataset)
    assert len(t["f_g_n"]) == c["n_labels"]


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_rerun_is_a_no_op_and_a_damaged_shard_is_regenerated(tiny_dataset, tmp_path):
    import shutil

    ds = tmp_path / "copy"
    shutil.copytree(tiny_dataset, ds)
    h0 = _labels_hash(ds)
    doc = read_manifest(ds)
    oid, rec = sorted(doc["objects"].items())[0]
    (ds / rec["shard"]).write_bytes(b"truncated")  # damaged after it was listed
    generate(ds, 3, 0, workers=1, config=LabelConfig(seed=0, **TINY), include_ycb=False,
             progress=False)
    assert _labels_hash(ds) == h0
    with pytest.raises(ValueError, match="another label configuration"):
        generate(ds, 3, 0, workers=1, config=LabelConfig(seed=0, n_candidates=13),
                 include_ycb=False, progress=False)


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_same_labels_on_two_workers(tiny_dataset, tmp_path):
    ds = tmp_path / "two"
    generate(ds, 3, 0, workers=2, config=LabelConfig(seed=0, **TINY), include_ycb=False,
             progress=False)
    assert _labels_hash(ds) == _labels_hash(tiny_dataset)


def _cli(ds: Path, n: int) -> list[str]:
    return [sys.executable, "-m", "tmd_torque.cli", "data", "generate", "--out", str(ds),
            "--objects", str(n), "--no-ycb", "--workers", "1", "--candidates", "12"]


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_kill_9_of_the_driver_then_resume(tmp_path):
    """kill -9 of the driver mid-run, then the same command: complete, nothing lost or doubled,
    no half-written shard (labels_per_grasp and fg_max solves at their CLI defaults)."""
    ds = tmp_path / "killed"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_cli(ds, 4), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            doc = read_manifest(ds) if (ds / "manifest.json").is_file() else None
            if doc and sum(r["status"] == "done" for r in doc["objects"].values()) >= 1:
                break
            time.sleep(0.5)
        else:
            pytest.fail("no shard within 240 s")
        os.killpg(proc.pid, signal.SIGKILL)  # the driver and its Ray processes
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    done_before = {k for k, r in read_manifest(ds)["objects"].items() if r["status"] == "done"}
    assert 1 <= len(done_before) < 4
    out = subprocess.run(_cli(ds, 4), env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    doc = read_manifest(ds)
    assert all(r["status"] == "done" for r in doc["objects"].values())
    shards = sorted(p.name for p in (ds / "labels").iterdir())
    assert shards == sorted(f"{k}.npz" for k in doc["objects"])  # no temp file, no duplicate
    for r in doc["objects"].values():
        load_shard(ds / r["shard"])
        assert hashlib.sha256((ds / r["shard"]).read_bytes()).hexdigest() == r["sha256"]
    assert json.loads(out.stdout)["objects"]["done"] == 4


def test_quantisation_error_bound():
    rng = np.random.default_rng(0)
    d = rng.uniform(-0.05, 0.05, (48, 48, 48))
    t = 0.03
    code = quantise(d, t)
    assert code.dtype == np.uint8
    back = dequantise(code, t)
    assert np.max(np.abs(back - np.clip(d, -t, t))) <= t / 255 * 1.0001
    assert quantisation_error_mm(d, t) <= 1e3 * t / 255 * 1.0001
    # the ends of the range are exact; 0 lies half a step from its code
    assert dequantise(quantise(np.array([-t, 0.0, t]), t), t).tolist() == pytest.approx(
        [-t, 0.0, t], abs=t / 255 * 1.0001)
    assert dequantise(quantise(np.array([-t, t]), t), t).tolist() == pytest.approx([-t, t],
                                                                                   abs=1e-7)


def _first_label_grid(ds):
    """(stored exact grid, reference sdf_for_object) in m of the first labelled grasp of the
    first object with labels of dataset ``ds`` (its observations built)."""
    from scipy.spatial.transform import Rotation

    from tmd_torque.objects import load_object
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object

    doc = read_manifest(ds)
    oid, rec = next((k, r) for k, r in sorted(doc["objects"].items()) if r["n_labels"])
    a = load_shard(ds / rec["shard"])
    o = load_observations(ds / "sdf" / f"{oid}.npz")
    j = int(a["label_grasp"][0])
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(a["quat_xyzw_object_hand"][j]).as_matrix()
    T[:3, 3] = a["p_hand_object_m"][j]
    ref = sdf_for_object(load_object(rec["spec"]).mesh, np.linalg.inv(T), DEFAULT_GRID)
    return dequantise(o["exact"][j], DEFAULT_GRID.truncation_m), ref


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_observations_match_the_exact_sdf_and_hash(tiny_dataset):
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    res = build_observations(tiny_dataset, workers=1, progress=False)
    assert res["objects"] == 3
    again = build_observations(tiny_dataset, workers=1, check=True, progress=False)
    assert again["hash_mismatches"] == [] and again["built"] == 3
    got, ref = _first_label_grid(tiny_dataset)
    assert np.max(np.abs(got - ref)) <= DEFAULT_GRID.truncation_m / 255 * 1.001  # quantisation
    assert (got < 0).sum() > 0  # the object is in the grid


def test_fast_observations_are_within_the_tolerance_and_the_method_is_kept(tiny_dataset,
                                                                          tmp_path):
    import shutil

    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    ds = tmp_path / "fast"
    ds.mkdir()
    shutil.copy(tiny_dataset / "manifest.json", ds / "manifest.json")
    shutil.copytree(tiny_dataset / "labels", ds / "labels")
    res = build_observations(ds, workers=1, progress=False, sdf_method="fast")
    assert res["sdf_method"] == "fast" and res["objects"] == 3
    again = build_observations(ds, workers=1, check=True, progress=False)  # keeps "fast"
    assert again["hash_mismatches"] == [] and again["sdf_method"] == "fast"
    with pytest.raises(ValueError, match="sdf_method"):
        build_observations(ds, workers=1, progress=False, sdf_method="exact")
    got, ref = _first_label_grid(ds)
    e = np.abs(got - ref)
    band = np.abs(ref) < DEFAULT_GRID.truncation_m
    assert e.max() <= 4e-3 + DEFAULT_GRID.truncation_m / 255  # ObjectSdf's tolerance
    assert e[band].mean() <= 0.4e-3


def test_contact_threshold_is_part_of_the_label_configuration(tmp_path):
    """Datasets made before the threshold was a field (ds_v1, ds_v2: the paper's 1 mm) read as
    1 mm; continuing one with the current default (0.25 mm) is refused, not mixed; the CLI
    option gives the threshold in mm."""
    from tmd_torque.data.cli import _cmd_generate  # noqa: F401  (the option's consumer)
    from tmd_torque.data.generate import write_manifest
    from tmd_torque.data.labels import LEGACY_CONTACT_THRESHOLD_M
    from tmd_torque.grasps.contacts import DEFAULT_THRESHOLD_M

    legacy = {k: v for k, v in LabelConfig(seed=0).to_dict().items()
              if k != "contact_threshold_m"}
    assert LabelConfig.from_dict(legacy).contact_threshold_m == LEGACY_CONTACT_THRESHOLD_M
    assert LabelConfig().contact_threshold_m == DEFAULT_THRESHOLD_M == 2.5e-4
    from tmd_torque.data.generate import FORMAT

    ds = tmp_path / "old"
    ds.mkdir()
    write_manifest(ds, {"format": FORMAT, "version": 1, "label_config": legacy,
                        "n_objects": 1, "include_ycb": False, "objects": {}})
    before = (ds / "manifest.json").read_bytes()
    with pytest.raises(ValueError, match="another label configuration"):
        generate(ds, 1, 0, workers=1, include_ycb=False, progress=False)
    assert (ds / "manifest.json").read_bytes() == before   # nothing changed
    for bad in (0.0, -1e-3, 0.05):
        with pytest.raises(ValueError):
            LabelConfig(contact_threshold_m=bad)


def test_dataset_grasps_of_the_committed_dataset_skip_objects_without_grasps():
    """``dataset_grasps`` (the validation grasp set of the output-scale calibration) over the
    committed ds_v3 labels: every sampled grasp of the split's done objects, objects without
    grasps (stored as '[]') skipped, each grasp naming its object and split."""
    import json
    from pathlib import Path

    from tmd_torque.data.generate import dataset_grasps

    root = Path(__file__).resolve().parents[1] / "data" / "ds_v3"
    objs = json.loads((root / "manifest.json").read_text())["objects"]
    val = {k: r for k, r in objs.items() if r["status"] == "done" and r["split"] == "val"}
    assert any(r["n_grasps"] == 0 for r in objs.values() if r["status"] == "done")
    grasps = dataset_grasps(root, ("val",))
    assert len(grasps) == sum(r["n_grasps"] for r in val.values()) > 0
    assert {g.meta["split"] for g in grasps} == {"val"}
    assert {g.meta["object_id"] for g in grasps} == {k for k, r in val.items() if r["n_grasps"]}


def _v1_copy(src: Path, dst: Path) -> None:
    """A copy of dataset ``src`` with every label shard written in the version-1 layout (each
    field its own npz member, as ds_v1..ds_v3 were written before version 2)."""
    import shutil

    from tmd_torque.data.generate import shard_bytes, write_manifest

    shutil.copytree(src, dst)
    doc = read_manifest(dst)
    for rec in doc["objects"].values():
        if rec["status"] == "done":
            data = shard_bytes(load_shard(dst / rec["shard"]))
            (dst / rec["shard"]).write_bytes(data)
            rec["sha256"] = hashlib.sha256(data).hexdigest()
    write_manifest(dst, doc)


def _same_arrays(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert a[k].tobytes() == b[k].tobytes(), k


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_shard_v2_holds_the_same_arrays_bit_for_bit(tiny_dataset):
    """pack/unpack against the arrays themselves: every field's dtype (the '<U200' statuses
    included), shape and bytes (NaN torques of infeasible labels, empty arrays, 0-d text)."""
    import io

    from tmd_torque.data.generate import (
        label_shard_bytes,
        read_npz,
        shard_bytes,
        unpack_label_shard,
    )

    doc = read_manifest(tiny_dataset)
    for rec in doc["objects"].values():
        a = load_shard(tiny_dataset / rec["shard"])
        b = unpack_label_shard(read_npz(io.BytesIO(label_shard_bytes(a)), "shard", ()))
        _same_arrays(a, b)
        assert len(label_shard_bytes(a)) < 0.85 * len(shard_bytes(a))
    # fields the real shards may lack: empty string arrays, big-endian and 0-d numbers
    odd = {"e": np.zeros(0, "<U1"), "be": np.arange(5, dtype=">f8"), "s": np.array(3.5),
           "t": np.array("ü-Ω"), "m": np.array([[np.nan, -0.0], [np.inf, 1e-310]])}
    _same_arrays(odd, unpack_label_shard(read_npz(io.BytesIO(label_shard_bytes(odd)), "s", ())))


def test_corrupt_shard_v2_meta_is_a_clear_error(tmp_path):
    from tmd_torque.data.generate import pack_label_shard, shard_bytes

    m = pack_label_shard({"x": np.arange(4.0), "object_id": np.array("a")})
    bad = dict(m, meta=np.frombuffer(b'{"version": 2, "text": {', dtype=np.uint8))
    (tmp_path / "a.npz").write_bytes(shard_bytes(bad))
    with pytest.raises(ValueError, match="corrupt label shard meta"):
        load_shard(tmp_path / "a.npz")
    meta = json.loads(m["meta"].tobytes())
    meta["numeric"]["x"]["offset"] = 2  # points past the end of data_f8
    bad = dict(m, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8))
    (tmp_path / "b.npz").write_bytes(shard_bytes(bad))
    with pytest.raises(ValueError, match="outside data_f8"):
        load_shard(tmp_path / "b.npz")
    (tmp_path / "c.npz").write_bytes(shard_bytes(m))
    with pytest.raises(ValueError, match="misses fields"):  # a valid v2 npz, not a label shard
        load_shard(tmp_path / "c.npz")


@pytest.mark.slow  # Ray / training: make test-fast leaves it to make test
def test_migrate_v1_to_v2_keeps_labels_and_survives_interruption(tiny_dataset, tmp_path,
                                                                  monkeypatch):
    """``data migrate``: the labels hash stays, every shard becomes version 2 and smaller, the
    manifest hashes match the files; interrupted after one shard was replaced, the dataset is
    still complete for ``generate`` (reconcile accepts old and new files) and a rerun finishes."""
    from tmd_torque.data import generate as gen

    ds = tmp_path / "v1"
    _v1_copy(tiny_dataset, ds)
    h0 = _labels_hash(ds)
    assert h0 == _labels_hash(tiny_dataset)
    recs = [r for r in read_manifest(ds)["objects"].values() if r["status"] == "done"]
    assert {gen.shard_version(ds / r["shard"]) for r in recs} == {1}
    n_before = sum((ds / r["shard"]).stat().st_size for r in recs)

    real, calls = gen.atomic_write, []

    def crash_after_one(path, write, *a, **k):
        if str(path).endswith(".npz") and calls:
            raise KeyboardInterrupt("simulated crash")
        calls.append(path)
        return real(path, write, *a, **k)

    monkeypatch.setattr(gen, "atomic_write", crash_after_one)
    with pytest.raises(KeyboardInterrupt):
        gen.migrate(ds, progress=False)
    monkeypatch.setattr(gen, "atomic_write", real)
    versions = sorted(gen.shard_version(ds / r["shard"]) for r in recs)
    assert versions == [1] * (len(recs) - 1) + [2]
    doc = gen.reconcile(ds, read_manifest(ds))
    assert all(r["status"] == "done" and "sha256_next" not in r for r in doc["objects"].values())
    assert _labels_hash(ds) == h0

    res = gen.migrate(ds, progress=False)
    assert res["shards"] == len(recs) and res["already_v2"] == 1
    assert res["migrated"] == len(recs) - 1
    doc = read_manifest(ds)
    for r in doc["objects"].values():
        assert gen.shard_version(ds / r["shard"]) == 2 and "sha256_next" not in r
        assert hashlib.sha256((ds / r["shard"]).read_bytes()).hexdigest() == r["sha256"]
    assert sum((ds / r["shard"]).stat().st_size for r in recs) < 0.85 * n_before
    assert _labels_hash(ds) == h0
    before = (ds / "manifest.json").read_bytes()
    generate(ds, 3, 0, workers=1, config=LabelConfig(seed=0, **TINY), include_ycb=False,
             progress=False)  # complete: nothing relabelled, nothing changed
    assert (ds / "manifest.json").read_bytes() == before


def test_committed_label_shards_are_version_2_and_within_the_size_bound():
    """The committed labels of the current dataset (issue: compressed, <= 30 MB) are all
    version-2 shards, listed with their hashes."""
    import zipfile

    root = Path(__file__).resolve().parents[1] / "data" / "ds_v3"
    doc = read_manifest(root)
    done = [r for r in doc["objects"].values() if r["status"] == "done"]
    total = 0
    for r in done:
        p = root / r["shard"]
        with zipfile.ZipFile(p) as z:  # the members only: no need to inflate 1500 shards
            assert "meta.npy" in z.namelist(), r["shard"]
        data = p.read_bytes()
        assert hashlib.sha256(data).hexdigest() == r["sha256"], r["shard"]
        total += len(data)
    assert sorted(p.name for p in (root / "labels").glob("*.npz")) == sorted(
        Path(r["shard"]).name for r in done)
    assert total <= 30e6, f"{total / 1e6:.1f} MB of label shards"


def test_objects_means_objects_in_total(tmp_path):
    """--objects N is the dataset's size: N procedural objects with --ycb none, all YCB objects
    plus procedural ones up to N with --ycb all, and fewer than the YCB set is refused with one
    line (nothing created)."""
    from tmd_torque.data.split import dataset_objects
    from tmd_torque.objects.loader import ycb_names

    n_ycb = len(ycb_names())
    assert len(dataset_objects(5, 0, include_ycb=False)) == 5
    assert len(dataset_objects(n_ycb + 3, 0, include_ycb=True)) == n_ycb + 3
    ds = tmp_path / "two"
    out = subprocess.run([sys.executable, "-m", "tmd_torque.cli", "data", "generate", "--out",
                          str(ds), "--objects", "2"], capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and not ds.exists()
    assert len(out.stderr.strip().splitlines()) == 1 and "--ycb none" in out.stderr, out.stderr
    with pytest.raises(ValueError, match=f"fewer than the {n_ycb} YCB"):
        generate(ds, 2, 0, include_ycb=True, progress=False)
    assert not ds.exists()


def test_the_household_sequence_is_recorded_and_fixed_for_the_folder(tmp_path):
    """--sequence hh: the manifest's objects are the household draws (with the held-out
    families in family_test) and record the sequence; the folder refuses the other sequence;
    a proc manifest stays without the key (ds_v1-ds_v3 unchanged)."""
    from tmd_torque.data.split import HELD_OUT_FAMILIES, dataset_objects

    ds = tmp_path / "hh"
    doc = generate(ds, 40, 0, include_ycb=False, max_objects_this_run=0, progress=False,
                   sequence="hh")
    assert doc["sequence"] == "hh"
    want = {e.object_id for e in dataset_objects(40, 0, include_ycb=False, sequence="hh")}
    assert set(doc["objects"]) == want
    held = [r for r in doc["objects"].values() if r["spec"].split(":")[0] in HELD_OUT_FAMILIES]
    assert held and all(r["split"] == "family_test" for r in held)
    with pytest.raises(ValueError, match="'hh' object sequence"):
        generate(ds, 40, 0, include_ycb=False, max_objects_this_run=0, progress=False)
    proc = generate(tmp_path / "proc", 5, 0, include_ycb=False, max_objects_this_run=0,
                    progress=False)
    assert "sequence" not in proc
    with pytest.raises(ValueError, match="'proc' object sequence"):
        generate(tmp_path / "proc", 5, 0, include_ycb=False, max_objects_this_run=0,
                 progress=False, sequence="hh")
