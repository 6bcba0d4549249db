"""Fault tests of the node suite as deployed: separate processes over real DDS.

sim_bridge, impedance_setpoint and torque_predictor run as the installed executables with their
installed configuration (``suite_helpers.SuiteProcesses``); a test-side node
(``suite_helpers.SuiteObserver``) watches every topic, injects faults (rogue publishers,
malformed requests) and kills/restarts nodes with SIGKILL (a crash: no clean shutdown).

In every test the suite must never command torques outside the hand's limits: every ``torques``
message of the real predictor and every actuator torque the sim measures (tau_act = C^T effort16
from ``joint_states``) lies in [TAU_MIN_NM, TAU_MAX_NM], and every set-point is finite. Each test
also checks that the suite falls back or holds, and that it says so (``/rosout`` lines,
``/diagnostics``, service responses).

Recovery after an impedance_setpoint crash (what a user must do). The restarted node has a
fresh ramp in IDLE: the predictor publishes nothing while the ramp is idle ("gravity ramp is
idle"), so no set-point reaches the hand and sim_bridge keeps holding the last valid set-point;
the arm stops rising (the IDLE ramp's lifting force is 0) but never pushes down. To resume,
(1) restart the node with the estimate it had (``-p ramp.f_g_start_n:=<last gravity_ramp
f_g_estimate_n>``), (2) call ``impedance_setpoint/start_ramp``: the ramp resumes from that
estimate, so the grasp torques never drop below what held the object, and q_m is re-latched at
the held configuration; (3) publish ``object_lifted: true`` (the object is already in the air):
the ramp goes to LIFTED at once and freezes the estimate there, the state before the crash.
Without (3) the ramp goes on rising until the arm's rise shows the lift again, or saturates
(at the arm's top the rise cannot come). A plain ``start_ramp`` with the default 0.5 N would
re-grasp with a tenth of the torques while the object is in the air.
Caveat (measured, reported by the test, not asserted): the re-latch at (2) applies Eq. 8's
torques at the configuration the fingers have moved to since the first latch, i.e. the set-point
steps by k_p (q_now - q_m before the crash) (about 0.4 N m on some joints here, exactly the
difference between the measured actuator torques and Eq. 8's tau before the resume): the grasp
is re-applied with another torque distribution and the object moves in the hand (6-16 mm
measured; with MuJoCo's soft friction, before the sim's noslip setting, it once dropped 23 mm).
A seamless resume needs the held set-point q_d_held, which only sim_bridge (the hand's
controller) still has, so that the node could latch q_m = q_d_held - clamp(tau) / k_p.
A torque_predictor crash needs no action: the ramp state lives in impedance_setpoint, and the
restarted predictor resumes with the same estimate and the same latched q_m.

impedance_setpoint and torque_predictor are managed (lifecycle) nodes; started here with their
installed configuration (``autostart: true``) they configure and activate themselves, so a
restarted node is active again the same way, which the kill tests check over
``/<node>/get_state``. A managed stop (deactivate impedance_setpoint mid-hold) does to the hand
what the crash does (the sim holds the last set-point); reactivated, it latches q_m again at the
held configuration, with the same caveat as the resume after a crash.

The tests share one suite (module fixture) and run in file order; each brings the suite into
the state it needs. Bounded: about 25 s on a 2-core machine.
"""

from __future__ import annotations

import bisect
import json
import os
import re
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
import rclpy  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from std_msgs.msg import Bool, Float64MultiArray  # noqa: E402
from suite_helpers import SuiteObserver, SuiteProcesses  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.lifecycle import LifecycleClient  # noqa: E402
from tmd_torque.torques.baselines import baseline_scaled_nm  # noqa: E402
from tmd_torque_msgs.msg import GraspState, GravityRamp  # noqa: E402
from tmd_torque_msgs.srv import LoadScenario, PredictTorques  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NAMES = list(hand.ACTUATED_JOINT_NAMES)
K_P = 5.0            # N m/rad, config/impedance_setpoint.yaml and config/sim_bridge.yaml
COMMAND_TIMEOUT_S = 0.2  # config/sim_bridge.yaml command_timeout_s
MAX_RAMP_AGE_S = 0.5     # config/torque_predictor.yaml max_ramp_age_s
#: config/impedance_setpoint.yaml max_joint_state_age_s and config/torque_predictor.yaml
#: max_input_age_s: the last joint state before a kill of the sim is used this long after it
MAX_JS_AGE_S = 0.1
MAX_DROP_MM = 6.0    # held: the object drops (world -z, relative to the hand) less than this
DOWN_S = 1.5         # how long a killed node stays down
IN_FLIGHT_S = 0.1    # messages sent before a kill may still arrive this long after it


def _grasp_file() -> str:
    return os.path.join(get_package_share_directory("tmd_torque"), "grasps",
                        "ycb_006_mustard_bottle.json")


