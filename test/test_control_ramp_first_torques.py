"""The gravity ramp's estimate at the lift does not grow with how long the first torques take.

``make demo`` starts the ramp as soon as the scenario is loaded; the suite's first torques need
the first SDF grid (the voxelizer's completion of a point cloud taken at 1 Hz of sim time, and on
a cold start the voxelizer's compiled kernels first). Until torques reach the hand it holds the
object with its light touch, so the arm's rising lifting force lifts nothing; a ramp that rose
meanwhile froze, at the later lift, an estimate above the weight by its rate times that wait.
With ``RampConfig.torques_gap_s`` the ramp's time counts only while torques are applied
(``GravityRamp.note_applied``, as impedance_setpoint calls it for every set-point).

The model (independent of the node code, as test/test_control_ramp_clock.py): the simulation at
real-time factor rtf, the ramp's 50 Hz timer on the sim clock, the predictor's torques at 50 Hz
of sim time from the first grid on (a wall time ``t_grid_wall_s`` after the ramp's start), each
message delivered after a wall latency; the object rises at the arm's speed v while the hand has
torques and the lifting force that reached the arm exceeds the weight W; poses at 100 Hz sim.
The estimate expected from the ramp's definition alone: the object starts to rise when the
counted ramp reaches W, and is seen h_lift above its start h_lift / v later, so

    F_lift = W + r h_lift / v   (+ at most one ramp, one torque and one pose period of rate r,
                                   and the message latencies),

whatever t_grid_wall_s and rtf.
"""

from __future__ import annotations

import math

import pytest

from tmd_torque.control.gravity_ramp import GravityRamp, RampConfig, RampState

PERIOD_S = 0.002        # the simulation's control period (sim s)
POSE_EVERY = 5          # poses every 5 periods: 100 Hz sim
RAMP_PERIOD_S = 0.02    # the node's ramp timer: 50 Hz on the sim clock
TORQUE_PERIOD_S = 0.02  # torque_predictor's 50 Hz on the sim clock
LIFT_SPEED_M_S = 0.03   # sim_bridge's default arm speed
GAP_S = 0.25            # impedance_setpoint's max_torque_age_s
RATE = 2.0
H_LIFT_M = 0.005


def config(gap_s: float | None) -> RampConfig:
    return RampConfig(f_g_start_n=0.5, f_g_max_n=20.0, rate_n_per_s=RATE,
                      lift_height_threshold_m=H_LIFT_M, torques_gap_s=gap_s)


def lift_estimate(weight_n: float, rtf: float, t_grid_wall_s: float, gap_s: float | None,
                  latency_wall_s: float = 0.005, stall_sim_s: tuple[float, float] | None = None
                  ) -> float:
    """The ramp's frozen estimate (N) in the model of the module docstring. ``stall_sim_s``:
    (from, to) sim seconds after the first torques in which the predictor sends none."""
    ramp = GravityRamp(config(gap_s))
    t_end_sim_s = t_grid_wall_s * rtf + 15.0
    t_sim = 0.0
    ramp.start(0.0)
    next_timer = 0.0
    t_first_torques = None  # sim time of the predictor's first message
    next_torques = None
    to_arm: list[tuple[float, float]] = []        # (arrival wall, F) gravity_ramp -> sim_bridge
    to_node: list[tuple[float, float]] = []       # (arrival wall, stamp) torques -> impedance
    to_node_pose: list[tuple[float, float, float]] = []  # (arrival wall, stamp, z)
    f_arm = 0.0
    gripped = False
    z = 0.0
    z0 = None
    n = 0
    while t_sim < t_end_sim_s:
        now_wall = t_sim / rtf
        while to_arm and to_arm[0][0] <= now_wall:
            f_arm = to_arm.pop(0)[1]
        while to_node and to_node[0][0] <= now_wall:
            to_node.pop(0)
            ramp.note_applied(t_sim)  # impedance_setpoint: a set-point, at its clock's now
            gripped = True            # and the hand applies it from the next period
        while to_node_pose and to_node_pose[0][0] <= now_wall:
            _, stamp, zz = to_node_pose.pop(0)
            z0 = zz if z0 is None else z0
            if ramp.observe_lift_height(stamp, zz - z0):
                to_arm.append((now_wall + latency_wall_s, ramp.f_g_estimate_n))
        while next_timer <= t_sim:
            ramp.update(next_timer)
            to_arm.append((now_wall + latency_wall_s, ramp.f_g_estimate_n))
            next_timer += RAMP_PERIOD_S
        # the predictor: its first grid a wall time t_grid_wall_s after the start
        if t_first_torques is None and now_wall >= t_grid_wall_s:
            t_first_torques = next_torques = t_sim
        while next_torques is not None and next_torques <= t_sim:
            stalled = stall_sim_s is not None and (
                stall_sim_s[0] <= next_torques - t_first_torques < stall_sim_s[1])
            if not stalled:
                to_node.append((now_wall + latency_wall_s, next_torques))
            next_torques += TORQUE_PERIOD_S
        if gripped and f_arm > weight_n:
            z += LIFT_SPEED_M_S * PERIOD_S
        t_sim += PERIOD_S
        n += 1
        if n % POSE_EVERY == 0:
            to_node_pose.append((t_sim / rtf + latency_wall_s, t_sim, z))
        if ramp.state != RampState.RAMPING:
            break
    assert ramp.state == RampState.LIFTED, f"no lift detected: {ramp.state.name}"
    return ramp.f_g_estimate_n


