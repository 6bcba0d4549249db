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
from tmd_torque.grasps.problem import problem_from_grasp
from tmd_torque.objects.loader import load_object
from tmd_torque.optimizer.model import gravity_wrench
from tmd_torque.optimizer.solver import solve
from tmd_torque.optimizer.solver import verify_point as solve_verify
from tmd_torque.parallel import RayExecutor
from tmd_torque.sim import cli as sim_cli
from tmd_torque.sim import evaluate as ev
from tmd_torque.sim import figures, report, results
from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
from tmd_torque.sim.protocol import GraspSimulation, sweep
from tmd_torque.torques import BaselineScaled, get_torque_source
from tmd_torque.torques.optimizer import OptimizerInfeasibleError, OptimizerTorques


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
    # homogeneity: half the 2 N solution holds 1 N (an exact equilibrium, independently
    # verified); the search at 1 N finds one as good within 1 % (this grasp's optimum is not
    # certified, so the two searches may end at different points of equal merit)
    two = src.last_solution
    assert solve_verify(pb, 0.5 * two.dq, 0.5 * two.dx, gravity_wrench(1.0, g_dir),
                        tol_n=1e-9) is not None
    half = src(closed, 1.0)
    assert np.sum(half**2) <= 1.01 * np.sum((0.5 * tau) ** 2)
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
    assert results.load_results(tmp_path / results.RESULTS_NAME)["grasps"]["0"] == rec
    with pytest.raises(ValueError):
        ev.evaluate(grasps, tmp_path, n_grasps=1, config=ev.EvalConfig(step_n=0.5))
    s = report.summary(again)
    assert s["n_grasps"] == 1 and set(s["methods"]) == set(ev.METHODS)
    paths = figures.evaluation_plots(again, tmp_path)
    assert all(p.is_file() and p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError):
        results.load_results(tmp_path / "bad.json")


def test_round_robin_interleaves_objects():
    class G:
        def __init__(self, spec):
            self.object_spec = spec

    gs = [G("a"), G("a"), G("b"), G("a"), G("c"), G("b")]
    assert ev.round_robin(gs) == [0, 2, 4, 1, 5, 3]


def test_optimizer_predictor(box, closed_sim):
    from tmd_torque.torques import PredictionInput, predict_safe
    from tmd_torque.torques.optimizer import optimizer_predictor

    _, closed = closed_sim
    g = closed.grasp_closed()
    pred = optimizer_predictor(BOX_SPEC)
    assert pred.name == "optimizer" and pred.needs_hand_pose and not pred.needs_grid
    inp = PredictionInput(q_rad=g.q_rad, f_g_n=2.0, p_object_hand_m=g.p_object_hand_m,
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
                                           p_object_hand_m=g.p_object_hand_m,
                                           quat_xyzw_object_hand=g.quat_xyzw_object_hand))
    with pytest.raises(ValueError):
        optimizer_predictor(BOX_SPEC, no_such_option=1)


def _fd_point_jacobian(kin, q12, link, p_hand_m, eps=1e-6):
    """Independent J of a point rigidly attached to ``link``: central differences of
    p(q) = R_l(q) R_l(q0)^T (p - p_l(q0)) + p_l(q) from Pinocchio's link poses."""
    R0, p0 = kin.link_poses(q12)[link]
    r_link = R0.T @ (np.asarray(p_hand_m) - p0)
    J = np.zeros((3, 12))
    for j in range(12):
        dq = np.zeros(12)
        dq[j] = eps
        Rp, pp = kin.link_poses(q12 + dq)[link]
        Rm, pm = kin.link_poses(q12 - dq)[link]
        J[:, j] = ((Rp @ r_link + pp) - (Rm @ r_link + pm)) / (2 * eps)
    return J


def test_optimizer_on_mujoco_contacts(closed_sim):
    from tmd_torque.torques.optimizer import mujoco_contact_problem

    sim, closed = closed_sim
    src = OptimizerTorques(contacts="mujoco")
    pb, g_dir, links = mujoco_contact_problem(closed, src.kin)
    cs = [c for c in closed.contacts if c.body in src.kin.frame_names]
    assert pb.n_contacts == len(cs) >= 2 and links == [c.body for c in cs]
    np.testing.assert_allclose(pb.p_contact_hand_m, [c.p_hand_m for c in cs], atol=1e-12)
    np.testing.assert_allclose(pb.n_contact_hand, [c.n_hand for c in cs], atol=1e-9)
    for k, c in enumerate(cs):
        J_fd = _fd_point_jacobian(src.kin, closed.q_closed_rad, c.body, c.p_hand_m)
        np.testing.assert_allclose(pb.J_hand[3 * k:3 * k + 3], J_fd, atol=1e-6)
    # MuJoCo's normal: from the object toward the finger that carries the contact
    for c in cs:
        R, p = src.kin.link_poses(closed.q_closed_rad)[c.body]
        assert np.dot(c.n_hand, p - c.p_hand_m) > -0.02  # link origin lies outside the object
    # the source solves exactly this problem: the same status and torques as solve() on it
    ref = solve(pb, gravity_wrench(0.5, g_dir), np.random.default_rng(0))
    if ref.status == "optimal":
        np.testing.assert_allclose(src(closed, 0.5), ref.tau_nm, atol=1e-9)
    else:  # MuJoCo gives few contacts per finger (see bench/diagnose_holding.py)
        with pytest.raises(OptimizerInfeasibleError) as err:
            src(closed, 0.5)
        assert err.value.reason == ref.reason
    with pytest.raises(ValueError, match="contacts"):
        OptimizerTorques(contacts="nearest")