@pytest.fixture(scope="module")
def suite():
    rclpy.init()
    procs = obs = None
    try:  # (a failed start of the observer still stops the node processes)
        procs = SuiteProcesses()
        obs = SuiteObserver()
        up = obs.wait_for(lambda: obs.mode() is not None
                          and obs.clients["start_ramp"].service_is_ready()
                          and obs.clients["predict_torques"].service_is_ready()
                          and obs.clients["load_scenario"].service_is_ready(), 90.0)
        assert up, "suite did not come up:\n" + procs.tail()
        yield procs, obs
    finally:
        if obs is not None:
            obs.close()
        if procs is not None:
            procs.stop()
        rclpy.try_shutdown()


@pytest.fixture(scope="module")
def lifecycle(suite):
    """ChangeState / GetState calls from a test-side node with its own executor (as bringup
    makes them)."""
    node = rclpy.create_node("fault_test_lifecycle")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        yield LifecycleClient(node, lambda future, timeout_s: executor.spin_until_future_complete(
            future, timeout_sec=timeout_s))
    finally:
        executor.shutdown()
        node.destroy_node()


def _revive(procs: SuiteProcesses, obs: SuiteObserver) -> None:
    """Restart any node an earlier (failed) test left dead, so that each test starts from the
    whole suite."""
    t0 = time.monotonic()
    for exe in [exe for exe in procs.configs if not procs.alive(exe)]:
        procs.start(exe)
        # the node's own start line: after a SIGKILL the dead server's services still look
        # ready until DDS notices (a request sent then is lost), so wait for the new process
        assert obs.wait_log(exe, f"{exe} up", t0, timeout_s=60.0), procs.tail()


def _wait_ramp(obs: SuiteObserver, state: int, timeout_s: float) -> bool:
    return obs.wait_for(lambda: obs.ramp is not None and obs.ramp.state == state, timeout_s)


def _lift(obs: SuiteObserver) -> None:
    """The demo flow (grasp_lift_demo): load the YCB scenario, restart the ramp, wait for the
    lift; then hold a moment."""
    res = obs.call("load_scenario", LoadScenario.Request(
        grasp_file=_grasp_file(), grasp_index=0, seed=0), timeout_s=60.0)
    assert res.success, res.message
    assert obs.call("reset_ramp").success
    assert _wait_ramp(obs, GravityRamp.STATE_IDLE, 2.0)
    assert obs.call("start_ramp").success
    assert _wait_ramp(obs, GravityRamp.STATE_RAMPING, 2.0)
    assert _wait_ramp(obs, GravityRamp.STATE_LIFTED, 20.0), f"no lift: {obs.ramp}"
    assert obs.wait_for(lambda: obs.mode() == "commanded", 2.0)
    time.sleep(0.3)


def _first_hold(obs: SuiteObserver, t0: float):
    rows = [(t, s) for t, s in obs.since("status", t0) if s["mode"] == "hold"]
    return rows[0] if rows else (None, None)


def _level_at(obs: SuiteObserver, t: float) -> tuple[bytes, str]:
    """(level, message) of the sim_bridge status the observer received at ``t``."""
    return next((lv, msg) for t_row, lv, msg in obs.since("status_levels", t) if t_row == t)


def _check_hold(obs: SuiteObserver, t_kill: float, overruns_before: int):
    """sim_bridge went to hold after the kill and says why: its watchdog fires once the last
    set-point is older than command_timeout_s, never before; it checks before every stepping
    tick (4 ms), so it is late only when the sim process itself stalled, which it counts as an
    overrun (the slack of 0.3 s is for scheduling on a loaded machine). Returns (latency of the
    hold status after the kill (s), its reason)."""
    # a hold status received after the kill (the last status may be an older hold: on a loaded
    # machine a stall of the set-point chain before the kill can trip the watchdog too)
    assert obs.wait_for(lambda: _first_hold(obs, t_kill)[1] is not None, 5.0), obs.last("status")
    t_hold, status = _first_hold(obs, t_kill)
    m = re.search(r"no set-point for ([0-9.]+) s", status["reason"])
    assert m, f"hold reason does not say why: {status['reason']!r}"
    age_s = float(m.group(1))
    assert age_s >= COMMAND_TIMEOUT_S - 5e-4, status["reason"]  # (printed to 1 ms)
    assert age_s < COMMAND_TIMEOUT_S + 0.3 or status["overruns"] > overruns_before, status
    return t_hold - t_kill, status["reason"]


def _pump(obs: SuiteObserver, duration_s: float, publish, period_s: float = 0.02) -> int:
    """Call ``publish()`` every period for ``duration_s``; returns the number of calls."""
    n, t_end = 0, time.monotonic() + duration_s
    while time.monotonic() < t_end:
        publish()
        n += 1
        time.sleep(period_s)
    return n


def _grasp_state(q=None, f_g=3.0, names=NAMES, quat=(0.0, 0.0, 0.0, 1.0)) -> GraspState:
    msg = GraspState()
    msg.joint_names = list(names)
    msg.position_rad = [0.2] * len(names) if q is None else [float(v) for v in q]
    msg.f_g_n = float(f_g)
    (msg.hand_pose.orientation.x, msg.hand_pose.orientation.y, msg.hand_pose.orientation.z,
     msg.hand_pose.orientation.w) = quat
    msg.hand_pose.position.z = 0.1
    return msg


