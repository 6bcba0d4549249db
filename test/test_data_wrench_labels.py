"""Labels for a random external wrench (``LabelConfig.wrench_labels_per_grasp``): the bounds of
the drawn wrenches, the optimizer's equilibrium under them, the simulated verdict's agreement
with the weight test where the two coincide, and no change while the option is off."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tmd_torque.data import split
from tmd_torque.data.labels import (
    LABEL_FIELDS,
    WRENCH_FIELDS,
    LabelConfig,
    label_object,
    random_wrench,
)
from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM

TINY = dict(n_candidates=12, labels_per_grasp=2, fg_max_solves=4)


def test_random_wrench_bounds_and_isotropy():
    rng = np.random.default_rng(0)
    w = np.array([random_wrench(rng, 10.0, 0.3) for _ in range(4000)])
    f, t = np.linalg.norm(w[:, :3], axis=1), np.linalg.norm(w[:, 3:], axis=1)
    assert f.max() <= 10.0 and t.max() <= 0.3
    assert abs(np.median(f) - 5.0) < 0.3 and abs(np.median(t) - 0.15) < 0.01  # U(0, max)
    u = w[:, :3] / f[:, None]
    assert np.all(np.abs(u.mean(axis=0)) < 0.05)  # no preferred direction


def test_config_without_wrench_labels_is_recorded_as_before():
    d = LabelConfig(seed=0).to_dict()
    assert not any(k.startswith("wrench") for k in d)
    assert LabelConfig.from_dict(d) == LabelConfig(seed=0)
    on = LabelConfig(seed=0, wrench_labels_per_grasp=2).to_dict()
    assert on["wrench_labels_per_grasp"] == 2 and LabelConfig.from_dict(on).to_dict() == on
    with pytest.raises(ValueError, match="wrench"):
        LabelConfig(wrench_labels_per_grasp=-1)


@pytest.fixture(scope="module")
def labelled():
    entry = next(e for e in split.dataset_objects(6, 0, include_ycb=False)
                 if e.object_id == "proc-5")
    return label_object(entry, LabelConfig(seed=0, wrench_labels_per_grasp=2, **TINY))


def test_wrench_labels_of_one_object(labelled):
    arrays, summary = labelled
    assert set(LABEL_FIELDS) | set(WRENCH_FIELDS) <= set(arrays)
    gi = arrays["wrench_grasp"]
    labelled_grasps = sorted(set(arrays["label_grasp"].tolist()))
    assert len(labelled_grasps) >= 1
    assert sorted(gi.tolist()) == sorted(labelled_grasps * 2)  # 2 per labelled grasp
    w = arrays["wrench_hand"]
    assert np.all(np.linalg.norm(w[:, :3], axis=1) <= 10.0)
    assert np.all(np.linalg.norm(w[:, 3:], axis=1) <= 0.3)
    ok = arrays["wrench_status"] == "optimal"
    assert ok.any()
    tau = arrays["wrench_tau_nm"][ok]
    assert np.all(tau >= TAU_MIN_NM - 1e-9) and np.all(tau <= TAU_MAX_NM + 1e-9)
    assert np.all(arrays["wrench_sim_verified"] == ok)
    assert np.all(np.isnan(arrays["wrench_tau_nm"][~ok]))
    assert summary["n_wrench_labels"] == len(gi)
    assert json.loads(str(arrays["summary_json"]))["n_wrench_held"] == int(
        arrays["wrench_held"].sum())
    assert np.all(np.isfinite(arrays["wrench_translation_mm"][ok]))


def test_hold_wrench_equals_the_weight_test_for_a_downward_force():
    """hold_wrench((0, 0, -F), 0) applies the same xfrc as hold(F): the same motion."""
    from tmd_torque.data.labels import object_seed
    from tmd_torque.grasps.sampler import SamplerConfig, sample_grasps
    from tmd_torque.objects import load_object
    from tmd_torque.sim.protocol import GraspSimulation
    from tmd_torque.sim.settings import SimSettings

    entry = split.entry_from_id("proc-5")
    obj = load_object(entry.spec)
    grasps = sample_grasps(obj, np.random.default_rng([0, object_seed("proc-5"), 0]), 12,
                           config=SamplerConfig())
    assert grasps
    sim = GraspSimulation(grasps[0], obj, seed=0, settings=SimSettings(stop_at_break=False))
    sim.close()
    sim.apply_torques(np.full(12, 0.2))
    a = sim.hold(3.0)
    b = sim.hold_wrench(np.array([0.0, 0.0, -3.0]), np.zeros(3))
    assert a.translation_mm == b.translation_mm and a.rotation_deg == b.rotation_deg
    assert b.max_drop_mm >= a.max_drop_mm  # displacement in any direction >= the drop
    with pytest.raises(ValueError, match="finite"):
        sim.hold_wrench(np.array([np.nan, 0, 0]), np.zeros(3))
