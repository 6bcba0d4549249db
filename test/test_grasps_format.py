"""Grasp file format: round trip, atomic writes, every corrupt-file case rejected."""

from __future__ import annotations

import copy
import json
import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.grasps.format import (
    FORMAT_NAME,
    Grasp,
    grasps_from_json,
    load_grasps,
    save_grasps,
)
from tmd_torque.hand.description import ACTUATED_JOINT_NAMES, Q_MAX_RAD, Q_MIN_RAD


def _grasp(rng, spec="box:0.06,0.10,0.18") -> Grasp:
    a = rng.normal(size=3)
    return Grasp(
        object_spec=spec,
        p_object_hand_m=rng.uniform(-0.2, 0.2, size=3),
        quat_xyzw_object_hand=Rotation.random(random_state=int(rng.integers(1 << 30))).as_quat(),
        q_rad=rng.uniform(Q_MIN_RAD, Q_MAX_RAD),
        approach_dir_object=a / np.linalg.norm(a),
        group=int(rng.integers(8)),
        score=float(rng.uniform()),
        score_kind="epsilon_gws",
        meta={"candidate": 3, "note": "test"},
    )


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    grasps = [_grasp(rng) for _ in range(5)]
    path = save_grasps(tmp_path / "g.json", grasps)
    back = load_grasps(path)
    assert len(back) == 5
    for g, h in zip(grasps, back, strict=True):
        for name in ("p_object_hand_m", "quat_xyzw_object_hand", "q_rad", "approach_dir_object"):
            np.testing.assert_allclose(getattr(h, name), getattr(g, name), rtol=0, atol=1e-15)
        assert (h.group, h.score, h.score_kind, h.meta, h.object_spec, h.joint_names) == (
            g.group, g.score, g.score_kind, g.meta, g.object_spec, tuple(ACTUATED_JOINT_NAMES))
        # the stored pose is the transform hand -> object
        p_hand = np.array([0.01, -0.02, 0.03])
        np.testing.assert_allclose(h.T_object_hand @ np.r_[p_hand, 1.0],
                                   np.r_[h.R_object_hand @ p_hand + h.p_object_hand_m, 1.0])
    doc = json.loads(path.read_text())
    assert doc["format"] == FORMAT_NAME and doc["version"] == 1
    assert [f for f in os.listdir(tmp_path)] == ["g.json"]  # no temporary file left