# -- e. malformed PredictTorques requests --------------------------------------------------------
def test_malformed_predict_requests_are_rejected_and_the_node_stays_up(suite):
    procs, obs = suite
    _revive(procs, obs)
    t0 = time.monotonic()
    q_nan = [0.2] * 12
    q_nan[4] = float("nan")
    cases = {
        "NaN joint angle": (_grasp_state(q=q_nan), "NaN"),
        "11 angles for 12 names": (_grasp_state(q=[0.2] * 11), "expected 12 values"),
        "11 joints": (_grasp_state(q=[0.2] * 11, names=NAMES[:11]), "missing joints"),
        "unknown joint": (_grasp_state(names=NAMES + ["f5_j0"]), "unknown joints"),
        "duplicate joint": (_grasp_state(names=NAMES[:11] + [NAMES[0]]), "duplicate"),
        "non-unit quaternion": (_grasp_state(quat=(0.0, 0.0, 0.0, 2.0)), "unit quaternion"),
        "NaN quaternion": (_grasp_state(quat=(float("nan"), 0.0, 0.0, 1.0)), "NaN"),
        "negative F_g": (_grasp_state(f_g=-1.0), "f_g_n"),
        "NaN F_g": (_grasp_state(f_g=float("nan")), "f_g_n"),
    }
    for what, (state, says) in cases.items():
        res = obs.call("predict_torques", PredictTorques.Request(grasp_state=state), 10.0)
        assert not res.success, what
        assert res.message.startswith("rejected") and says in res.message, (what, res.message)
        assert len(res.torques.effort_nm) == 0, what
        assert procs.alive("torque_predictor"), f"predictor died on {what}"
    # still serving: a valid request gives the scaled baseline tau_bs = (F_g / 10 N) tau_bc,
    # clamped (F_g = 15 N exceeds the proximal and coupled limits)
    for f_g in (3.0, 15.0):
        res = obs.call("predict_torques", PredictTorques.Request(grasp_state=_grasp_state(
            f_g=f_g)), 10.0)
        assert res.success, res.message
        expected = np.clip(baseline_scaled_nm(f_g), hand.TAU_MIN_NM, hand.TAU_MAX_NM)
        assert list(res.torques.joint_names) == NAMES
        np.testing.assert_allclose(res.torques.effort_nm, expected, atol=1e-12)
        assert res.torques.clamped == (f_g > 12.5)
    assert procs.alive("torque_predictor")
    obs.assert_within_limits(t0)


# -- a. a node killed and restarted mid-hold ----------------------------------------------------
def _creep_rate_mm_s(obs: SuiteObserver, duration_s: float = 1.0) -> float:
    """Drop rate of the object in the hand (mm/s) during fault-free holding, reported next to
    the hold under a fault (with MuJoCo's soft friction the grasp crept at about 1.5 mm/s
    without any fault; with the sim's noslip setting about 0.1 mm/s)."""
    t0 = time.monotonic()
    time.sleep(duration_s)
    t1 = time.monotonic()
    return obs.object_motion_mm(t0, t1)[1] / (t1 - t0)


def _held(obs: SuiteObserver, t0: float, t1: float):
    """The object stays in the hand over [t0, t1): within every DOWN_S of it the object drops
    (world -z relative to the hand) less than MAX_DROP_MM (a dropped object falls that far in
    35 ms; a slow creep of the grasp, up to 1.5 mm/s measured, passes also over the longer
    windows of a node restart on a loaded machine); returns (largest shift in the hand, drop)
    over the whole window (mm).

    The windows start at received ``hand_pose`` samples and each ends DOWN_S later or at the
    next sample, whichever is later, and the next starts at the last sample of the one before,
    so every pair of consecutive samples is inside one window: the observer's best-effort
    subscription can miss the 100 Hz stream for over a second on a loaded machine (seen once in
    CI: no sample in a 1.5 s window), and a gap is then checked across, not failed."""
    rows = obs.since("hand_pose", t0, t1)
    assert rows and obs.R_world_hand is not None, "no hand_pose / hand_pose_world in the window"
    times = [t for t, _ in rows]
    i = 0
    while i < len(times) - 1:
        t_end = max(times[i] + DOWN_S, times[i + 1] + 1e-9)
        shift_mm, drop_mm = obs.object_motion_mm(times[i], t_end)
        assert drop_mm < MAX_DROP_MM, (times[i] - t0, t_end - times[i], shift_mm, drop_mm)
        i = bisect.bisect_left(times, t_end) - 1  # the window's last sample (> i)
    return obs.object_motion_mm(t0, t1)


