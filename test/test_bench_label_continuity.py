"""The continuity bench's perturbations and summary (bench/bench_label_continuity.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

import bench_label_continuity as blc  # noqa: E402

from tmd_torque.grasps.format import Grasp  # noqa: E402


def _grasp() -> Grasp:
    return Grasp(object_spec="box:0.06,0.08,0.12", p_object_hand_m=np.array([0.0, -0.1, 0.06]),
                 quat_xyzw_object_hand=Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_quat(),
                 q_rad=np.linspace(0.1, 0.8, 12), approach_dir_object=np.array([0.0, 1.0, 0.0]))


def test_perturbations_have_the_stated_spread():
    g = _grasp()
    rng = np.random.default_rng(0)
    dq = np.array([blc.perturb_joints(g, rng).q_rad - g.q_rad for _ in range(400)])
    np.testing.assert_allclose(np.std(dq), np.deg2rad(0.2), rtol=0.05)
    dp, ang = [], []
    r0 = Rotation.from_quat(g.quat_xyzw_object_hand)
    for _ in range(2000):
        h = blc.perturb_pose(g, rng)
        dp.append(h.p_object_hand_m - g.p_object_hand_m)
        ang.append((Rotation.from_quat(h.quat_xyzw_object_hand) * r0.inv()).magnitude())
        assert abs(np.linalg.norm(h.quat_xyzw_object_hand) - 1) < 1e-12
        assert np.array_equal(h.q_rad, g.q_rad)
    np.testing.assert_allclose(np.std(dp), 0.3e-3, rtol=0.05)
    # |N(0, s^2)| has RMS s
    np.testing.assert_allclose(np.sqrt(np.mean(np.square(ang))), np.deg2rad(0.2), rtol=0.05)


def test_summary_counts_infeasible_and_quantiles():
    recs = [{"family": "mug", "collision": "coacd", "n_kept": 4, "total_s": 10.0, "grasps": [
        {"status": "ok", "f_g_max_n": 3.0,
         "joints": {"rel": [0.1, 0.2, 0.3], "infeasible": 1, "n_contacts": [3, 3, 3, 0]},
         "pose": {"rel": [0.0, 0.5], "infeasible": 2, "n_contacts": [3, 0, 0, 2]}},
        {"status": "skipped", "f_g_max_n": 0.05}]},
        {"family": "mug", "collision": "coacd", "n_kept": 0, "total_s": 2.0, "grasps": []}]
    (row,) = blc.summarise(recs, ["mug", "rock"])
    assert row["objects"] == 2 and row["yield_mean"] == 2.0 and row["yield_min"] == 0
    assert row["skipped"] == 1 and row["skip_share"] == 0.5
    assert row["joints"]["draws"] == 4 and row["joints"]["infeasible_share"] == 0.25
    assert np.isclose(row["joints"]["median"], 0.2)
    assert np.isclose(row["joints"]["q90"], np.percentile([0.1, 0.2, 0.3], 90))
    assert row["pose"]["infeasible_share"] == 0.5


def test_yield_summary_counts_usable_grasps_per_type_and_cpu():
    recs = [{"family": "rod", "collision": "hull", "n_kept": 9, "total_s": 10.0, "cpu_s": 18.0,
             "grasps": [{"status": "usable", "grasp_type": "precision", "f_g_max_n": 1.0}] * 8
             + [{"status": "skipped", "grasp_type": "tripod", "f_g_max_n": 0.0}]},
            {"family": "rod", "collision": "hull", "n_kept": 1, "total_s": 2.0, "cpu_s": 2.0,
             "grasps": [{"status": "usable", "grasp_type": "tripod", "f_g_max_n": 0.5}]}]
    (row,) = blc.summarise(recs, ["rod"], min_usable=8)
    assert row["usable_mean"] == 4.5 and row["usable_min"] == 1
    assert row["min_usable_share"] == 0.5 and row["usable_share_exact"]
    assert row["grasps_per_type"] == {"precision": {"closed": 8, "usable": 8},
                                      "tripod": {"closed": 2, "usable": 1}}
    assert np.isclose(row["cpu_s_per_usable"], 20.0 / 9)
    assert row["skipped"] == 1 and np.isclose(row["skip_share"], 0.1)
