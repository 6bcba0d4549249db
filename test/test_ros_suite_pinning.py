"""The suite as deployed (separate processes over real DDS, pinning on) holding the mustard
bottle against a rogue *process* and a storm of requests:

- plausible joint_states (all 12 joints at 0.0 rad, 100 Hz) from another process, publishing
  from when both nodes' subscriptions match it until both said so and 1.5 s more: the nodes
  that take joint_states (impedance_setpoint, torque_predictor) go to their safe state with an
  ERROR status naming the topic, no set-point follows the fake q_m, sim_bridge holds the last valid
  set-point, the object does not drop; once the rogue is gone the suite follows its pinned
  publishers again (commanded);
- a forged restart (hand_epoch ``rogue.0`` from another process): the ramp stays LIFTED, no
  "hand restarted";
- 500 concurrent predict_torques: 500 answers (success or "busy"), the object stays held;
- 50 concurrent load_scenario: 50 answers (one loads, the others "busy" at once).

The latencies under the storms are printed (bench/bench_service_storm.py measures them on a
node of its own). Bounded: about 60 s on a 2-core machine.
"""

from __future__ import annotations

import os
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")
import rclpy  # noqa: E402
from ament_index_python.packages import get_package_share_directory  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rogue_process import RogueProcess  # noqa: E402
from suite_helpers import SuiteObserver, SuiteProcesses  # noqa: E402

from tmd_torque.hand import description as hand  # noqa: E402
from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.qos import deep_service_qos  # noqa: E402
from tmd_torque_msgs.msg import GraspState, GravityRamp  # noqa: E402
from tmd_torque_msgs.srv import LoadScenario, PredictTorques  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]

NAMES = list(hand.ACTUATED_JOINT_NAMES)
MAX_DROP_MM = 6.0   # held: the object drops (world -z, relative to the hand) less than this
#: how long each pinned node may take to say it is in its safe state once the rogue publishes
SEEN_TIMEOUT_S = 30.0
#: how long the rogue goes on publishing after both nodes said so (the old fixed run was 1.5 s)
ROGUE_AFTER_S = 1.5


def _grasp_file() -> str:
    return os.path.join(get_package_share_directory("tmd_torque"), "grasps",
                        "ycb_006_mustard_bottle.json")


@pytest.fixture(scope="module")
def suite():
    rclpy.init()
    procs = obs = None
    try:
        procs = SuiteProcesses(pinned=True)
        obs = SuiteObserver(rogues=False)
        up = obs.wait_for(lambda: obs.mode() is not None
                          and obs.clients["start_ramp"].service_is_ready()
                          and obs.clients["predict_torques"].service_is_ready()
                          and obs.clients["load_scenario"].service_is_ready(), 90.0)
        assert up, "suite did not come up:\n" + procs.tail()
        _lift(obs)
        yield procs, obs
    finally:
        if obs is not None:
            obs.close()
        if procs is not None:
            procs.stop()
        rclpy.try_shutdown()


def _wait_ramp(obs, state: int, timeout_s: float) -> bool:
    return obs.wait_for(lambda: obs.ramp is not None and obs.ramp.state == state, timeout_s)


def _lift(obs) -> None:
    res = obs.call("load_scenario", LoadScenario.Request(
        grasp_file=_grasp_file(), grasp_index=0, seed=0), timeout_s=60.0)
    assert res.success, res.message
    assert obs.call("reset_ramp").success
    assert obs.call("start_ramp").success
    assert _wait_ramp(obs, GravityRamp.STATE_LIFTED, 30.0), f"no lift: {obs.ramp}"
    assert obs.wait_for(lambda: obs.mode() == "commanded", 5.0)
    time.sleep(0.3)