def test_impedance_killed_mid_hold_sim_holds_and_restart_resumes(suite, lifecycle):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    _lift(obs)
    ref_rate = _creep_rate_mm_s(obs)
    f_g = float(obs.ramp.f_g_estimate_n)
    _, q_d_before = obs.last("commands")

    overruns = obs.last("status")[1]["overruns"]
    t_kill = time.monotonic()
    procs.kill("impedance_setpoint")
    hold_s, reason = _check_hold(obs, t_kill, overruns)
    # /diagnostics: ERROR, the arm still lifts (the dead node's last estimate) an uncommanded hand
    level, message = _level_at(obs, _first_hold(obs, t_kill)[0])
    assert level == diag.ERROR and "uncommanded hand" in message, message
    time.sleep(DOWN_S)
    t_down = time.monotonic()
    # windows from when the observer had received what was published before the kill
    t_seen = obs.drained(t_kill)
    assert not obs.since("commands", t_seen + IN_FLIGHT_S, t_down)
    # the predictor stops once the ramp estimate is stale, and says why
    assert not obs.torques_published(t_kill + MAX_RAMP_AGE_S + IN_FLIGHT_S, t_down)
    assert obs.wait_log("torque_predictor", "gravity_ramp estimate is stale", t_kill)
    assert obs.wait_log("sim_bridge", "holding the last valid one", t_kill)
    assert obs.mode() == "hold"
    down = _held(obs, t_kill, t_down)

    # restart: a fresh ramp in IDLE; the predictor publishes nothing, the sim keeps holding
    t_restart = time.monotonic()
    # (node-qualified: a plain -p lands in the /** entry of config/shared.yaml, which the
    # node's own file, given after it, overrides)
    procs.start("impedance_setpoint", ["-p", f"impedance_setpoint:ramp.f_g_start_n:={f_g!r}"])
    # (the new process's start line and its IDLE ramp: the dead node's services may still
    # look ready to DDS, and a request sent to them would be lost)
    assert obs.wait_log("impedance_setpoint", "impedance_setpoint up", t_restart, 30.0), \
        procs.tail()
    assert lifecycle.get_state("impedance_setpoint") == "active"  # autostart, as at the start
    assert _wait_ramp(obs, GravityRamp.STATE_IDLE, 5.0)
    t_idle = time.monotonic()
    time.sleep(1.0)
    assert obs.wait_log("torque_predictor", "gravity ramp is idle", t_idle)
    t_idle_end = time.monotonic()
    assert not obs.torques_published(t_idle + IN_FLIGHT_S, t_idle_end)
    assert not obs.since("commands", t_seen + IN_FLIGHT_S, t_idle_end)
    assert obs.mode() == "hold"
    # the arm stops lifting (never pushes down) once the IDLE ramp reaches the sim; the status
    # comes at 2 Hz and a loaded machine delays it, so wait for it
    deadline = time.monotonic() + 5.0
    while obs.last("status")[1]["lift_force_n"] != 0.0 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert obs.last("status")[1]["lift_force_n"] == 0.0
    # the hold after the fault, no longer lifting, with the restarted node's ramp IDLE: the idle
    # state (waiting for ~/start_ramp, as between episodes), OK and saying so; the fault itself
    # was the ERROR above
    deadline = time.monotonic() + 5.0
    while "idle" not in obs.last("status_levels")[2] and time.monotonic() < deadline:
        time.sleep(0.05)
    _, level, message = obs.last("status_levels")
    assert "(idle: no gravity ramp running)" in message, message
    # OK (WARN only if this loaded machine made the sim lag, as the report then says)
    assert level == diag.OK or (level == diag.WARN and "backlog" in message), message
    idle = _held(obs, t_restart, t_idle_end)

    # resume from the last estimate (module docstring: restart, start_ramp, object_lifted)
    _, q_held, tau_held = obs.last("js")
    t_start = time.monotonic()
    res = obs.call("start_ramp")
    assert res.success, res.message
    assert obs.wait_for(lambda: obs.mode() == "commanded", 3.0)
    obs.lifted_pub.publish(Bool(data=True))
    assert _wait_ramp(obs, GravityRamp.STATE_LIFTED, 3.0), obs.ramp
    t_lifted = time.monotonic()
    # resumed from the old estimate, not from f_g_start: it ramps from f_g at rate_n_per_s from
    # start_ramp until the lift signal, so it can have risen at most rate x (the time from the
    # call to seeing LIFTED) (a fixed 0.2 N, i.e. 0.1 s at 2 N/s, failed once on a loaded
    # machine: 3.83 N from 3.61 N)
    rise_max_n = obs.ramp.rate_n_per_s * (t_lifted - t_start) + 1e-6
    assert f_g <= obs.ramp.f_g_estimate_n <= f_g + rise_max_n, (f_g, rise_max_n, obs.ramp)
    time.sleep(0.5)
    t_end = time.monotonic()
    resumed = obs.since("commands", t_start, t_end)
    assert len(resumed) >= 10
    torques = obs.real_torques(t_start, t_end)
    assert torques and min(m.f_g_n for _, m in torques) >= f_g - 1e-9  # never weaker than before
    # Eq. 8 re-latched at the held configuration: q_d = clamp(tau) / k_p + q_held (the hand
    # holds still: 2 mrad); the set-point steps by k_p (q_held - q_m before the crash), the
    # torque the creep of the grasp had taken off or added, so the grasp is re-applied at the
    # new configuration (this can shove the object: see the module docstring)
    tau0 = np.asarray(torques[0][1].effort_nm)
    np.testing.assert_allclose(resumed[0][1], tau0 / K_P + q_held, atol=2e-3)
    step_nm = K_P * np.abs(resumed[0][1] - q_d_before)
    after = obs.object_motion_mm(t_start, t_end)  # reported, not asserted (docstring)
    obs.assert_within_limits(t_test)
    print(f"\n[impedance kill] F_g {f_g:.3f} N; hold {hold_s:.3f} s after the kill "
          f"(sim: '{reason}'); object shift/drop in the hand (mm): fault-free "
          f"{ref_rate:.2f} mm/s drop, down {DOWN_S} s {down[0]:.2f}/{down[1]:.2f}, restart + "
          f"idle {t_idle_end - t_restart:.1f} s {idle[0]:.2f}/{idle[1]:.2f}, resumed "
          f"{after[0]:.2f}/{after[1]:.2f}; set-point step at resume k_p |dq_d| max "
          f"{step_nm.max():.3f} N m; measured actuator torque before the resume vs Eq. 8's "
          f"tau: max |diff| {np.abs(tau_held - tau0).max():.3f} N m")


