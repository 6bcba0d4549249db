"""The label step takes the sampler's protocol closing (``reuse_closings``): the same labels.

Checked against the independent computation, the label step closing every grasp again
(``reuse_closings=False``), bit for bit; and the throughput bench's own identity check."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from tmd_torque.data import split
from tmd_torque.data.labels import LabelConfig, label_object

ROOT = Path(__file__).resolve().parents[1]
#: a cup (procedural index 11): a few grasps from few candidates
CFG = LabelConfig(seed=0, n_candidates=24, labels_per_grasp=2, fg_max_solves=4)


def _without_times(arrays: dict) -> dict:
    out = dict(arrays)
    summary = json.loads(str(out["summary_json"]))
    summary.pop("times")
    out["summary_json"] = np.array(json.dumps(summary, sort_keys=True))
    return out


@pytest.fixture(scope="module")
def both():
    entry = split.procedural_entry(11)
    return (label_object(entry, CFG, reuse_closings=True),
            label_object(entry, CFG, reuse_closings=False))


def test_reused_closings_give_the_labels_of_a_fresh_closing(both):
    (a, sa), (b, sb) = both
    assert sa["n_grasps"] >= 1 and sa["n_labels"] >= 1  # the object gives labels at all
    a, b = _without_times(a), _without_times(b)
    assert sorted(a) == sorted(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape, k
        assert x.tobytes() == y.tobytes(), k
    # the reused path closed nothing in the label step; the other closed every grasp
    assert sa["times"]["closing_s"] == 0.0 and sb["times"]["closing_s"] > 0.0


def test_closed_by_of_another_seed_or_grasp_is_refused():
    from tmd_torque.grasps.sampler import SamplerConfig, sample_grasps
    from tmd_torque.hand.kinematics import HandKinematics
    from tmd_torque.objects import load_object
    from tmd_torque.seeding import object_seed
    from tmd_torque.sim.protocol import close_and_bound
    from tmd_torque.sim.settings import SimSettings

    obj = load_object(split.procedural_entry(11).spec)
    kin = HandKinematics()
    closings: dict = {}
    # the label step's generator of this object: the grasps of the fixture above
    rng = np.random.default_rng([CFG.seed, object_seed("proc-11"), 0])
    grasps = sample_grasps(obj, rng, CFG.n_candidates, kin=kin, config=SamplerConfig(),
                           closings=closings)
    assert grasps and sorted(closings) == list(range(len(grasps)))
    kw = dict(obj=obj, settings=SimSettings(), kin=kin, fg_max_rng=np.random.default_rng(1),
              f_g_rng=None, f_g_min_n=0.1, f_g_cap_n=20.0, fg_max_solves=2)
    with pytest.raises(ValueError, match="closed_by"):
        close_and_bound(grasps[0], seed=1, closed_by=closings[0], **kw)
    if len(grasps) > 1:
        with pytest.raises(ValueError, match="closed_by"):
            close_and_bound(grasps[1], seed=0, closed_by=closings[0], **kw)
    b = close_and_bound(grasps[0], seed=0, closed_by=closings[0], **kw)
    assert b.sim is closings[0].sim and b.closing_s == 0.0
    # F_g^max's unit solution is its first solve: the unlimited one at 1 N, from the first
    # draws of its generator (the rigid bound before it draws nothing); solved here again
    from dataclasses import replace

    from tmd_torque.optimizer.model import gravity_wrench
    from tmd_torque.optimizer.solver import SolverOptions, solve

    u = b.fg_max.unit_solution
    assert u is not None and b.fg_max.unit_solution_load_n == 1.0
    ref = solve(b.problem.with_limits(), gravity_wrench(1.0, b.g_dir_hand),
                np.random.default_rng(1), replace(SolverOptions(), rescue_fraction=None))
    assert ref.status == u.status
    np.testing.assert_array_equal(ref.tau_nm, u.tau_nm)


def test_unit_from_fg_max_is_recorded_only_when_set_and_keeps_grasps_and_loads(both):
    from dataclasses import replace

    (a, _), _ = both
    assert "unit_from_fg_max" not in CFG.to_dict()
    cfg = replace(CFG, unit_from_fg_max=True)
    assert cfg.to_dict()["unit_from_fg_max"] is True
    assert LabelConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unit_from_fg_max"):
        LabelConfig(unit_from_fg_max=1)
    o, so = label_object(split.procedural_entry(11), cfg)
    # F_g^max and the draws are not touched: the same grasps, F_g^max and loads
    for k in ("grasps_json", "q_closed_rad", "f_g_max_n", "label_grasp", "f_g_n"):
        assert np.asarray(o[k]).tobytes() == np.asarray(a[k]).tobytes(), k
    assert json.loads(str(o["config_json"]))["unit_from_fg_max"] is True
    ok = o["status"] == "optimal"
    assert ok.any() and np.all(np.isfinite(o["tau_nm"][ok]))


def test_throughput_bench_finds_both_paths_identical(capsys):
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        import bench_throughput
    finally:
        sys.path.pop(0)
    assert bench_throughput.main(["--objects", "11", "--candidates", "24"]) == 0
    out = capsys.readouterr().out
    assert "labels identical on all 1 objects: True" in out
    assert "base: " in out and "new: " in out and "ratio new / base" in out