def test_noslip_setting_is_validated_and_applied(box):
    from tmd_torque.sim.settings import SimSettings

    for bad in (-1, 2.5, True, 10_000):
        with pytest.raises(ValueError, match="noslip"):
            SimSettings(noslip_iterations=bad)
    sim = GraspSimulation(box_pinch_grasp(box), box, settings=SimSettings(noslip_iterations=3))
    assert sim.model.opt.noslip_iterations == 3
    assert SimSettings().noslip_iterations == 10


def test_noslip_removes_friction_creep_below_the_limit():
    """MuJoCo's soft friction creeps below the Coulomb limit; noslip makes it stick (the reason
    for ``SimSettings.noslip_iterations``). A box on a 20 deg slope (tan = 0.36 < mu = 0.9), the
    fingertip contact parameters of the hand; slide distance over 1 s after settling."""
    import math

    import mujoco

    from tmd_torque.hand import mjcf

    def slide_mm(noslip: int) -> float:
        xml = f"""<mujoco><option timestep="0.002" cone="elliptic" impratio="10"
          noslip_iterations="{noslip}"/><worldbody>
          <geom type="plane" size="1 1 0.1" euler="0 {math.radians(20)} 0" friction="0.9"
                solref="{" ".join(map(str, mjcf.TIP_SOLREF))}"
                solimp="{" ".join(map(str, mjcf.TIP_SOLIMP))}"
                priority="1" condim="4"/>
          <body pos="0 0 0.03" euler="0 {math.radians(20)} 0"><freejoint/>
            <geom type="box" size="0.02 0.02 0.02" mass="0.2"/></body></worldbody></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_step(m, d, nstep=250)
        x0 = d.qpos[:3].copy()
        mujoco.mj_step(m, d, nstep=500)
        return 1e3 * float(np.linalg.norm(d.qpos[:3] - x0))

    # measured: 5e-3 mm creep (0.2 kg on a plane; through the light, impedance-controlled
    # fingers of a grasp it reaches mm/s), 0 with noslip
    creep, stick = slide_mm(0), slide_mm(10)
    assert creep > 2e-3 and stick < 0.05 * creep


def test_noslip_reduces_the_drop_of_a_held_grasp(box):
    """The box pinch grasp holding F = 2 N with baseline-scaled torques for F_g = 2 N: the
    object's drop over the hold with MuJoCo's soft friction vs with noslip (the protocol's
    own drop measure and MuJoCo's object pose, the same run otherwise)."""
    from tmd_torque.sim.settings import SimSettings

    drops = {}
    for ns in (0, 10):
        st = SimSettings(noslip_iterations=ns, stop_at_break=False, hold_time_s=0.5)
        sim = GraspSimulation(box_pinch_grasp(box), box, seed=0, settings=st)
        closed = sim.close()
        sim.apply_torques(BaselineScaled()(closed, 2.0))
        drops[ns] = sim.hold(2.0).max_drop_mm
    assert drops[10] < drops[0]


def _strip_times(rec):
    out = {k: v for k, v in rec.items() if k != "wall_time_s"}
    out["methods"] = {m: {k: v for k, v in d.items() if k != "wall_time_s"}
                      for m, d in rec.get("methods", {}).items()}
    return out


def test_ray_path_equals_serial_and_sources_can_be_added(tmp_path, box):
    grasps = [box_pinch_grasp(box), box_pinch_grasp(box)]
    base = dict(step_n=1.0, extra_n=2.0)
    both = ("baseline-constant", "baseline-scaled")
    serial = ev.evaluate(grasps, tmp_path / "s", n_grasps=2, config=ev.EvalConfig(methods=both,
                                                                                  **base))
    assert len(serial["grasps"]) == 2 and serial["runs"][-1]["engine"] == "serial"
    # Ray, 1 worker: the first source only, then the second added to the same folder
    one = ev.evaluate(grasps, tmp_path / "r", n_grasps=2, executor=RayExecutor(1),
                      config=ev.EvalConfig(methods=both[:1], **base))
    assert set(one["grasps"]["0"]["methods"]) == {"baseline-constant"}
    doc = ev.evaluate(grasps, tmp_path / "r", n_grasps=2, executor=RayExecutor(1),
                      config=ev.EvalConfig(methods=both[::-1], **base))
    assert doc["config"]["methods"] == ["baseline-constant", "baseline-scaled"]
    assert [r["engine"] for r in doc["runs"]] == ["ray", "ray"]
    assert [r["n_new"] for r in doc["runs"]] == [2, 2] and all(r["finished"] for r in doc["runs"])
    assert all(r["wall_s"] > 0 for r in doc["runs"])
    for k in ("0", "1"):
        assert _strip_times(doc["grasps"][k]) == _strip_times(serial["grasps"][k])
    assert results.load_results(tmp_path / "r" / results.RESULTS_NAME)["grasps"] == doc["grasps"]
    # a rerun has nothing to do; another force grid is another configuration
    again = ev.evaluate(grasps, tmp_path / "r", n_grasps=2, config=ev.EvalConfig(methods=both,
                                                                                 **base))
    assert again["runs"][-1]["n_new"] == 0 and again["grasps"] == doc["grasps"]
    with pytest.raises(ValueError, match="another configuration"):
        ev.evaluate(grasps, tmp_path / "r", n_grasps=2, executor=RayExecutor(1),
                    config=ev.EvalConfig(methods=both, step_n=0.5, extra_n=2.0))
    with pytest.raises(ValueError, match="unknown torque source"):
        ev.evaluate(grasps, tmp_path / "x", n_grasps=1, config=ev.EvalConfig(methods=("nope",)))


def test_f_g_does_not_depend_on_the_fg_max_search(monkeypatch, box):
    """F_g^max runs without a wall-time budget and F_g has a generator of its own, so a grasp's
    record does not depend on the load of the machine (how far the search got)."""
    from tmd_torque.optimizer import fg_max as fm_mod

    real, seen = fm_mod.fg_max, []

    def spy(problem, g_dir, rng, burn=0, **kw):
        seen.append(kw)
        rng.random(spy.burn)               # a search that drew more or fewer numbers
        return real(problem, g_dir, np.random.default_rng(0), **kw)

    monkeypatch.setattr(fm_mod, "fg_max", spy)
    cfg = ev.EvalConfig()
    recs = []
    for spy.burn in (0, 7):
        recs.append(ev.evaluate_grasp(box_pinch_grasp(box), box, 3, cfg, {}))
    assert all(kw["max_time_s"] is None for kw in seen)
    assert recs[0]["f_g_n"] == recs[1]["f_g_n"]
    expect = np.random.default_rng([0, 3, 1]).uniform(0.1, min(20.0, recs[0]["f_g_max_n"]))
    assert recs[0]["f_g_n"] == pytest.approx(expect)
    with pytest.raises(ValueError):
        ev.EvalConfig(fg_max_time_s=0.0)


def test_a_source_reporting_its_compute_time_is_recorded(box):
    class Timed:
        last_compute_s = float("nan")

        def __call__(self, closed, f_g_n):
            self.last_compute_s = 0.25
            return np.zeros(12)

    cfg = ev.EvalConfig(methods=("timed",), step_n=2.0, extra_n=2.0)
    rec = ev.evaluate_grasp(box_pinch_grasp(box), box, 0, cfg, {"timed": Timed()})
    assert rec["methods"]["timed"]["compute_s"] == 0.25
    doc = {"format": results.RESULTS_FORMAT, "config": {"methods": ["timed"]}, "grasps": {"0": rec}}
    assert report.summary(doc)["methods"]["timed"]["compute_s"] == {"q50": 0.25, "q99": 0.25}


def test_cli_evaluate_sample_only_reads_the_committed_benchmark_set(capsys):
    from tmd_torque.data.grasp_sets import V1_GRASP_FILE
    from tmd_torque.grasps.format import load_grasps

    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "evaluate", "--sample-only", "--no-progress"])
    assert (args.grasp_set, args.workers, args.address, args.sources) == (
        "v1", None, None, list(ev.METHODS))
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    grasps = load_grasps(V1_GRASP_FILE)
    assert out["grasp_file"] == str(V1_GRASP_FILE) and out["n_grasps"] == len(grasps)
    assert out["n_objects"] == len({g.object_spec for g in grasps})
    args = parser.parse_args(["sim", "evaluate", "--workers", "0"])
    with pytest.raises(ValueError, match="--workers must be >= 1"):
        args.func(args)