def test_predictor_killed_mid_hold_sim_holds_and_restart_resumes(suite, lifecycle):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    _lift(obs)
    ref_rate = _creep_rate_mm_s(obs)
    _, q_d_before = obs.last("commands")
    _, tau_before = obs.real_torques(t_test)[-1]

    overruns = obs.last("status")[1]["overruns"]
    t_kill = time.monotonic()
    procs.kill("torque_predictor")
    hold_s, reason = _check_hold(obs, t_kill, overruns)
    time.sleep(DOWN_S)
    t_down = time.monotonic()
    # no torques -> impedance_setpoint publishes nothing -> the sim holds. Judged by the
    # torques' stamps, and for the set-points from when the observer had received what was
    # published before the kill (CI: a torque message of before the kill received 1.0 s after)
    assert not obs.torques_published(t_kill + IN_FLIGHT_S, t_down)
    assert not obs.since("commands", obs.drained(t_kill) + IN_FLIGHT_S, t_down)
    assert obs.wait_log("sim_bridge", "holding the last valid one", t_kill)
    assert obs.ramp.state == GravityRamp.STATE_LIFTED
    down = _held(obs, t_kill, t_down)

    t_restart = time.monotonic()
    procs.start("torque_predictor")
    assert obs.wait_for(lambda: obs.mode() == "commanded", 30.0), procs.tail()
    assert lifecycle.get_state("torque_predictor") == "active"  # autostart, as at the start
    # (the observer may discover the new publisher a little later than impedance_setpoint)
    assert obs.wait_for(lambda: len(obs.real_torques(t_restart)) >= 10
                        and len(obs.since("commands", t_restart)) >= 10, 5.0), procs.tail()
    t_end = time.monotonic()
    torques = obs.real_torques(t_restart, t_end)
    commands = obs.since("commands", t_restart, t_end)
    # same estimate, same latched q_m: the same torques and set-points as before the crash
    for _, m in torques:
        np.testing.assert_allclose(m.effort_nm, tau_before.effort_nm, atol=1e-12)
    for _, q_d in commands:
        np.testing.assert_allclose(q_d, q_d_before, atol=1e-12)
    restart = _held(obs, t_restart, t_end)
    obs.assert_within_limits(t_test)
    print(f"\n[predictor kill] hold {hold_s:.3f} s after the kill "
          f"('{reason}'); object shift/drop in the hand (mm): fault-free "
          f"{ref_rate:.2f} mm/s drop, down {DOWN_S} s {down[0]:.2f}/{down[1]:.2f}, restart "
          f"{t_end - t_restart:.1f} s {restart[0]:.2f}/{restart[1]:.2f}")


