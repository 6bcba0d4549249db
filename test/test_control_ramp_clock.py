"""The gravity ramp's estimate at the lift does not depend on how fast the machine runs.

The core ramp (``tmd_torque.control.gravity_ramp``) driven as impedance_setpoint drives it (its
timer calls ``update`` at 50 Hz on the node's clock, each lift pose calls
``observe_lift_height`` with the pose's stamp) against an independent model of the simulated
suite: the arm of ``tmd_torque.sim.bridge`` (rises at v while the lifting force, the latest
estimate that reached it, exceeds the weight m g), poses sampled at 100 Hz of sim time, every
message delivered after a latency in *wall* time. Wall time is simulated too: a simulation at
real-time factor rtf advances T of sim time per T / rtf of wall time. Nothing here reads a real
clock.

With the ramp on the simulation's clock (``use_sim_time``, what bringup runs) the estimate is
the same at rtf 1 and rtf 0.3 (a busy machine); on wall time it is not (the ramp rises 1/rtf
times faster per simulated second): the second case shows that the first can fail.
"""

from __future__ import annotations

import pytest

from tmd_torque.control.gravity_ramp import GravityRamp, RampConfig, RampState

PERIOD_S = 0.002        # the simulation's control period (sim s)
POSE_EVERY = 5          # poses every 5 periods: 100 Hz sim
RAMP_PERIOD_S = 0.02    # the node's ramp timer: 50 Hz on its clock
LIFT_SPEED_M_S = 0.03   # sim_bridge's default arm speed
CONFIG = RampConfig(f_g_start_n=0.5, f_g_max_n=20.0, rate_n_per_s=2.0,
                    lift_height_threshold_m=0.005)


def lift_estimate(weight_n: float, rtf: float, ramp_on_sim_clock: bool,
                  latency_wall_s: float = 0.005, t_end_sim_s: float = 15.0) -> float:
    """The ramp's frozen estimate (N) for an object of ``weight_n`` lifted by the model of the
    module docstring at real-time factor ``rtf``; the ramp's clock is the simulation's or the
    (simulated) wall clock."""
    ramp = GravityRamp(CONFIG)
    t_sim = 0.0

    def wall(t_sim_s):  # the wall time at which the simulation reaches t_sim_s
        return t_sim_s / rtf

    def ramp_clock(t_sim_s):
        return t_sim_s if ramp_on_sim_clock else wall(t_sim_s)

    ramp.start(ramp_clock(0.0))
    next_timer = ramp_clock(0.0)
    in_flight_ramp: list[tuple[float, float]] = []   # (arrival wall time, F)
    in_flight_pose: list[tuple[float, float, float]] = []  # (arrival wall, stamp, height)
    f_applied = 0.0
    h = 0.0
    z0 = None
    n = 0
    while t_sim < t_end_sim_s:
        now_wall = wall(t_sim)
        # deliveries due by now (both directions)
        while in_flight_ramp and in_flight_ramp[0][0] <= now_wall:
            f_applied = in_flight_ramp.pop(0)[1]
        while in_flight_pose and in_flight_pose[0][0] <= now_wall:
            _, stamp, z = in_flight_pose.pop(0)
            z0 = z if z0 is None else z0
            was = ramp.state
            ramp.observe_lift_height(stamp, z - z0)
            if was == RampState.RAMPING and ramp.state == RampState.LIFTED:
                in_flight_ramp.append((now_wall + latency_wall_s, ramp.f_g_estimate_n))
        # the node's ramp timer on its own clock
        while next_timer <= ramp_clock(t_sim):
            ramp.update(next_timer)
            in_flight_ramp.append((now_wall + latency_wall_s, ramp.f_g_estimate_n))
            next_timer += RAMP_PERIOD_S
        # one control period of the arm model (sim_bridge: rises while F_lift > m g)
        if f_applied > weight_n:
            h += LIFT_SPEED_M_S * PERIOD_S
        t_sim += PERIOD_S
        n += 1
        if n % POSE_EVERY == 0:
            in_flight_pose.append((wall(t_sim) + latency_wall_s, ramp_clock(t_sim), h))
        if ramp.state == RampState.LIFTED and not in_flight_ramp:
            break
    assert ramp.state == RampState.LIFTED, f"no lift detected: {ramp.state.name}"
    return ramp.f_g_estimate_n