def expected_estimate(weight_n: float) -> float:
    """F_lift = W + r h_lift / v (module docstring)."""
    return weight_n + RATE * H_LIFT_M / LIFT_SPEED_M_S


#: one ramp, one torque and one pose period of rate r, and the latencies (a few ms): 0.1 N
TOL_N = RATE * (RAMP_PERIOD_S + TORQUE_PERIOD_S + POSE_EVERY * PERIOD_S) + 0.02


@pytest.mark.parametrize("weight_n", [0.94, 4.77])
@pytest.mark.parametrize("rtf", [1.0, 0.3])
@pytest.mark.parametrize("t_grid_wall_s", [0.0, 5.0, 20.0])
def test_estimate_does_not_grow_with_the_wait_for_the_first_torques(weight_n, rtf,
                                                                     t_grid_wall_s):
    est = lift_estimate(weight_n, rtf, t_grid_wall_s, GAP_S)
    assert est == pytest.approx(expected_estimate(weight_n), abs=TOL_N)
    assert est >= weight_n  # the object lifted only once the estimate reached its weight


def test_a_ramp_that_does_not_wait_overshoots_by_its_rate_times_the_wait():
    """The same model with the ramp counting from its start (no gap): the first torques 5 s
    of wall after the start at rtf 0.3 (1.5 s of sim) find the estimate at F_start + r 1.5 s =
    3.5 N; the pear (0.94 N) lifts at once and freezes about 2.6 N above F_lift; 20 s of wall
    (6 s of sim) put the bleach cleanser (4.77 N) about 7.4 N above: the check above can
    fail."""
    for w, t_grid, above in ((0.94, 5.0, 2.0), (4.77, 20.0, 7.0)):
        late = lift_estimate(w, 0.3, t_grid, None)
        expected_late = 0.5 + RATE * t_grid * 0.3 + RATE * H_LIFT_M / LIFT_SPEED_M_S
        assert late > expected_estimate(w) + above
        assert late == pytest.approx(expected_late, abs=TOL_N)
    # without the wait the two ramps agree
    assert lift_estimate(4.77, 0.3, 0.0, None) == pytest.approx(
        lift_estimate(4.77, 0.3, 0.0, GAP_S), abs=TOL_N)


def test_a_predictor_stall_mid_ramp_pauses_it():
    """Torques stop for 1 s of sim mid-ramp, before the lift (sim_bridge's watchdog holds
    the last set-point meanwhile): the ramp holds while none are applied, and the estimate at
    the lift is still F_lift."""
    w = 4.77
    stalled = lift_estimate(w, 1.0, 0.0, GAP_S, stall_sim_s=(0.5, 1.5))
    assert stalled == pytest.approx(expected_estimate(w), abs=TOL_N)


def test_ramp_holds_until_torques_and_resumes_without_a_jump():
    ramp = GravityRamp(config(0.25))
    ramp.start(10.0)
    for k in range(1, 51):  # 1 s of timer updates without torques
        ramp.update(10.0 + 0.02 * k)
    assert ramp.state == RampState.RAMPING and ramp.f_g_estimate_n == 0.5
    assert ramp.waiting_for_torques and "waiting for torques" in ramp.reason
    ramp.note_applied(11.0)
    ramp.update(11.02)  # counts (11.0, 11.02]: 0.02 s x 2 N/s
    assert ramp.f_g_estimate_n == pytest.approx(0.54)
    assert not ramp.waiting_for_torques and ramp.reason == "ramping: torques applied"
    for k in range(2, 11):
        ramp.note_applied(11.0 + 0.02 * k)
        ramp.update(11.0 + 0.02 * k)
    assert ramp.f_g_estimate_n == pytest.approx(0.5 + 2.0 * 0.2)
    held = ramp.f_g_estimate_n
    # torques stop at 11.2: counts until the gap (0.25 s) runs out, then holds
    for k in range(11, 61):
        ramp.update(11.0 + 0.02 * k)
    assert ramp.f_g_estimate_n == pytest.approx(held + 2.0 * 0.24)  # updates 11.22 ... 11.44
    assert ramp.waiting_for_torques
    # the lift freezes at the estimate of a time inside the pause: the held value
    ramp.note_applied(12.3)
    assert ramp.observe_lift_height(12.0, 0.006)
    assert ramp.f_g_estimate_n == pytest.approx(held + 2.0 * 0.24)
    assert ramp.state == RampState.LIFTED


def test_without_a_gap_the_ramp_rises_from_its_start():
    ramp = GravityRamp(config(None))
    ramp.start(0.0)
    ramp.update(1.0)
    assert ramp.f_g_estimate_n == pytest.approx(2.5) and not ramp.waiting_for_torques


def test_note_applied_counts_only_while_ramping():
    ramp = GravityRamp(config(0.25))
    ramp.note_applied(1.0)  # IDLE: ignored
    ramp.start(2.0)
    assert ramp.t_applied_s is None
    ramp.note_applied(2.1)
    ramp.note_applied(2.05)  # an older one does not move it back
    assert ramp.t_applied_s == 2.1
    with pytest.raises(ValueError, match="finite"):
        ramp.note_applied(math.nan)


@pytest.mark.parametrize("gap", [0.0, -1.0, math.inf, math.nan, True, "0.2"])
def test_bad_torques_gap_is_refused(gap):
    with pytest.raises(ValueError, match="torques_gap_s"):
        RampConfig(torques_gap_s=gap)