# -- f. a managed stop: impedance_setpoint deactivated mid-hold and reactivated -------------------
def test_impedance_deactivated_mid_hold_sim_holds_and_reactivation_relatches(suite, lifecycle):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    assert lifecycle.get_state("impedance_setpoint") == "active"
    assert lifecycle.get_state("torque_predictor") == "active"
    _lift(obs)
    f_g = float(obs.ramp.f_g_estimate_n)
    _, q_d_before = obs.last("commands")

    try:
        overruns = obs.last("status")[1]["overruns"]
        t_off = time.monotonic()
        assert lifecycle.transition("impedance_setpoint", "deactivate") == "inactive"
        # the same hold as after a crash: the watchdog, and ERROR while the arm still lifts
        hold_s, reason = _check_hold(obs, t_off, overruns)
        level, message = _level_at(obs, _first_hold(obs, t_off)[0])
        assert level == diag.ERROR and "uncommanded hand" in message, message
        assert obs.wait_log("impedance_setpoint", "inactive: no set-points", t_off)
        time.sleep(DOWN_S)
        t_down = time.monotonic()
        assert not obs.since("commands", t_off + IN_FLIGHT_S, t_down)
        # no gravity_ramp from the inactive node either: the predictor's estimate goes stale
        assert not obs.real_torques(t_off + MAX_RAMP_AGE_S + IN_FLIGHT_S, t_down)
        assert obs.wait_log("torque_predictor", "gravity_ramp estimate is stale", t_off)
        assert procs.alive("impedance_setpoint") and obs.mode() == "hold"
        down = _held(obs, t_off, t_down)

        # reactivated: the ramp as it was (LIFTED, same estimate), q_m latched again at the held
        # configuration, set-points again
        _, q_held, _ = obs.last("js")
        t_on = time.monotonic()
        assert lifecycle.transition("impedance_setpoint", "activate") == "active"
        assert obs.wait_for(lambda: obs.mode() == "commanded", 5.0), procs.tail()
        assert obs.wait_log("impedance_setpoint", "latched q_m", t_on, 5.0)
        assert obs.ramp.state == GravityRamp.STATE_LIFTED
        assert obs.ramp.f_g_estimate_n == pytest.approx(f_g, abs=1e-9)
        time.sleep(0.5)
        t_end = time.monotonic()
        resumed = obs.since("commands", t_on, t_end)
        torques = obs.real_torques(t_on, t_end)
        assert len(resumed) >= 10 and torques
        line = obs.logs("impedance_setpoint", "latched q_m", t_on)[-1]
        q_m = np.array(json.loads(line.split("latched q_m = ", 1)[1]))
        np.testing.assert_allclose(q_m, q_held, atol=2e-3)  # the hand holds still
        tau = np.asarray(torques[-1][1].effort_nm)  # (LIFTED: one estimate, the same torques)
        np.testing.assert_allclose(resumed[0][1], tau / K_P + q_m, atol=1e-4)  # (4 decimals)
        step_nm = K_P * np.abs(resumed[0][1] - q_d_before)
        after = obs.object_motion_mm(t_on, t_end)  # reported, not asserted (module docstring)
        obs.assert_within_limits(t_test)
        print(f"\n[impedance deactivated] F_g {f_g:.3f} N; hold {hold_s:.3f} s after the "
              f"deactivation ('{reason}'); object shift/drop in the hand (mm): inactive {DOWN_S} s "
              f"{down[0]:.2f}/{down[1]:.2f}, reactivated {after[0]:.2f}/{after[1]:.2f}; set-point "
              f"step at reactivation k_p |dq_d| max {step_nm.max():.3f} N m")
    finally:  # the next tests want the whole suite active, whatever failed here
        if procs.alive("impedance_setpoint") and \
                lifecycle.get_state("impedance_setpoint") == "inactive":
            lifecycle.transition("impedance_setpoint", "activate")


# -- c. NaN torques from a rogue publisher -------------------------------------------------------
def test_nan_torques_are_rejected_and_never_reach_the_hand(suite):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    _lift(obs)
    _, q_d_before = obs.last("commands")
    rogue = [np.full(12, np.nan), np.where(np.arange(12) == 4, np.nan, 0.5),
             np.where(np.arange(12) == 7, np.inf, 0.5), np.where(np.arange(12) == 1, -np.inf, 0.)]
    k = iter(range(10**6))
    t0 = time.monotonic()
    n = _pump(obs, 1.0, lambda: obs.publish_rogue_torques(rogue[next(k) % len(rogue)]),
              period_s=0.01)
    t1 = time.monotonic()
    commands = obs.since("commands", t0, t1 + IN_FLIGHT_S)
    assert len(commands) >= 20  # the real predictor's torques go on being applied
    for _, q_d in commands:  # ... and only they: the set-point is the one from before
        np.testing.assert_allclose(q_d, q_d_before, atol=1e-12)
    assert obs.wait_log("impedance_setpoint", "contains NaN or inf; no set-point published", t0)
    # NaN set-points published straight at the hand: the sim rejects and counts them
    rejected0 = obs.last("status")[1]["rejections"].get("command", 0)
    t2 = time.monotonic()
    m = _pump(obs, 0.5, lambda: obs.rogue_commands.publish(
        Float64MultiArray(data=[float("nan")] * 12)), period_s=0.02)
    t3 = time.monotonic()
    # (the sim's command subscription keeps 50 samples and takes every one: all are counted)
    assert obs.wait_for(lambda: obs.last("status")[1]["rejections"].get("command", 0)
                        > rejected0, 2.0)
    assert obs.wait_log("sim_bridge", "rejected set-point command", t2)
    # the real chain still commands the hand: a stall of it on a loaded machine may trip the
    # 0.2 s watchdog for a moment (then commanded again), the rejected commands never do
    assert obs.wait_for(lambda: obs.mode() == "commanded", 2.0), obs.last("status")
    holds = [st["reason"] for _, st in obs.since("status", t2) if st["mode"] == "hold"]
    assert all(r.startswith("no set-point for") for r in holds), holds
    shift, drop = _held(obs, t0, time.monotonic())
    obs.assert_within_limits(t_test, rogue_commands=(t2, t3 + IN_FLIGHT_S))
    print(f"\n[NaN torques] {n} rogue torque messages rejected, {len(commands)} set-points all "
          f"equal to the pre-fault one; {m} NaN commands sent straight at the hand (the sim "
          f"counted {obs.last('status')[1]['rejections'].get('command', 0) - rejected0} "
          f"rejections); object "
          f"shift/drop {shift:.2f}/{drop:.2f} mm")