def _rogue_until_seen(obs, topic: str, rate_hz: float, value: str,
                      nodes: tuple[str, ...]) -> str:
    """Run a rogue process on ``topic`` until each node of ``nodes`` said it entered its safe
    state for that topic (``_safe_state_seen``), and ROGUE_AFTER_S longer, publishing all the
    while; then stop it (its clean end: its endpoints leave the graph at once) and return its
    output. The rogue starts publishing once those nodes' subscriptions are matched, and
    publishes until the test has seen their reaction (not a fixed time that discovery on a busy
    machine can outlast)."""
    t0 = time.monotonic()
    with RogueProcess(topic, rate_hz, value, wait_for=nodes) as rogue:
        assert rogue.up(60.0), rogue.out
        for name in nodes:
            assert _safe_state_seen(obs, name, f"/{topic}", t0, SEEN_TIMEOUT_S), (
                name, rogue.out, obs.since("pin_status", t0)[-6:])
        time.sleep(ROGUE_AFTER_S)  # the rogue keeps publishing into the safe state
        assert rogue.running(), rogue.out
    assert rogue.returncode == 0, rogue.out
    return rogue.out


def _all_pins_ok(obs, t0: float) -> bool:
    last = {}
    for _t, n, lv, _m in obs.since("pin_status", t0):
        last[n] = lv
    return bool(last) and all(lv == diag.OK for lv in last.values())


def test_a_rogue_joint_state_process_does_not_drop_the_held_object(suite):
    procs, obs = suite
    t0 = time.monotonic()
    n_cmd_before = len(obs.since("commands", 0.0))
    out = _rogue_until_seen(obs, "joint_states", 100.0, "0.0",
                            ("impedance_setpoint", "torque_predictor"))
    t_rogue_end = time.monotonic()
    # the fake q_m = 0 never became a set-point: every set-point since is near the held one
    cmds = obs.since("commands", t0)
    if cmds:
        held = obs.since("commands", 0.0)[max(0, n_cmd_before - 1)][1]
        worst = max(float(np.max(np.abs(q - held))) for _, q in cmds)
        assert worst < 0.05, worst
    # after the rogue: followed again (set-points, commanded), all pins OK
    assert obs.wait_for(lambda: obs.mode() == "commanded"
                        and obs.since("commands", t_rogue_end), 15.0), obs.last("status")
    assert obs.wait_for(lambda: _all_pins_ok(obs, t_rogue_end), 10.0), \
        obs.since("pin_status", t_rogue_end)[-6:]
    time.sleep(0.5)
    shift_mm, drop_mm = obs.object_motion_mm(t0, time.monotonic())
    print(f"\n[rogue joint_states] {out.strip().splitlines()[-1]}; object shift {shift_mm:.2f} "
          f"mm, drop {drop_mm:.2f} mm")
    assert drop_mm < MAX_DROP_MM
    assert obs.ramp.state == GravityRamp.STATE_LIFTED
    obs.assert_within_limits(t0)
    assert all(procs.alive(exe) for exe in procs.configs)


def _safe_state_seen(obs, name: str, topic: str, t0: float, timeout_s: float = 10.0) -> bool:
    """The node said it entered its safe state for ``topic`` since t0: its pin status at ERROR
    naming the topic, or its /rosout error line (the observer's /diagnostics reader keeps one
    sample for all writers: a short ERROR can be overwritten by another node's status before
    it is taken)."""
    status = f"{name}: input publishers"
    return obs.wait_for(lambda: any(
        n == status and lv == diag.ERROR and f"{topic}: " in m
        for _t, n, lv, m in obs.since("pin_status", t0))
        or bool(obs.logs(name, f"{topic}: second publisher", t0)), timeout_s)


def test_a_forged_restart_from_another_process_resets_nothing(suite):
    procs, obs = suite
    t0 = time.monotonic()
    out = _rogue_until_seen(obs, "hand_epoch", 20.0, "rogue.0", ("impedance_setpoint",))
    time.sleep(0.5)
    assert not obs.logs("impedance_setpoint", "hand restarted", t0)
    assert obs.ramp.state == GravityRamp.STATE_LIFTED
    assert obs.wait_for(lambda: obs.mode() == "commanded", 15.0)
    shift_mm, drop_mm = obs.object_motion_mm(t0, time.monotonic())
    print(f"\n[forged hand_epoch] {out.strip().splitlines()[-1]}; ramp LIFTED throughout; "
          f"drop {drop_mm:.2f} mm")
    assert drop_mm < MAX_DROP_MM
    obs.assert_within_limits(t0)


