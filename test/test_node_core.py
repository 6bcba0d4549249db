"""The logic the nodes call, without ROS: real-time pacing (tmd_torque.control.pacing), the
predictor options and the trained-grid check (tmd_torque.torques.options), the scenario
(tmd_torque.sim.scenario)."""

import math

import pytest

from tmd_torque.control.pacing import Pacer
from tmd_torque.network.serving import DEFAULT_RUNTIME
from tmd_torque.perception.sdf_grid import DEFAULT_GRID, GridSpec
from tmd_torque.torques.options import check_trained_grid, predictor_options


def _simulate(pacer: Pacer, ticks_wall_s):
    """Step as a node does: periods due at each tick time; returns the periods stepped."""
    n = 0
    for w in ticks_wall_s:
        k, _ = pacer.due(w, n)
        n += k
    return n


def test_pacing_follows_the_real_time_factor():
    T = 0.002  # noqa: N806
    for rtf in (1.0, 0.5, 2.0):
        p = Pacer(T, rtf, max_lag_s=0.1)
        p.anchor(10.0, 0)
        ticks = [10.0 + 0.004 * i for i in range(1, 501)]  # 2 s of 250 Hz ticks
        n = _simulate(p, ticks)
        # sim time = rtf x wall time, to within one period (floor)
        assert abs(n * T - rtf * 2.0) <= T + 1e-12, (rtf, n)
        assert p.overruns == 0


def test_pacing_drops_a_backlog_beyond_max_lag():
    T = 0.002  # noqa: N806
    p = Pacer(T, 1.0, max_lag_s=0.1)
    p.anchor(0.0, 0)
    k, dropped = p.due(1.0, 0)  # a 1 s stall: 500 periods due, at most 50 stepped
    assert (k, dropped) == (50, 450) and p.overruns == 1
    # the anchor moved: the next tick 4 ms later owes 2 periods, not the dropped backlog
    assert p.due(1.004, 50) == (2, 0)


def test_pacing_as_fast_as_possible_and_bad_settings():
    assert Pacer(0.002, 0.0, 0.1, fixed_periods=5).due(123.0, 7) == (5, 0)
    assert Pacer(0.002, 1.0, 0.1).due(-1.0, 0) == (0, 0)  # nothing due before the anchor
    for bad in (dict(period_s=0.0), dict(real_time_factor=-1.0),
                dict(real_time_factor=math.nan), dict(max_lag_s=0.0)):
        with pytest.raises(ValueError):
            Pacer(**{"period_s": 0.002, "real_time_factor": 1.0, "max_lag_s": 0.1, **bad})


def test_predictor_options():
    assert predictor_options("network") == {"weights": None, "runtime": DEFAULT_RUNTIME}
    assert predictor_options("network_observed", network_weights="/w/x",
                             network_runtime="torch") == {"weights": "/w/x", "runtime": "torch"}
    assert predictor_options("optimizer", object_spec="ycb:025_mug") == \
        {"object_spec": "ycb:025_mug"}
    # the network ignores object_spec; the others take no options without one
    assert "object_spec" not in predictor_options("network", object_spec="ycb:025_mug")
    assert predictor_options("baseline_scaled") == {}


def test_predictor_options_build_the_predictor():
    from tmd_torque import torques

    pred = torques.make_predictor("baseline_scaled", **predictor_options("baseline_scaled"))
    assert pred.name == "baseline_scaled"


def test_trained_grid_check():
    check_trained_grid(DEFAULT_GRID)
    check_trained_grid(GridSpec(centre_hand_m=tuple(c + 5e-7 for c in DEFAULT_GRID.centre_hand_m)))
    for other in (GridSpec(shape=(32, 32, 32)), GridSpec(resolution_m=0.004),
                  GridSpec(truncation_m=0.02),
                  GridSpec(centre_hand_m=(0.0, 0.0, DEFAULT_GRID.centre_hand_m[2]))):
        with pytest.raises(ValueError, match="not the grid the predictor was trained on"):
            check_trained_grid(other)


def test_scenario_built_in_and_bad_input(tmp_path):
    from tmd_torque.sim.scenario import make_scenario, sim_settings_for

    sc = make_scenario("", "", 0, 0.0, 3)
    assert sc.describe()["grasp_file"] == "<built-in box_pinch_grasp>" and sc.seed == 3
    heavy = make_scenario("", "", 0, 0.5, 0)
    assert heavy.obj.mass_kg == pytest.approx(0.5)
    for args, why in (((("", "", 1, 0.0, 0)), "only grasp_index 0"),
                      ((("", "", 0, -1.0, 0)), "object_mass_kg"),
                      ((("", "", 0, 100.0, 0)), "object_mass_kg"),
                      ((("", "", 0, 0.0, -1)), "seed")):
        with pytest.raises(ValueError, match=why):
            make_scenario(*args)
    with pytest.raises((ValueError, FileNotFoundError)):
        make_scenario("", str(tmp_path / "missing.json"), 0, 0.0, 0)
    s = sim_settings_for(1000.0, 4.0, 0.2)
    assert s.timestep_s == pytest.approx(0.001) and s.k_p_nm_per_rad == 4.0
    assert sim_settings_for(250.0, 5.0, 0.3).timestep_s == pytest.approx(0.002)
