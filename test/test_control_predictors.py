"""The predictor interface: validation, the clamp, and a bad predictor never leaking out."""

import numpy as np
import pytest

from tmd_torque import torques as predictors
from tmd_torque.hand import description as hand
from tmd_torque.torques.baselines import baseline_constant_nm


def _inp(**kw):
    args = dict(q_rad=np.zeros(12), f_g_n=5.0)
    args.update(kw)
    return predictors.PredictionInput(**args)


def test_baselines_through_the_registry():
    assert {"baseline_constant", "baseline_scaled"} <= set(predictors.available())
    out = predictors.predict_safe(predictors.make_predictor("baseline_scaled"), _inp())
    np.testing.assert_allclose(out.tau_nm, 0.5 * baseline_constant_nm())
    assert not out.clamped and out.predictor == "baseline_scaled"
    with pytest.raises(ValueError, match="unknown predictor"):
        predictors.make_predictor("nope")


def test_out_of_limit_predictions_are_clamped_and_flagged():
    big = predictors.Predictor("big", lambda inp: np.full(12, 100.0))
    out = predictors.predict_safe(big, _inp())
    np.testing.assert_array_equal(out.tau_nm, hand.TAU_MAX_NM)
    assert out.clamped


@pytest.mark.parametrize("bad", [np.full(12, np.nan), np.zeros(11), np.zeros((12, 1))])
def test_invalid_predictions_raise(bad):
    with pytest.raises(ValueError):
        predictors.predict_safe(predictors.Predictor("bad", lambda inp: bad), _inp())


@pytest.mark.parametrize("kw", [
    dict(q_rad=np.full(12, np.nan)), dict(q_rad=np.zeros(11)), dict(f_g_n=-1.0),
    dict(f_g_n=float("inf")), dict(p_object_hand_m=np.zeros(3)),
    dict(p_object_hand_m=np.zeros(3), quat_xyzw_object_hand=np.array([0, 0, 0, 2.0])),
    dict(sdf=np.full((4, 4, 4), np.nan)),
])
def test_invalid_inputs_raise(kw):
    with pytest.raises(ValueError):
        _inp(**kw)


def test_predictors_needing_inputs_refuse_without_them():
    needs = predictors.Predictor("needs", lambda inp: np.zeros(12), needs_hand_pose=True,
                                 needs_grid=True)
    with pytest.raises(ValueError, match="hand pose"):
        predictors.predict_safe(needs, _inp())
    with pytest.raises(ValueError, match="SDF"):
        predictors.predict_safe(needs, _inp(p_object_hand_m=np.zeros(3),
                                            quat_xyzw_object_hand=np.array([0, 0, 0, 1.0])))


def test_optimizer_predictor_matches_the_optimizer_on_the_grasp():
    """Through the registry, the optimizer predictor gives the torques of solving the grasp's own
    problem directly (independent path: problem_from_grasp + solve)."""
    from pathlib import Path

    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.optimizer.model import gravity_wrench
    from tmd_torque.optimizer.solver import solve

    grasp = load_grasps(Path(__file__).parent / "data" / "grasps_box.json")[2]
    pred = predictors.make_predictor("optimizer", object_spec=grasp.object_spec)
    assert pred.needs_hand_pose
    inp = _inp(q_rad=grasp.q_rad, f_g_n=1.0, p_object_hand_m=grasp.p_object_hand_m,
               quat_xyzw_object_hand=grasp.quat_xyzw_object_hand)
    out = predictors.predict_safe(pred, inp)
    problem, g_dir = problem_from_grasp(grasp)
    direct = solve(problem, gravity_wrench(1.0, g_dir), np.random.default_rng(0))
    assert direct.status == "optimal"
    np.testing.assert_allclose(out.tau_nm, direct.tau_nm, atol=1e-6)
    with pytest.raises(ValueError, match="does not take"):
        predictors.make_predictor("baseline_scaled", object_spec="box:0.1,0.1,0.1")
