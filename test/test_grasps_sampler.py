"""Grasp sampler: geometry helpers, epsilon quality, grouping, closing to contact, determinism."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tmd_torque.grasps import cli
from tmd_torque.grasps.contacts import grasp_contacts
from tmd_torque.grasps.format import load_grasps
from tmd_torque.grasps.sampler import (
    ClosingScene,
    SamplerConfig,
    epsilon_quality,
    hand_rotation,
    sample_approach_dirs,
    sample_grasp_set,
    sample_grasps,
    spherical_kmeans,
)
from tmd_torque.hand.description import Q_MAX_RAD, Q_MIN_RAD
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object

BOX = "box:0.06,0.08,0.16"


@pytest.fixture(scope="module")
def kin():
    return HandKinematics()


#: fg_max without its wall-time cap: results depend on the seed alone, not the machine's load
CFG = SamplerConfig(fg_max_time_s=None)


@pytest.fixture(scope="module")
def box_set(kin):
    obj = load_object(BOX)
    return obj, *sample_grasp_set(obj, np.random.default_rng(7), n_candidates=80, kin=kin,
                                  config=CFG)


@pytest.fixture(scope="module")
def box_grasps(box_set):
    return box_set[0], box_set[1]


def _finger_forces_per_contact(scene):
    """finger_forces_n written contact by contact (MuJoCo's contact structs): the reference."""
    import mujoco

    f_obj, f_table = np.zeros(4), np.zeros(4)
    force = np.zeros(6)
    for i in range(scene.data.ncon):
        c = scene.data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        hg = g1 if g1 in scene.geom_finger else (g2 if g2 in scene.geom_finger else None)
        if hg is None or scene.geom_finger[hg] < 0:
            continue
        og = g2 if hg == g1 else g1
        out = f_table if og == scene.table_geom else (f_obj if og in scene.obj_geoms else None)
        if out is not None:
            mujoco.mj_contactForce(scene.model, scene.data, i, force)
            out[scene.geom_finger[hg]] += abs(force[0])
    return f_obj, f_table


@pytest.mark.slow  # make test-fast leaves it to make test
def test_finger_forces_match_a_per_contact_sum(box_grasps, kin):
    """The closing's stop test reads finger_forces_n every step (for the fingers still
    closing); it must equal the plain sum over MuJoCo's contacts (on the object and on the
    table, ``mj_contactForce`` per contact) at every step of a closing, bit for bit, for the
    fingers asked for and for all four."""
    obj, grasps = box_grasps
    scene = ClosingScene(obj, CFG, kin.hand)
    checked = {"steps": 0, "touching": 0, "masked": 0}
    fast = scene.finger_forces_n

    def compared(active=None):
        a, b = fast(active)
        ra, rb = _finger_forces_per_contact(scene)
        aa, ab = fast()
        np.testing.assert_array_equal(aa, ra)
        np.testing.assert_array_equal(ab, rb)
        mask = np.ones(4, bool) if active is None else np.asarray(active)
        np.testing.assert_array_equal(a, np.where(mask, ra, 0.0))
        np.testing.assert_array_equal(b, np.where(mask, rb, 0.0))
        checked["steps"] += 1
        checked["touching"] += bool(aa.any())
        checked["masked"] += bool((~mask).any() and (ra[~mask].any() or rb[~mask].any()))
        return a, b

    scene.finger_forces_n = compared
    for g in grasps[:3]:
        R = Rotation.from_quat(g.quat_xyzw_object_hand).as_matrix()
        q0 = np.asarray(g.q_rad, dtype=float).copy()
        q0[1::3] -= 0.3  # opened: the closing ramps it onto the object again
        q0[2::3] -= 0.3
        q0 = np.clip(q0, Q_MIN_RAD, Q_MAX_RAD)
        q16 = np.concatenate([[q0[3 * f], q0[3 * f + 1], q0[3 * f + 2], q0[3 * f + 2]]
                              for f in range(4)])
        scene.set_state(np.asarray(g.p_object_hand_m), R, q16)
        scene.close(q0)
    assert checked["steps"] > 100 and checked["touching"] > 10 and checked["masked"] > 10


def test_approach_dirs_and_rotation():
    rng = np.random.default_rng(0)
    a = sample_approach_dirs(rng, 500, 0.1)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-12)
    assert a[:, 2].max() <= 0.1 and a[:, 2].min() >= -1.0
    # Archimedes: z uniform -> mean of z on the cap = (-1 + 0.1) / 2
    assert abs(a[:, 2].mean() + 0.45) < 0.05
    for d, psi in zip(a[:20], rng.uniform(0, 6.3, 20), strict=True):
        R = hand_rotation(d, psi)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], d, atol=1e-12)
    # psi rotates about the approach axis
    R0, R1 = hand_rotation(a[0], 0.0), hand_rotation(a[0], 0.5)
    assert np.arccos(np.clip(R0[:, 0] @ R1[:, 0], -1, 1)) == pytest.approx(0.5)


