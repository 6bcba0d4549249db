"""Eq. (8), the torque clamp and the gravity ramp, checked against independent computations."""

import math

import numpy as np
import pytest

from tmd_torque.control.gravity_ramp import GravityRamp, RampConfig, RampState
from tmd_torque.control.impedance import clamp_torques, setpoint_q_d, torque_from_setpoint
from tmd_torque.hand import description as hand
from tmd_torque.torques.baselines import baseline_constant_nm, baseline_scaled_nm


def test_setpoint_is_eq8_and_inverts_the_impedance_law():
    rng = np.random.default_rng(0)
    tau = rng.uniform(-1.0, 1.0, 12)
    q_m = rng.uniform(-0.3, 1.2, 12)
    k_p = rng.uniform(2.0, 8.0, 12)
    q_d = setpoint_q_d(tau, q_m, k_p, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
    for i in range(12):  # element by element, no vector maths
        assert q_d[i] == pytest.approx(tau[i] / k_p[i] + q_m[i], abs=1e-12)
    # the impedance law at qdot = 0 gives back the torque
    np.testing.assert_allclose(torque_from_setpoint(q_d, q_m, k_p), tau, atol=1e-12)


def test_setpoint_clamps_to_the_limits_before_conversion():
    q_m = np.zeros(12)
    tau = np.full(12, 50.0)
    tau[0] = -50.0
    q_d = setpoint_q_d(tau, q_m, 5.0, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
    applied = torque_from_setpoint(q_d, q_m, 5.0)
    assert applied[0] == pytest.approx(hand.TAU_MIN_NM[0])
    np.testing.assert_allclose(applied[1:], hand.TAU_MAX_NM[1:])


@pytest.mark.parametrize("bad", [
    dict(tau_nm=[np.nan] + [0.0] * 11),
    dict(tau_nm=[0.0] * 11),
    dict(q_m_rad=[np.inf] + [0.0] * 11),
    dict(k_p_nm_per_rad=0.0),
    dict(k_p_nm_per_rad=-1.0),
    dict(tau_min_nm=1.0, tau_max_nm=-1.0),
])
def test_setpoint_rejects_bad_input(bad):
    args = dict(tau_nm=np.zeros(12), q_m_rad=np.zeros(12), k_p_nm_per_rad=5.0,
                tau_min_nm=hand.TAU_MIN_NM, tau_max_nm=hand.TAU_MAX_NM)
    args.update(bad)
    with pytest.raises(ValueError):
        setpoint_q_d(**args)


def test_clamp_matches_elementwise_min_max():
    rng = np.random.default_rng(1)
    tau = rng.uniform(-5, 5, 12)
    out = clamp_torques(tau, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
    limits = zip(tau, hand.TAU_MIN_NM, hand.TAU_MAX_NM, strict=True)
    expected = [min(max(t, lo), hi) for t, lo, hi in limits]
    np.testing.assert_array_equal(out, expected)


def test_baselines_are_the_papers_numbers():
    tau = baseline_constant_nm()
    for i, name in enumerate(hand.ACTUATED_JOINT_NAMES):
        expected = {"j0": 0.0, "j1": 1.6, "j2": 0.8}[name.split("_")[1]]
        assert tau[i] == expected
    np.testing.assert_allclose(baseline_scaled_nm(5.0), 0.5 * tau)
    assert np.all(tau <= hand.TAU_MAX_NM) and np.all(tau >= hand.TAU_MIN_NM)
    with pytest.raises(ValueError):
        baseline_scaled_nm(float("nan"))
    with pytest.raises(ValueError):
        baseline_scaled_nm(-1.0)


def test_ramp_rises_linearly_then_stops_on_lift():
    ramp = GravityRamp(RampConfig(f_g_start_n=0.5, f_g_max_n=20.0, rate_n_per_s=2.0,
                                  lift_height_threshold_m=0.005))
    assert ramp.state == RampState.IDLE and ramp.update(5.0) == 0.5  # idle: held
    ramp.start(10.0)
    assert ramp.update(11.0) == pytest.approx(2.5)
    assert ramp.update(11.5, lift_height_m=0.004) == pytest.approx(3.5)  # below threshold
    frozen = ramp.update(12.0, lift_height_m=0.006)
    assert ramp.state == RampState.LIFTED and frozen == pytest.approx(3.5)
    assert ramp.update(100.0) == frozen  # never raised again after the lift
    with pytest.raises(ValueError):
        ramp.start(101.0)  # only from IDLE
    ramp.reset()
    assert ramp.state == RampState.IDLE and ramp.f_g_estimate_n == 0.5


def test_ramp_saturates_and_never_exceeds_max():
    ramp = GravityRamp(RampConfig(f_g_start_n=1.0, f_g_max_n=3.0, rate_n_per_s=1.0))
    ramp.start(0.0)
    values = [ramp.update(t) for t in np.linspace(0.0, 10.0, 101)]
    assert max(values) == 3.0 and ramp.state == RampState.SATURATED
    assert all(b >= a for a, b in zip(values, values[1:], strict=False))  # monotone


def test_ramp_skip_to_pauses_without_a_jump():
    ramp = GravityRamp(RampConfig(f_g_start_n=0.5, f_g_max_n=20.0, rate_n_per_s=2.0))
    ramp.start(0.0)
    assert ramp.update(1.0) == pytest.approx(2.5)
    ramp.skip_to(11.0)  # paused for 10 s: still 2.5 N, then the ramp goes on at its rate
    assert ramp.update(11.0) == pytest.approx(2.5)
    assert ramp.update(11.5) == pytest.approx(3.5)
    with pytest.raises(ValueError):
        ramp.skip_to(5.0)  # backwards
    ramp.update(12.0, lifted=True)
    ramp.skip_to(50.0)  # LIFTED holds its estimate with or without a pause
    assert ramp.state == RampState.LIFTED and ramp.update(60.0) == pytest.approx(3.5)
    idle = GravityRamp()
    idle.skip_to(3.0)
    idle.start(4.0)
    assert idle.update(5.0) == pytest.approx(idle.config.f_g_start_n + idle.config.rate_n_per_s)


def test_ramp_lift_signal_and_bad_times():
    ramp = GravityRamp()
    ramp.start(0.0)
    ramp.update(1.0)
    ramp.update(1.5, lifted=True)
    assert ramp.state == RampState.LIFTED and ramp.reason == "lift signal"
    ramp = GravityRamp()
    ramp.start(0.0)
    ramp.update(1.0)
    with pytest.raises(ValueError):
        ramp.update(0.5)  # backwards
    with pytest.raises(ValueError):
        ramp.update(math.nan)
    for bad in (dict(rate_n_per_s=0.0), dict(f_g_start_n=5.0, f_g_max_n=1.0),
                dict(f_g_max_n=math.inf)):
        with pytest.raises(ValueError):
            RampConfig(**bad)