# -- d. absurd torques from a rogue publisher ----------------------------------------------------
def test_absurd_torques_are_clamped_to_the_limits(suite):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    # the ramp to IDLE: the real predictor stops, so the rogue is the only torque source (its
    # torques already in flight may still be applied); once the hand has settled, q_m is
    # latched again at the first rogue message, from the held configuration
    assert obs.call("reset_ramp").success
    assert _wait_ramp(obs, GravityRamp.STATE_IDLE, 2.0)
    time.sleep(0.5)
    assert obs.wait_for(lambda: obs.mode() == "hold", 2.0)
    assert obs.call("latch").success
    _, q_ref, _ = obs.last("js")
    signs = np.array([1, 1, 1, -1, 1, 1, 1, 1, -1, -1, 1, 1], dtype=float)
    tau_rogue = 5.0 * signs  # up to 5 x the limits: clamped (10 x and more: rejected, below)
    t0 = time.monotonic()
    n = _pump(obs, 1.0, lambda: obs.publish_rogue_torques(tau_rogue))
    t1 = time.monotonic()
    commands = obs.since("commands", t0, t1 + IN_FLIGHT_S)
    assert len(commands) >= n // 2
    # Eq. 8 with the clamp: K_P (q_d - q_m) = clamp(tau) with q_m latched (within 10 ms of q_ref,
    # the hand holding still: 1 mrad -> 5 mN m) ... unless the node's safety limit is active:
    # the rogue torques move the fingers, and the set-point is then limited so that the torque
    # at the measured q, K_P (q_d - q), sits at a limit. Every joint of every set-point is one
    # or the other; the first set-point, before any motion, is plain Eq. 8.
    clamped = np.clip(tau_rogue, hand.TAU_MIN_NM, hand.TAU_MAX_NM)
    # the q_m the node latched at the first rogue message, from its own log line (4 decimals:
    # 0.25 mN m at k_p 5); q_ref, this observer's last joint state before, can differ by a few
    # mrad while the fingers still settle
    assert obs.wait_log("impedance_setpoint", "latched q_m", t0)
    line = obs.logs("impedance_setpoint", "latched q_m", t0)[-1]
    q_ref = np.array(json.loads(line.split("latched q_m = ", 1)[1]))
    js = obs.since("js", t0 - 1.0, t1 + IN_FLIGHT_S)
    t_js = np.array([t for t, _, _ in js])
    implied, at_q = [], []
    for t_c, q_d in commands:
        _, q_now, _ = js[max(int(np.searchsorted(t_js, t_c, side="right")) - 1, 0)]
        implied.append(K_P * (q_d - q_ref))
        at_q.append(K_P * (q_d - q_now))
    implied, at_q = np.array(implied), np.array(at_q)
    np.testing.assert_allclose(implied[0], clamped, atol=2e-3,
                               err_msg=f"latched q_m {np.round(q_ref, 4).tolist()}")
    # Set-points that are not plain Eq. 8 must come from the node's safety limit (the fingers
    # pushed by the rogue move, and k_p (q_d - q) at the measured q is kept within the limits),
    # which the node reports. Which joints it limited cannot be reconstructed exactly from here
    # (this observer's joint states are up to a sample apart from the node's, with the fingers
    # moving up to ~3 rad/s); the exact property is tested on the node itself
    # (test_ros_impedance_node.py) and on the sim's measured actuator torques below.
    eq8 = np.isclose(implied, clamped, atol=5e-3)
    if not np.all(eq8):
        assert obs.wait_log("impedance_setpoint", "set-point limited", t0), \
            (implied[~eq8], at_q[~eq8])
    assert obs.wait_log("impedance_setpoint", "clamped", t0)
    tau_meas = np.array([tau for _, _, tau in obs.since("js", t0, t1)])
    obs.assert_within_limits(t_test)
    assert obs.call("reset_ramp").success
    print(f"\n[absurd torques] {n} rogue messages of |tau| = 5 N m -> {len(commands)} "
          f"set-points (max |k_p (q_d - q)| at the measured q {np.abs(at_q).max():.3f} N m); "
          f"measured actuator torque max |tau| {np.abs(tau_meas).max():.3f} N m, per joint max "
          f"{np.round(np.abs(tau_meas).max(axis=0), 2).tolist()}")


def test_torques_beyond_the_reject_bound_never_reach_the_hand(suite):
    """|tau| = 1e30 N m (issue 12: clamped and applied, the object dropped 89 mm) is rejected,
    not clamped: the set-points stay those of the real predictor's torques."""
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    _lift(obs)
    _, q_d_before = obs.last("commands")
    t0 = time.monotonic()
    n = _pump(obs, 1.0, lambda: obs.publish_rogue_torques(np.full(12, 1e30)), period_s=0.01)
    t1 = time.monotonic()
    commands = obs.since("commands", t0, t1 + IN_FLIGHT_S)
    assert len(commands) >= 20  # the real predictor's torques go on being applied
    for _, q_d in commands:
        np.testing.assert_allclose(q_d, q_d_before, atol=1e-12)
    assert obs.wait_log("impedance_setpoint", "rejected, not clamped", t0)
    shift, drop = _held(obs, t0, time.monotonic())
    obs.assert_within_limits(t_test)
    print(f"\n[1e30 torques] {n} rogue messages rejected; {len(commands)} set-points all equal "
          f"to the pre-fault one; object shift/drop {shift:.2f}/{drop:.2f} mm")