@pytest.mark.parametrize("weight_n", [0.94, 4.77])
def test_estimate_on_the_sim_clock_is_the_same_at_any_real_time_factor(weight_n):
    quiet = lift_estimate(weight_n, rtf=1.0, ramp_on_sim_clock=True)
    busy = lift_estimate(weight_n, rtf=0.3, ramp_on_sim_clock=True)
    # the estimate exceeds the weight (the arm lifted), by the rate times the sim time from
    # the crossing to the measurement that showed h >= h_lift: h_lift / v plus at most one
    # ramp period and one pose period and the latencies
    bound = CONFIG.rate_n_per_s * (CONFIG.lift_height_threshold_m / LIFT_SPEED_M_S
                                   + RAMP_PERIOD_S + POSE_EVERY * PERIOD_S + 2 * 0.005)
    for estimate in (quiet, busy):
        assert weight_n < estimate <= weight_n + bound
    # rtf changes only the latencies in sim time (5 ms of wall time is 1.5 ms of sim at 0.3),
    # which may move the detection by one pose period
    assert busy == pytest.approx(
        quiet, abs=CONFIG.rate_n_per_s * (2 * 0.005 + POSE_EVERY * PERIOD_S) + 1e-9)


def test_estimate_on_wall_time_grows_when_the_simulation_runs_slow():
    """The failure the sim clock removes: a ramp on wall time rises 1/rtf times faster per
    simulated second, so the lift (h_lift / v of sim time) costs 1/rtf times the force."""
    quiet = lift_estimate(4.77, rtf=1.0, ramp_on_sim_clock=False)
    busy = lift_estimate(4.77, rtf=0.3, ramp_on_sim_clock=False)
    geometric = CONFIG.rate_n_per_s * CONFIG.lift_height_threshold_m / LIFT_SPEED_M_S
    assert busy - quiet > geometric * (1.0 / 0.3 - 1.0) * 0.8


def test_detection_at_the_measurement_time_removes_the_message_latency():
    """A pose that arrives 100 ms (sim) late still freezes the estimate at its own stamp."""
    prompt = lift_estimate(4.77, rtf=1.0, ramp_on_sim_clock=True, latency_wall_s=0.0)
    late = lift_estimate(4.77, rtf=1.0, ramp_on_sim_clock=True, latency_wall_s=0.1)
    # the late ramp messages also reach the arm 100 ms later: the crossing moves by that much
    # (rate x 0.1 s), but not by a second 100 ms from the pose's way back
    assert late - prompt == pytest.approx(CONFIG.rate_n_per_s * 0.1, abs=0.045)


def test_observe_lift_height_freezes_at_the_stamp_and_never_rises():
    ramp = GravityRamp(CONFIG)
    ramp.start(10.0)
    assert ramp.update(11.0) == pytest.approx(2.5)
    assert ramp.update(11.5) == pytest.approx(3.5)
    assert not ramp.observe_lift_height(11.2, 0.004)  # below the threshold
    assert ramp.state == RampState.RAMPING
    assert ramp.observe_lift_height(11.25, 0.006)  # measured before the last update
    assert ramp.state == RampState.LIFTED
    assert ramp.f_g_estimate_n == pytest.approx(0.5 + 2.0 * 1.25)
    assert ramp.t_lift_s == 11.25 and "lift height 6.0 mm" in ramp.reason
    assert ramp.update(20.0) == pytest.approx(3.0)  # frozen
    assert not ramp.observe_lift_height(20.0, 0.010)  # only while RAMPING
    # a measurement after the last update advances the ramp first
    ramp = GravityRamp(CONFIG)
    ramp.start(0.0)
    ramp.update(1.0)
    assert ramp.observe_lift_height(1.5, 0.006)
    assert ramp.f_g_estimate_n == pytest.approx(3.5)
    # across a pause (skip_to) the estimate is flat: a stamp inside the pause gets its value
    ramp = GravityRamp(CONFIG)
    ramp.start(0.0)
    ramp.update(1.0)                # 2.5 N
    ramp.skip_to(5.0)               # paused 1..5 s
    ramp.update(5.5)                # 3.5 N
    assert ramp.estimate_at(3.0) == pytest.approx(2.5)
    assert ramp.estimate_at(5.25) == pytest.approx(3.0)
    assert ramp.estimate_at(-1.0) == pytest.approx(0.5)  # before the oldest: the oldest
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError):
            ramp.observe_lift_height(bad, 0.01)
    with pytest.raises(ValueError):
        ramp.observe_lift_height(6.0, float("inf"))
    assert not ramp.observe_lift_height(6.0, float("nan"))  # unknown: ignored
