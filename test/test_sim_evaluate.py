"""The optimizer torque source, the Sec. V-B/V-C evaluation and the optimizer predictor.

Grasp: ``tmd_torque.sim.examples.box_pinch_grasp`` (thumb against three fingers on a 4 x 10 x
10 cm box), which holds a few newtons in the simulation.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from tmd_torque.grasps.format import save_grasps
from tmd_torque.objects.loader import load_object
from tmd_torque.optimizer.from_grasp import problem_from_grasp
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.sim_source import OptimizerInfeasibleError, OptimizerTorques
from tmd_torque.optimizer.solver import solve
from tmd_torque.sim import cli as sim_cli
from tmd_torque.sim import evaluate as ev
from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
from tmd_torque.sim.protocol import GraspSimulation, sweep
from tmd_torque.sim.torque_sources import BaselineScaled, get_torque_source


@pytest.fixture(scope="module")
def box():
    return load_object(BOX_SPEC)


@pytest.fixture(scope="module")
def closed_sim(box):
    sim = GraspSimulation(box_pinch_grasp(box), box, seed=0)
    return sim, sim.close()


def test_optimizer_source_is_registered_and_solves_the_closed_grasp(closed_sim):
    sim, closed = closed_sim
    src = get_torque_source("optimizer")
    assert isinstance(src, OptimizerTorques)
    tau = src(closed, 2.0)
    # independent: the problem of the closed grasp, gravity along the object's -z in the hand
    pb, g_dir = problem_from_grasp(closed.grasp_closed(), closed.obj)
    R_oh = closed.grasp_closed().R_object_hand
    np.testing.assert_allclose(g_dir, R_oh.T @ [0.0, 0.0, -1.0], atol=1e-12)
    sol = solve(pb, gravity_wrench(2.0, g_dir), np.random.default_rng(0))
    assert sol.status == "optimal"
    np.testing.assert_allclose(tau, sol.tau_nm, atol=1e-9)
    # the torques balance the weight through the contact forces: tau = J^T f, G f = -w
    f = src.last_solution.f_contacts.ravel()
    np.testing.assert_allclose(pb.J_hand.T @ f, tau, atol=1e-9)
    np.testing.assert_allclose(pb.G @ f, -gravity_wrench(2.0, g_dir), atol=1e-6)
    # homogeneity: half the weight, half the torques (no limit active at 1 N / 2 N)
    np.testing.assert_allclose(src(closed, 1.0), 0.5 * tau, rtol=1e-4, atol=1e-7)
    with pytest.raises(OptimizerInfeasibleError) as err:
        src(closed, 500.0)
    assert err.value.reason == "torque_limits" and isinstance(err.value, ValueError)


def test_cli_sim_run_with_optimizer_torques(tmp_path, box, capsys):
    path = save_grasps(tmp_path / "grasps.json", [box_pinch_grasp(box)])
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "run", str(path), "--torques", "optimizer", "--f-g", "2",
                              "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["torques"] == "optimizer" and len(out["tau_nm"]) == 12
    assert out["broke"] is False
    args = parser.parse_args(["sim", "run", str(path), "--torques", "optimizer", "--f-g", "500"])
    with pytest.raises(ValueError, match="no torques hold"):
        args.func(args)


def test_top_down_scan_equals_the_full_sweep(box):
    grasp = box_pinch_grasp(box)
    full = sweep(grasp, box, BaselineScaled(), 1.0, 1.0, seed=0, extra_n=4.0)
    sim = GraspSimulation(grasp, box, seed=0)
    closed = sim.close()
    sim.apply_torques(BaselineScaled()(closed, 1.0))
    f_prime, n_runs = ev.f_prime_top_down(sim, full.forces_n)
    assert f_prime == full.f_prime_n
    assert n_runs == 1 + sum(1 for f in full.forces_n if f > f_prime)


def test_evaluate_is_resumable_and_summarised(tmp_path, box):
    grasps = [box_pinch_grasp(box)]
    cfg = ev.EvalConfig(step_n=1.0, extra_n=3.0)
    doc = ev.evaluate(grasps, tmp_path, n_grasps=1, config=cfg)
    rec = doc["grasps"]["0"]
    assert rec["skipped"] is None and 0.1 <= rec["f_g_n"] <= min(20.0, rec["f_g_max_n"])
    f_g = rec["f_g_n"]
    for name in ev.METHODS:
        m = rec["methods"][name]
        if m["held_whole_interval"]:
            assert m["f_prime_minus_f_g_n"] == 3.0
        else:
            assert m["f_prime_minus_f_g_n"] == pytest.approx((m["f_prime_n"] or 0.0) - f_g)
    # the baseline's constant torques do not depend on F_g; the optimizer's are minimal
    opt = np.array(rec["methods"]["optimizer"]["tau_nm"])
    assert np.linalg.norm(opt) < np.linalg.norm(rec["methods"]["baseline-constant"]["tau_nm"])
    # resumable: a second run finds the grasp done and changes nothing
    again = ev.evaluate(grasps, tmp_path, n_grasps=1, config=cfg)
    assert again["grasps"]["0"] == rec
    assert ev.load_results(tmp_path / ev.RESULTS_NAME)["grasps"]["0"] == rec
    with pytest.raises(ValueError):
        ev.evaluate(grasps, tmp_path, n_grasps=1, config=ev.EvalConfig(step_n=0.5))
    s = ev.summary(again)
    assert s["n_grasps"] == 1 and set(s["methods"]) == set(ev.METHODS)
    paths = ev.plots(again, tmp_path)
    assert all(p.is_file() and p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError):
        ev.load_results(tmp_path / "bad.json")


def test_round_robin_interleaves_objects():
    class G:
        def __init__(self, spec):
            self.object_spec = spec

    gs = [G("a"), G("a"), G("b"), G("a"), G("c"), G("b")]
    assert ev.round_robin(gs) == [0, 2, 4, 1, 5, 3]


def test_optimizer_predictor(box, closed_sim):
    from tmd_torque.control.predictors import PredictionInput, predict_safe
    from tmd_torque.optimizer.predictor import optimizer_predictor

    _, closed = closed_sim
    g = closed.grasp_closed()
    pred = optimizer_predictor(BOX_SPEC)
    assert pred.name == "optimizer" and pred.needs_hand_pose and not pred.needs_grid
    inp = PredictionInput(q_rad=g.q_rad, f_g_n=2.0, p_object_hand_m=g.p_hand_object_m,
                          quat_xyzw_object_hand=g.quat_xyzw_object_hand)
    out = predict_safe(pred, inp)
    pb, g_dir = problem_from_grasp(g, box)
    sol = solve(pb, gravity_wrench(2.0, g_dir), np.random.default_rng(0))
    np.testing.assert_allclose(out.tau_nm, sol.tau_nm, atol=1e-9)
    assert not out.clamped
    with pytest.raises(ValueError):
        predict_safe(pred, PredictionInput(q_rad=g.q_rad, f_g_n=2.0))      # no hand pose
    with pytest.raises(ValueError):
        predict_safe(pred, PredictionInput(q_rad=g.q_rad, f_g_n=500.0,
                                           p_object_hand_m=g.p_hand_object_m,
                                           quat_xyzw_object_hand=g.quat_xyzw_object_hand))
    with pytest.raises(ValueError):
        optimizer_predictor(BOX_SPEC, no_such_option=1)
