"""tmd_torque.torques: one registry, one naming scheme, both faces per name, one adapter, the
compatibility modules and the layering (issue 10, "Where it lands")."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from tmd_torque import torques
from tmd_torque.torques.adapter import PredictorSource
from tmd_torque.torques.baselines import baseline_constant_nm, baseline_scaled_nm

PKG = Path(torques.__file__).resolve().parent.parent
BUILTIN = ("baseline_constant", "baseline_scaled", "network", "network_observed", "optimizer",
           "zero")


def test_one_registry_one_naming_scheme():
    assert set(BUILTIN) <= set(torques.torque_source_names())
    assert set(BUILTIN) <= set(torques.available())  # every built-in name has both faces
    assert all("-" not in n for n in torques.torque_source_names())
    # old spellings: input normalisation only
    for old, new in (("baseline-constant", "baseline_constant"),
                     ("baseline-scaled", "baseline_scaled"),
                     ("network-observed", "network_observed")):
        assert torques.canonical_name(old) == new
        assert torques.results_key(new) == old == torques.results_key(old)
    assert torques.results_key("optimizer") == "optimizer"
    assert torques.results_key("network") == "network"
    assert type(torques.get_torque_source("baseline-scaled")) is torques.BaselineScaled
    assert torques.make_predictor("baseline-constant").name == "baseline_constant"
    with pytest.raises(ValueError, match="unknown torque source"):
        torques.get_torque_source("baseline scaled")
    with pytest.raises(ValueError, match="unknown predictor"):
        torques.make_predictor("")


def test_evaluation_keys_stay_resumable():
    """Results files keep the method keys they had (the resume compares them)."""
    from tmd_torque.sim import evaluate as ev

    assert ev.METHODS == ("optimizer", "baseline-constant", "baseline-scaled")
    for m in ev.METHODS:
        assert torques.results_key(m) == m
        assert torques.canonical_name(m) in torques.torque_source_names()
    assert tuple(torques.results_key(m) for m in ("optimizer", "baseline_constant",
                                                  "baseline-scaled")) == ev.METHODS


def test_registration_canonicalises_and_refuses_duplicates():
    torques.register_torque_source("test-only-source", lambda: torques.ZeroTorques(),
                                   overwrite=True)
    assert "test_only_source" in torques.torque_source_names()
    assert "test_only_source" not in torques.available()  # simulation-only
    assert isinstance(torques.get_torque_source("test-only-source"), torques.ZeroTorques)
    with pytest.raises(ValueError, match="simulation-only"):
        torques.make_predictor("test_only_source")
    with pytest.raises(ValueError, match="already registered"):
        torques.register_torque_source("test_only-source", torques.ZeroTorques)
    # a predictor-only registration gets its simulation face from the one adapter
    torques.register("test-pred", lambda: torques.Predictor(
        "test_pred", lambda inp: np.full(12, inp.f_g_n), needs_q=False), overwrite=True)
    src = torques.get_torque_source("test_pred")
    assert type(src) is PredictorSource and src.name == "test_pred"
    np.testing.assert_array_equal(src(None, 0.25), np.full(12, 0.25))
    with pytest.raises(ValueError):
        torques.register("test_pred_bad", sdf="exact")  # neither face


def _fake_closed():
    rng = np.random.default_rng(0)
    quat = rng.normal(size=4)
    return SimpleNamespace(q_closed_rad=rng.uniform(0, 1, 12), p_object_hand_m=rng.normal(size=3),
                           quat_xyzw_object_hand=quat / np.linalg.norm(quat), obj="the object",
                           grasp=SimpleNamespace(meta={}))


def test_the_adapter_gives_the_closed_grasp_to_the_predictor():
    seen = []
    pred = torques.Predictor("rec", lambda inp: seen.append(inp) or np.arange(12.0),
                             needs_hand_pose=True, needs_object=True)
    closed = _fake_closed()
    tau = PredictorSource(pred)(closed, 3.0)
    np.testing.assert_array_equal(tau, np.arange(12.0))
    inp = seen[-1]
    np.testing.assert_array_equal(inp.q_rad, closed.q_closed_rad)
    np.testing.assert_array_equal(inp.p_object_hand_m, closed.p_object_hand_m)
    np.testing.assert_allclose(inp.quat_xyzw_object_hand, closed.quat_xyzw_object_hand,
                               atol=1e-15)
    assert inp.f_g_n == 3.0 and inp.obj == "the object" and inp.sdf is None
    with pytest.raises(ValueError, match="closed grasp"):
        PredictorSource(pred)(None, 3.0)
    with pytest.raises(ValueError, match="needs a grid"):
        PredictorSource(torques.Predictor("g", lambda inp: np.zeros(12), needs_grid=True))
    with pytest.raises(ValueError, match="sdf"):
        PredictorSource(pred, sdf="nearest")
    with pytest.raises(ValueError, match="needs the object"):
        torques.predict_safe(pred, torques.PredictionInput(
            q_rad=np.zeros(12), f_g_n=1.0, p_object_hand_m=np.zeros(3),
            quat_xyzw_object_hand=np.array([0, 0, 0, 1.0])))


@pytest.mark.parametrize("f_g", [0.0, 2.5, 40.0])
def test_baseline_faces_agree(f_g):
    closed = _fake_closed()
    for name, ref in (("baseline_constant", baseline_constant_nm()),
                      ("baseline_scaled", baseline_scaled_nm(f_g)), ("zero", np.zeros(12))):
        node = torques.predict_safe(torques.make_predictor(name),
                                    torques.PredictionInput(q_rad=np.zeros(12), f_g_n=f_g))
        src = torques.get_torque_source(name)
        np.testing.assert_array_equal(src(closed, f_g), ref)
        np.testing.assert_array_equal(src(None, f_g), ref)
        if not node.clamped:
            np.testing.assert_array_equal(node.tau_nm, ref)


def test_importing_the_registry_stays_light():
    code = ("import sys, tmd_torque.torques, tmd_torque.torques.registry, "
            "tmd_torque.torques.adapter, tmd_torque.torques.optimizer, "
            "tmd_torque.torques.network as s; "
            "heavy = [m for m in ('torch', 'pinocchio', 'clarabel', 'onnxruntime', 'mujoco') "
            "if m in sys.modules]; print(heavy); sys.exit(bool(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def _imports(path: Path) -> set[str]:
    mods = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module:
            mods.add(node.module)
        elif isinstance(node, ast.Import):
            mods.update(a.name for a in node.names)
    return mods


def test_layering():
    """torques sits below sim and control; control and optimizer do not import each other."""
    for f in (PKG / "torques").glob("*.py"):
        bad = {m for m in _imports(f) if m.startswith(("tmd_torque.sim", "tmd_torque.control",
                                                       "tmd_torque.ros"))}
        assert not bad, f"{f.name} imports {bad}"
    for f in (PKG / "control").glob("*.py"):
        assert not {m for m in _imports(f) if m.startswith("tmd_torque.optimizer")}, f.name
    for f in (PKG / "optimizer").glob("*.py"):
        assert not {m for m in _imports(f) if m.startswith("tmd_torque.control")}, f.name


def test_network_faces_agree_on_a_closed_grasp(tmp_path):
    """The simulation's network source is the node's network predictor on the adapter's inputs
    (q_closed, the actual pose, the exact SDF of the mesh in the hand frame)."""
    torch = pytest.importorskip("torch")
    from tmd_torque.hand.description import TAU_MAX_NM
    from tmd_torque.network.model import CONFIGS, TorqueNet
    from tmd_torque.network.weights import save_weights
    from tmd_torque.objects.loader import load_object
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID, sdf_for_object
    from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
    from tmd_torque.sim.protocol import GraspSimulation
    from tmd_torque.torques.adapter import T_hand_object
    from tmd_torque.torques.network import NetworkTorques

    torch.manual_seed(1)
    m = TorqueNet(CONFIGS["cpu"])
    m.set_normalisation(np.zeros(19), np.ones(19))
    base = tmp_path / "net"
    save_weights(m, base, {"note": "random test weights"})
    box = load_object(BOX_SPEC)
    closed = GraspSimulation(box_pinch_grasp(box), box, seed=0).close()
    src = NetworkTorques(weights=base, runtime="torch")
    assert src.name == "network" and not np.isfinite(src.last_compute_s)
    tau = src(closed, 3.0)
    assert src.last_compute_s > 0
    sdf = sdf_for_object(box.mesh, T_hand_object(closed.p_object_hand_m,
                                                 closed.quat_xyzw_object_hand), DEFAULT_GRID)
    node = torques.make_predictor("network", weights=str(base), runtime="torch")
    inp = torques.PredictionInput(
        q_rad=closed.q_closed_rad, f_g_n=3.0, p_object_hand_m=closed.p_object_hand_m,
        quat_xyzw_object_hand=closed.quat_xyzw_object_hand, sdf=sdf)
    np.testing.assert_array_equal(tau, node.fn(inp))  # the source returns the raw prediction
    out = torques.predict_safe(node, inp)  # the node's face clamps it
    np.testing.assert_array_equal(out.tau_nm, np.clip(tau, -TAU_MAX_NM, TAU_MAX_NM))
    obs = torques.make_predictor("network-observed", weights=str(base), runtime="torch")
    assert obs.name == "network_observed" and obs.needs_grid
    assert NetworkTorques(observed=True, weights=base, runtime="torch").name == \
        "network_observed"


def test_cli_evaluate_writes_the_results_keys_for_either_spelling(monkeypatch, tmp_path):
    import argparse

    from tmd_torque.grasps.format import save_grasps
    from tmd_torque.objects.loader import load_object
    from tmd_torque.sim import cli as sim_cli
    from tmd_torque.sim import evaluate as ev
    from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp

    class Stop(Exception):
        pass

    seen = {}

    def fake_evaluate(grasps, out, **kw):
        seen.update(kw)
        raise Stop

    monkeypatch.setattr(ev, "evaluate", fake_evaluate)
    path = save_grasps(tmp_path / "g.json", [box_pinch_grasp(load_object(BOX_SPEC))])
    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["sim", "evaluate", "--grasps", str(path), "--out",
                              str(tmp_path / "o"), "--methods", "baseline_constant",
                              "baseline-scaled", "optimizer", "network_observed"])
    with pytest.raises(Stop):
        args.func(args)
    assert seen["config"].methods == ("baseline-constant", "baseline-scaled", "optimizer",
                                      "network-observed")


def test_error_scaled_what_if_source_is_the_optimizer_plus_a_times_the_network_error():
    """``network_err<a>``: tau_opt + a (tau_net - tau_opt) on the same closed grasp and F_g
    (a = 0: the optimizer, a = 1: the network), simulation-only, range-checked, and its
    identity (which resumable results compare) names the weights and a."""
    from tmd_torque.torques.network import NetworkErrorScaled

    rng = np.random.default_rng(0)
    t_opt, t_net = rng.uniform(-1, 1, 12), rng.uniform(-1, 1, 12)
    seen = []
    for a in (0.0, 0.5, 1.0):
        src = torques.get_torque_source(f"network_err{a:.2f}")
        assert isinstance(src, NetworkErrorScaled) and src.name == f"network_err{a:.2f}"
        assert f"error factor {a!r}" in src.identity and src.network.net.sha256 in src.identity

        def opt(closed, f, rec=seen):
            rec.append(("opt", closed, f))
            return t_opt

        def net(closed, f, rec=seen):
            rec.append(("net", closed, f))
            return t_net
        src.optimizer, src.network = opt, net
        np.testing.assert_allclose(src("closed", 3.0), t_opt + a * (t_net - t_opt), atol=1e-15)
    assert seen[-2:] == [("opt", "closed", 3.0), ("net", "closed", 3.0)]
    with pytest.raises(ValueError, match="outside"):
        torques.get_torque_source("network_err2.50")
    with pytest.raises(ValueError):
        torques.make_predictor("network_err0.50")  # no node face