def test_sim_bridge_restart_drops_latch_and_ramp(suite):
    """kill -9 of sim_bridge mid-hold, restarted (on its configured scenario): the new hand
    epoch makes impedance_setpoint drop its latched q_m and reset the ramp to IDLE, saying so;
    the old set-points are not applied to the new hand state (issue 12)."""
    procs, obs = suite
    _revive(procs, obs)
    _lift(obs)
    epoch_before = obs.last("status")[1]["epoch"]
    procs.kill("sim_bridge")
    time.sleep(0.5)
    t_restart = time.monotonic()
    procs.start("sim_bridge")
    assert obs.wait_log("sim_bridge", "sim_bridge up", t_restart, 60.0), procs.tail()
    assert obs.wait_log("impedance_setpoint", "hand restarted", t_restart, 10.0), procs.tail()
    assert _wait_ramp(obs, GravityRamp.STATE_IDLE, 5.0), obs.ramp
    assert "hand restarted" in obs.ramp.reason and epoch_before in obs.ramp.reason
    assert obs.wait_for(lambda: obs.last("status")[1]["epoch"] != epoch_before, 5.0)
    # the predictor stops with the ramp IDLE: after the torques in flight, no set-points
    t_idle = time.monotonic()
    time.sleep(MAX_RAMP_AGE_S + 1.0)
    assert not obs.since("commands", t_idle + MAX_RAMP_AGE_S + IN_FLIGHT_S), \
        "set-points driven into the restarted hand"
    assert obs.wait_for(lambda: obs.mode() == "hold", 2.0)
    assert obs.call("start_ramp").success  # the operator starts again, from the new state
    assert _wait_ramp(obs, GravityRamp.STATE_RAMPING, 2.0)
    assert obs.wait_log("impedance_setpoint", "latched q_m", t_idle, 5.0)
    assert obs.call("reset_ramp").success


# -- b. stale joint states (the sim stopped) ----------------------------------------------------
def test_stale_joint_states_give_no_set_points(suite):
    procs, obs = suite
    _revive(procs, obs)
    t_test = time.monotonic()
    _, q_sim, _ = obs.last("js")
    t_kill = time.monotonic()
    procs.kill("sim_bridge")  # the sim stops: its last joint state ages
    assert obs.call("reset_ramp").success  # the predictor stays silent; q_m latched anew
    time.sleep(0.3)
    assert obs.wait_log("torque_predictor", "no fresh joint state", t_kill)
    q_bogus = q_sim + 0.3
    tau = np.tile([0.1, 0.4, 0.2], 4)
    # injected joint states 1 s old, then 1 s in the future (a clock mismatch), with fresh
    # torques; the warnings are throttled to 1 s per call site: the first phase (0.5 s) logs
    # once, the second reaches past 1 s and logs its own reason
    t0 = time.monotonic()
    n = _pump(obs, 0.5, lambda: (obs.publish_joint_state(q_bogus, stamp_offset_s=-1.0),
                                 obs.publish_rogue_torques(tau)))
    n += _pump(obs, 1.2, lambda: (obs.publish_joint_state(q_bogus, stamp_offset_s=1.0),
                                  obs.publish_rogue_torques(tau)))
    t1 = time.monotonic()
    # (set-points and torques from the sim's last joint state are valid until it is
    # MAX_JS_AGE_S old: a fixed IN_FLIGHT_S after the kill saw one of them, once in CI-like load)
    assert not obs.since("commands", t_kill + MAX_JS_AGE_S + IN_FLIGHT_S, t1 + IN_FLIGHT_S)
    # (5 s: /rosout lines of a busy node arrive late on a loaded machine)
    assert obs.wait_log("impedance_setpoint", "ignoring joint state: joint_states: stale", t0, 5.0)
    assert obs.wait_log("impedance_setpoint", "in the future", t0, 5.0)
    assert obs.wait_log("impedance_setpoint", "latest joint state is", t0, 5.0)  # why no set-point
    assert not obs.real_torques(t_kill + MAX_JS_AGE_S + IN_FLIGHT_S, t1)

    # fresh joint states: set-points again, from the fresh q only (Eq. 8, q_m latched at it)
    q_fresh = q_sim + 0.05
    t2 = time.monotonic()
    _pump(obs, 0.5, lambda: (obs.publish_joint_state(q_fresh), obs.publish_rogue_torques(tau)))
    commands = obs.since("commands", t2, time.monotonic() + IN_FLIGHT_S)
    assert len(commands) >= 5
    for _, q_d in commands:
        np.testing.assert_allclose(q_d, q_fresh + tau / K_P, atol=1e-12)
    obs.assert_within_limits(t_test, require_js=False)
    print(f"\n[stale joint states] {n} stale/future joint states + fresh torques: no set-point; "
          f"then {len(commands)} set-points from fresh joint states only")