def test_epsilon_quality_properties():
    # six contacts at the face centres of a cube, with friction: force closure
    p = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]]) * 0.05
    n = p / 0.05
    eps = epsilon_quality(p, n, np.zeros(3), 0.1, mu=0.5)
    assert eps > 0
    # frictionless face-centre contacts exert no torque: the wrenches span 3 dimensions only
    assert epsilon_quality(p, n, np.zeros(3), 0.1, mu=0.0) == 0.0
    # two antipodal contacts cannot resist a torque about their axis without torsion: no closure
    assert epsilon_quality(p[:2], n[:2], np.zeros(3), 0.1, mu=0.9) == 0.0
    # invariant under a translation of the whole configuration (exactly) and under a rotation
    # up to the orientation of the 8-edge cone polygons about each normal (a few percent)
    t = np.array([0.1, -0.2, 0.3])
    assert epsilon_quality(p + t, n, t, 0.1, mu=0.5) == pytest.approx(eps, rel=1e-9)
    R = Rotation.from_euler("xyz", [0.3, 1.1, -0.4]).as_matrix()
    eps_moved = epsilon_quality(p @ R.T + t, n @ R.T, t, 0.1, mu=0.5)
    assert eps_moved == pytest.approx(eps, rel=0.05)
    # more friction never lowers the quality
    assert epsilon_quality(p, n, np.zeros(3), 0.1, mu=0.8) >= eps


def test_spherical_kmeans_recovers_clusters():
    rng = np.random.default_rng(1)
    centres = np.array([[0, 0, -1.0], [1, 0, 0], [0, -1, 0]])
    pts = np.concatenate([c + 0.05 * rng.normal(size=(30, 3)) for c in centres])
    pts /= np.linalg.norm(pts, axis=1, keepdims=True)
    labels, C = spherical_kmeans(pts, 3, rng)
    for k in range(3):
        assert len(set(labels[30 * k: 30 * (k + 1)])) == 1
    assert np.max(np.abs(np.sort(C @ centres.T, axis=0)[-1] - 1)) < 0.01


def test_box_grasps_touch_the_object(box_grasps, kin):
    obj, grasps = box_grasps
    assert 8 <= len(grasps) <= 24
    groups = [g.group for g in grasps]
    assert set(groups) <= set(range(8))
    assert max(groups.count(k) for k in set(groups)) <= 3
    for g in grasps:
        c = grasp_contacts(g, obj, kin)
        assert "f4" in c.fingers_in_contact and len(c.fingers_in_contact) >= 2
        assert np.all(np.abs(c.distance_m) < 5e-3)
        assert np.all(g.q_rad >= Q_MIN_RAD) and np.all(g.q_rad <= Q_MAX_RAD)
        assert g.approach_dir_object[2] <= 0.1 + 1e-12
        # the palm faces the object: hand +z = approach direction
        np.testing.assert_allclose(g.R_object_hand[:, 2], g.approach_dir_object, atol=1e-9)
        assert g.score >= 0 and g.score_kind == "epsilon_gws"
        # no part of the hand's contact points lies deep inside the table
        p_obj = kin.contact_points_hand(g.q_rad)[0] @ g.R_object_hand.T + g.p_object_hand_m
        assert p_obj[:, 2].min() > -0.005
    # within a group, grasps are sorted by score
    for k in set(groups):
        s = [g.score for g in grasps if g.group == k]
        assert s == sorted(s, reverse=True)


@pytest.mark.slow  # make test-fast leaves it to make test
def test_sampler_deterministic_for_a_seed(box_grasps, kin):
    obj, grasps = box_grasps
    again = sample_grasps(obj, np.random.default_rng(7), n_candidates=80, kin=kin, config=CFG)
    assert len(again) == len(grasps)
    for g, h in zip(grasps, again, strict=True):
        np.testing.assert_array_equal(g.q_rad, h.q_rad)
        np.testing.assert_array_equal(g.p_object_hand_m, h.p_object_hand_m)
        assert g.group == h.group and g.score == h.score
    other = sample_grasps(obj, np.random.default_rng(8), n_candidates=80, kin=kin, config=CFG)
    assert not np.allclose(other[0].p_object_hand_m, grasps[0].p_object_hand_m)


def test_score_fn_hook(kin):
    obj = load_object("cylinder:0.03,0.10")
    calls = []

    def n_contacts(o, contacts, grasp):
        calls.append(len(contacts))
        return float(len(contacts))

    gs = sample_grasps(obj, np.random.default_rng(2), n_candidates=30, kin=kin,
                       score_fn=n_contacts, score_kind="n_contacts")
    assert gs and calls
    for g in gs:
        assert g.score_kind == "n_contacts"
        assert g.score == len(grasp_contacts(g, obj, kin))
    with pytest.raises(ValueError):
        sample_grasps(obj, np.random.default_rng(2), n_candidates=5, score_fn=3)
    with pytest.raises(ValueError):
        sample_grasps(obj, 42, n_candidates=5)
    with pytest.raises(ValueError):
        sample_grasps(obj, np.random.default_rng(2), n_candidates=0)