def test_save_is_atomic_and_validates_first(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "g.json"
    save_grasps(path, [_grasp(rng)])
    before = path.read_bytes()
    bad = _grasp(rng)
    bad.q_rad[0] = np.nan
    with pytest.raises(ValueError, match="q_rad"):
        save_grasps(path, [_grasp(rng), bad])
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["g.json"]
    with pytest.raises(FileNotFoundError):
        save_grasps(tmp_path / "missing_dir" / "g.json", [_grasp(rng)])
    with pytest.raises(ValueError):
        save_grasps(path, ["not a grasp"])
    unserialisable = _grasp(rng)
    unserialisable.meta = {"x": object()}
    with pytest.raises(ValueError, match="JSON"):
        save_grasps(path, [unserialisable])
    assert path.read_bytes() == before


def _good_doc():
    rng = np.random.default_rng(2)
    text = json.dumps({"format": FORMAT_NAME, "version": 1,
                       "grasps": [_grasp(rng).to_dict(), _grasp(rng).to_dict()]})
    return json.loads(text)


def _set(path, value):
    def f(doc):
        node = doc
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = value
    return f


def _del(path):
    def f(doc):
        node = doc
        for k in path[:-1]:
            node = node[k]
        del node[path[-1]]
    return f


CORRUPT = {
    "wrong format": _set(["format"], "other"),
    "no format": _del(["format"]),
    "version 2": _set(["version"], 2),
    "version string": _set(["version"], "1"),
    "version bool": _set(["version"], True),
    "grasps not list": _set(["grasps"], {"a": 1}),
    "unknown top field": _set(["extra"], 1),
    "grasp not object": _set(["grasps", 1], [1, 2]),
    "missing q": _del(["grasps", 0, "q_rad"]),
    "unknown grasp field": _set(["grasps", 0, "colour"], "red"),
    "empty spec": _set(["grasps", 0, "object_spec"], " "),
    "spec not string": _set(["grasps", 0, "object_spec"], 3),
    "p short": _set(["grasps", 0, "p_hand_object_m"], [0.0, 0.0]),
    "p string": _set(["grasps", 0, "p_hand_object_m"], [0.0, "a", 0.0]),
    "p bool": _set(["grasps", 0, "p_hand_object_m"], [0.0, True, 0.0]),
    "p far": _set(["grasps", 0, "p_hand_object_m"], [0.0, 0.0, 100.0]),
    "quat not unit": _set(["grasps", 0, "quat_xyzw_object_hand"], [0.0, 0.0, 0.0, 1.01]),
    "quat zero": _set(["grasps", 0, "quat_xyzw_object_hand"], [0.0, 0.0, 0.0, 0.0]),
    "quat length 3": _set(["grasps", 0, "quat_xyzw_object_hand"], [0.0, 0.0, 1.0]),
    "joint names reordered": _set(["grasps", 0, "joint_names"],
                                  list(ACTUATED_JOINT_NAMES[::-1])),
    "joint names short": _set(["grasps", 0, "joint_names"], list(ACTUATED_JOINT_NAMES[:11])),
    "q length 16": _set(["grasps", 0, "q_rad"], [0.0] * 16),
    "q above range": _set(["grasps", 1, "q_rad"], [0.0, 2.0] + [0.0] * 10),
    "q below range": _set(["grasps", 1, "q_rad"], [-1.0] + [0.0] * 11),
    "approach not unit": _set(["grasps", 0, "approach_dir_object"], [0.0, 0.0, -2.0]),
    "group 8": _set(["grasps", 0, "group"], 8),
    "group -1": _set(["grasps", 0, "group"], -1),
    "group float": _set(["grasps", 0, "group"], 1.5),
    "group bool": _set(["grasps", 0, "group"], True),
    "score string": _set(["grasps", 0, "score"], "high"),
    "score_kind empty": _set(["grasps", 0, "score_kind"], ""),
    "meta list": _set(["grasps", 0, "meta"], [1]),
}


@pytest.mark.parametrize("case", sorted(CORRUPT))
def test_corrupt_documents_rejected(case, tmp_path):
    doc = _good_doc()
    grasps_from_json(json.dumps(doc))  # the unmodified document is valid
    bad = copy.deepcopy(doc)
    CORRUPT[case](bad)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    with pytest.raises(ValueError):
        load_grasps(path)


@pytest.mark.parametrize(
    "text",
    [
        "",
        "{",
        "[]",
        "not json at all",
        '{"format": "tmd_torque/grasps", "version": 1, "grasps": [{"score": NaN}]}',
    ],
)
def test_unparseable_files_rejected(text, tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError):
        load_grasps(path)


def test_non_finite_numbers_rejected(tmp_path):
    doc = _good_doc()
    text = json.dumps(doc).replace(
        json.dumps(doc["grasps"][0]["p_hand_object_m"][0]), "NaN", 1)
    path = tmp_path / "nan.json"
    path.write_text(text)
    with pytest.raises(ValueError, match="non-finite|NaN"):
        load_grasps(path)
    path.write_text(json.dumps(doc).replace('"score": ', '"score": Infinity, "x": ', 1))
    with pytest.raises(ValueError):
        load_grasps(path)


def test_binary_and_missing_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_grasps(tmp_path / "nope.json")
    path = tmp_path / "bin.json"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(ValueError):
        load_grasps(path)


def test_quaternion_and_direction_renormalised_within_tolerance():
    doc = _good_doc()
    q = np.array(doc["grasps"][0]["quat_xyzw_object_hand"]) * (1 + 5e-5)
    doc["grasps"][0]["quat_xyzw_object_hand"] = q.tolist()
    g = grasps_from_json(json.dumps(doc))[0]
    assert np.linalg.norm(g.quat_xyzw_object_hand) == pytest.approx(1.0, abs=1e-15)