def _storm(srv_type, name: str, requests, timeout_s: float):
    """Send every request at once from one client (deep QoS); returns [(latency s, response)]
    in sending order, None for an unanswered one."""
    node = rclpy.create_node("storm_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        client = node.create_client(srv_type, name, qos_profile=deep_service_qos())
        assert client.wait_for_service(timeout_sec=30.0)
        t_sent, futures = [], []
        for req in requests:
            t_sent.append(time.monotonic())
            futures.append(client.call_async(req))
        t_done = [None] * len(futures)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and any(t is None for t in t_done):
            executor.spin_once(timeout_sec=0.01)
            now = time.monotonic()
            for i, f in enumerate(futures):
                if t_done[i] is None and f.done():
                    t_done[i] = now
        return [(None, None) if t is None else (t - t0, f.result())
                for t, t0, f in zip(t_done, t_sent, futures, strict=True)]
    finally:
        executor.shutdown()
        node.destroy_node()


def _grasp_state() -> GraspState:
    msg = GraspState()
    msg.joint_names = NAMES
    msg.position_rad = [0.2] * 12
    msg.f_g_n = 3.0
    msg.hand_pose.orientation.w = 1.0
    msg.hand_pose.position.z = 0.1
    return msg


def _pct(values, q):
    return float(np.percentile(values, q)) * 1e3 if values else float("nan")


def test_500_concurrent_predict_torques_are_all_answered_while_the_object_stays_held(suite):
    procs, obs = suite
    t0 = time.monotonic()
    rows = _storm(PredictTorques, "predict_torques",
                  [PredictTorques.Request(grasp_state=_grasp_state()) for _ in range(500)], 120.0)
    answered = [(lat, r) for lat, r in rows if r is not None]
    ok = [lat for lat, r in answered if r.success]
    busy = [lat for lat, r in answered if not r.success and r.message.startswith("busy")]
    print(f"\n[500 predict_torques] {len(answered)} answered: {len(ok)} ok (latency p50 "
          f"{_pct(ok, 50):.0f} ms, max {_pct(ok, 100):.0f} ms), {len(busy)} busy (p50 "
          f"{_pct(busy, 50):.0f} ms, max {_pct(busy, 100):.0f} ms)")
    assert len(answered) == 500
    assert len(ok) + len(busy) == 500, [r.message for _, r in answered if not r.success][:3]
    assert ok, "not one request computed"
    for _, r in answered:
        if r.success:
            tau = np.asarray(r.torques.effort_nm)
            assert np.all(tau >= hand.TAU_MIN_NM - 1e-9) and np.all(tau <= hand.TAU_MAX_NM + 1e-9)
    # the suite commands the hand again (on a loaded 2-core machine the storm can delay the
    # torques past the sim's 0.2 s watchdog: the hand then holds its last set-point meanwhile)
    assert obs.wait_for(lambda: obs.mode() == "commanded", 10.0), obs.last("status")
    time.sleep(0.5)
    holds = [s for _t, s in obs.since("status", t0) if s["mode"] == "hold"]
    _, drop_mm = obs.object_motion_mm(t0, time.monotonic())
    print(f"[500 predict_torques] object drop {drop_mm:.2f} mm; sim_bridge hold reports during "
          f"the storm: {len(holds)}")
    assert drop_mm < MAX_DROP_MM
    assert obs.ramp.state == GravityRamp.STATE_LIFTED
    obs.assert_within_limits(t0)


def test_50_concurrent_load_scenario_are_all_answered(suite):
    procs, obs = suite
    rows = _storm(LoadScenario, "sim_bridge/load_scenario",
                  [LoadScenario.Request(grasp_file=_grasp_file(), grasp_index=0, seed=i)
                   for i in range(50)], 180.0)
    answered = [(lat, r) for lat, r in rows if r is not None]
    loaded = [lat for lat, r in answered if r.success]
    busy = [lat for lat, r in answered if not r.success and "busy" in r.message]
    print(f"\n[50 load_scenario] {len(answered)} answered: {len(loaded)} loaded (latency "
          f"{_pct(loaded, 100):.0f} ms), {len(busy)} busy (p50 {_pct(busy, 50):.0f} ms, max "
          f"{_pct(busy, 100):.0f} ms)")
    assert len(answered) == 50
    assert len(loaded) >= 1 and len(loaded) + len(busy) == 50
    assert max(busy) < max(loaded)  # the busy ones did not wait for the load
    assert all(procs.alive(exe) for exe in procs.configs)