def test_cli_sample_writes_valid_file(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command", required=True)
    cli.add_parser(sub)
    out = tmp_path / "g.json"
    args = parser.parse_args(["grasps", "sample", "sphere:0.035", "-o", str(out), "--seed", "3",
                              "--candidates", "40"])
    assert args.func(args) in (0, 1)
    grasps = load_grasps(out)
    assert all(g.object_spec == "sphere:0.035" and g.meta["seed"] == 3 for g in grasps)
    assert json.loads(out.read_text())["format"] == "tmd_torque/grasps"
    args = parser.parse_args(["grasps", "info", str(out)])
    assert args.func(args) == 0
    assert f"{len(grasps)} grasps" in capsys.readouterr().out
    bad = parser.parse_args(["grasps", "sample", "box:1,1,1", "-o", str(tmp_path / "x.json")])
    with pytest.raises(ValueError):
        bad.func(bad)
    assert not (tmp_path / "x.json").exists()


def test_fg_max_score_ranks_by_the_optimizers_holdable_weight(tmp_path):
    """`grasps sample --score fg-max`: every kept grasp's score is its F_g^max, recomputed here
    independently from the saved grasp; within a group the scores are sorted."""
    from tmd_torque.cli import main as cli_main
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.optimizer.fg_max import fg_max

    out = tmp_path / "g.json"
    assert cli_main(["grasps", "sample", "box:0.05,0.07,0.12", "-o", str(out), "--seed", "1",
                     "--candidates", "24", "--score", "fg-max"]) == 0
    grasps = load_grasps(out)
    assert grasps and all(g.score_kind == "fg_max_n" for g in grasps)
    for g in grasps[:3]:
        problem, g_dir = problem_from_grasp(g)
        again = fg_max(problem, g_dir, np.random.default_rng(1)).f_g_max_n
        assert g.score == pytest.approx(again, rel=1e-6, abs=1e-9)
    for group in {g.group for g in grasps}:
        scores = [g.score for g in grasps if g.group == group]
        assert scores == sorted(scores, reverse=True)


def _protocol_problem(g, obj, kin, seed):
    """The label generator's view of a grasp (data.labels): closed in the protocol with pose
    noise ``seed``, the problem of the CLOSED grasp (measured q, actual pose)."""
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.sim.protocol import GraspSimulation

    closed = GraspSimulation(g, obj, seed=seed).close()
    return problem_from_grasp(closed.grasp_closed(), obj, kin)


def test_kept_grasps_hold_weight_after_the_protocols_closing(box_set, kin):
    """A kept grasp is a usable grasp: closed by the evaluation protocol (GraspSimulation, the
    default SimSettings, pose-noise seed = its index in the set, the label generator's seed),
    the closed grasp holds >= 0.5 N, checked here by the convex solver and the elastic solve at
    0.5 N (not by F_g^max's search); without the check the same seed returns grasps whose
    protocol closing holds less; groups with fewer than 3 accepted grasps are reported."""
    from tmd_torque.optimizer import convex
    from tmd_torque.optimizer.model import gravity_wrench
    from tmd_torque.optimizer.solver import solve

    obj, grasps, report = box_set
    assert grasps and report.min_fg_max_n == 0.5
    for j, g in enumerate(grasps):
        assert g.meta["protocol_seed"] == j
        assert g.meta["fg_verified_n"] >= 0.5 and g.meta["fg_max_threshold_n"] == 0.5
        assert g.meta["fg_max_rigid_bound_n"] >= g.meta["fg_verified_n"] * (1 - 1e-9)
        pb, g_dir = _protocol_problem(g, obj, kin, j)
        assert pb.n_contacts == g.meta["protocol_n_contacts"]
        assert convex.solve_convex(pb, gravity_wrench(0.5, g_dir)).status == "optimal"
        sol = solve(pb, gravity_wrench(0.5, g_dir), np.random.default_rng(0))
        assert sol.status == "optimal" and sol.torque_margin_nm >= 0
    assert [d["group"] for d in report.groups] == list(range(8))
    for d in report.groups:
        assert d["n_accepted"] == sum(g.group == d["group"] for g in grasps)
        assert d["filled"] == (d["n_accepted"] == 3)
        assert d["n_accepted"] <= d["n_checked"] <= d["n_candidates"]
    assert report.unfilled_groups == [d["group"] for d in report.groups if not d["filled"]]
    assert report.unfilled_groups   # this seed leaves groups unfilled: they are reported
    plain = sample_grasps(obj, np.random.default_rng(7), n_candidates=80, kin=kin,
                          config=SamplerConfig(min_fg_max_n=0.0))
    weak = 0
    for j, g in enumerate(plain):
        assert "fg_verified_n" not in g.meta and "protocol_seed" not in g.meta
        pb, g_dir = _protocol_problem(g, obj, kin, j)
        weak += (pb.n_contacts == 0 or convex.solve_convex(
            pb, gravity_wrench(0.5, g_dir)).status != "optimal")
    assert weak >= 1   # the grasp network's plain top 3 includes grasps that hold nothing
    with pytest.raises(ValueError):
        SamplerConfig(min_fg_max_n=-1.0)
    with pytest.raises(ValueError):
        SamplerConfig(sim_settings={"timestep_s": 0.002})
