"""Latency through the running node suite: torque_predictor -> impedance_setpoint, and the
predict_torques service round trip (p50/p99), each against a bare rclpy baseline of the same run.

The suite runs as deployed: the SUITE executables (sim_bridge, impedance_setpoint,
torque_predictor, voxelizer) as separate processes with their installed configuration. The
sim loads the built-in box grasp with a 5 kg box, which the ramp (at most 20 N) never lifts,
so the gravity estimate keeps rising and every ``torques`` message differs from the one before.

(i) Chain. A ``torques`` message carries ``header.stamp``, set by the predictor when it computed
it; impedance_setpoint turns it into one set-point q_d = clamp(tau) / k_p + q_m (Eq. 8, q_m
latched at the ramp start). This client receives both topics and attributes each set-point to
its torque message by content: the latched q_m = q_d - clamp(tau) / k_p is the same for every
pair of a ramp, so a set-point belongs to the (unique) torque message with
|q_d - clamp(tau) / k_p - q_m| < 1e-9 (consecutive messages differ by about 1e-3 rad).
Latency = arrival of the set-point at this client - the torque message's stamp: two DDS hops
(predictor -> impedance_setpoint -> client) and the node's work. Also reported: the predictor's
own ``compute_time_s``.
Baseline: this client stamps a JointTorques message and publishes it to a bare rclpy relay
process that republishes it as Float64MultiArray (same types and QoS): arrival - stamp, also
two hops, measured as a ping-pong (about 50 Hz) interleaved with the chain measurement, so
that both see the same load (the machine may be shared).

(ii) Service. ``predict_torques`` round trip from this client (call -> response) for a valid
grasp state, one call at a time; baseline: a bare rclpy server of the same PredictTorques type
in the relay process that answers at once with a response of the same size; the two are called
in turn.

Clocks: stamps and arrivals are the system clock (ROS time without sim time) of one machine.

    scripts/tmd python bench/bench_suite_latency.py [--repeats 3] [--ramp-s 5.5] [--n 200]
        [--predictor network]
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np
import rclpy
import yaml
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from tmd_torque.hand import description as hand
from tmd_torque.ros.bringup import config_path, executable_path, wait_for_nodes
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque.ros.suite import SHARED_CONFIG, SUITE
from tmd_torque_msgs.msg import GraspState, JointTorques
from tmd_torque_msgs.srv import LoadScenario, PredictTorques

BASELINE = textwrap.dedent("""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    from tmd_torque_msgs.msg import JointTorques
    from tmd_torque_msgs.srv import PredictTorques
    rclpy.init()
    node = rclpy.create_node("bench_suite_baseline")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64MultiArray, "bench_relay/commands", qos)
    def on(msg):
        out = Float64MultiArray()
        out.data = list(msg.effort_nm)
        pub.publish(out)
    def serve(request, response):
        response.torques.header.stamp = node.get_clock().now().to_msg()
        response.torques.joint_names = list(request.grasp_state.joint_names)
        response.torques.effort_nm = [0.0] * len(request.grasp_state.joint_names)
        response.success, response.message = True, "ok"
        return response
    node.create_subscription(JointTorques, "bench_relay/torques", on, qos)
    node.create_service(PredictTorques, "bench_baseline/predict_torques", serve)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
""")

NAMES = list(hand.ACTUATED_JOINT_NAMES)
#: client-side subscriptions keep a backlog, so that no message is lost in this process
CLIENT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
MATCH_TOL_RAD = 1e-9


def _stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


#: the client node's own executor (rclpy.spin_once(node) would add the node to the global
#: executor and remove it again on every call, which costs about 3 ms a service round trip)
EXECUTOR: SingleThreadedExecutor | None = None


def _spin_for(duration_s: float) -> None:
    t_end = time.monotonic() + duration_s
    while time.monotonic() < t_end:
        EXECUTOR.spin_once(timeout_sec=0.001)


def _wait(future, timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while not future.done() and time.monotonic() < t_end:
        EXECUTOR.spin_once(timeout_sec=0.001)


def _call(client, request, timeout_s: float = 30.0):
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise RuntimeError(f"service {client.srv_name} not available")
    future = client.call_async(request)
    _wait(future, timeout_s)
    if future.result() is None:
        raise RuntimeError(f"service {client.srv_name} did not answer")
    return future.result()


def attribute(torques, commands, k_p) -> tuple[np.ndarray, int, int]:
    """Latencies (s) of the set-points attributed to their torque message (module docstring),
    and the numbers of set-points left unattributed and ambiguous.

    ``torques``: [(stamp_ns, tau (12,) clamped)], ``commands``: [(arrival_ns, q_d (12,))]."""
    if not torques or not commands:
        return np.zeros(0), len(commands), 0
    stamps = np.array([s for s, _ in torques])
    tau_over_kp = np.array([t for _, t in torques]) / k_p
    # q_m estimate: the median of q_d - tau / k_p over (set-point, latest earlier torques)
    guesses = []
    for t_arr, q_d in commands:
        k = int(np.searchsorted(stamps, t_arr)) - 1
        if k >= 0:
            guesses.append(q_d - tau_over_kp[k])
    q_m = np.median(np.array(guesses), axis=0)
    lat, unmatched, ambiguous = [], 0, 0
    for t_arr, q_d in commands:
        earlier = np.flatnonzero(stamps < t_arr)
        res = np.max(np.abs(q_d - tau_over_kp[earlier] - q_m), axis=1) if len(earlier) else []
        hits = earlier[np.asarray(res) < MATCH_TOL_RAD] if len(earlier) else []
        if len(hits) == 0:
            unmatched += 1
        elif len(hits) > 1:
            ambiguous += 1  # identical torques (two predictor ticks on one ramp estimate)
        else:
            lat.append((t_arr - stamps[hits[0]]) * 1e-9)
    return np.asarray(lat), unmatched, ambiguous


class Relay:
    """Ping-pong against the bare relay process (module docstring, baseline of (i))."""

    def __init__(self, node) -> None:
        self.node, self.got, self.lat = node, [], []
        self.sub = node.create_subscription(Float64MultiArray, "bench_relay/commands",
                                            lambda m: self.got.append(time.time_ns()),
                                            CLIENT_QOS)
        self.pub = node.create_publisher(JointTorques, "bench_relay/torques", COMMANDS_QOS)
        self.rng = np.random.default_rng(0)
        deadline = time.monotonic() + 20.0
        while (self.pub.get_subscription_count() == 0
               or node.count_publishers("bench_relay/commands") == 0) \
                and time.monotonic() < deadline:
            EXECUTOR.spin_once(timeout_sec=0.05)

    def ping(self) -> None:
        msg = JointTorques()
        msg.joint_names = NAMES
        msg.effort_nm = self.rng.uniform(-0.5, 0.5, 12).tolist()
        msg.f_g_n = 2.0
        msg.predictor = "bench"
        k = len(self.got)
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(msg)
        t_end = time.monotonic() + 1.0
        while len(self.got) == k and time.monotonic() < t_end:
            EXECUTOR.spin_once(timeout_sec=0.001)
        if len(self.got) > k:
            self.lat.append((self.got[-1] - _stamp_ns(msg.header.stamp)) * 1e-9)


def measure_chain(node, ramp_s: float, k_p: np.ndarray, clients, relay: Relay) -> dict:
    """(i) over one ramp, with the relay ping-pong interleaved (about 50 Hz, like the
    predictor), so that chain and baseline see the same load."""
    torques, commands = [], []

    def on_torques(msg):
        idx = [list(msg.joint_names).index(n) for n in NAMES]
        torques.append((_stamp_ns(msg.header.stamp), np.asarray(msg.effort_nm)[idx],
                        bool(msg.clamped), float(msg.compute_time_s)))

    def on_command(msg):
        commands.append((time.time_ns(), np.asarray(msg.data, dtype=float)))

    subs = [node.create_subscription(JointTorques, "torques", on_torques, CLIENT_QOS),
            node.create_subscription(Float64MultiArray, "hand_position_controller/commands",
                                     on_command, CLIENT_QOS)]
    try:
        for srv in ("reset_ramp", "start_ramp"):
            if not _call(clients[srv], Trigger.Request()).success:
                raise RuntimeError(f"{srv} failed")
        _spin_for(0.3)  # skip the start (the latch, subscriptions settling)
        torques.clear()
        commands.clear()
        relay.lat.clear()
        t_end = time.monotonic() + ramp_s
        while time.monotonic() < t_end:
            relay.ping()
            _spin_for(0.015)
    finally:
        for sub in subs:
            node.destroy_subscription(sub)
    # only the unclamped part of the ramp (distinct torques): the set-points that arrived
    # before the first clamped torque message was stamped
    first_clamped = min((s for s, _, clamped, _ in torques if clamped), default=None)
    unclamped = [(s, t) for s, t, clamped, _ in torques if not clamped]
    lat, unmatched, ambiguous = attribute(
        unclamped, [(t, q) for t, q in commands if first_clamped is None or t < first_clamped],
        k_p)
    return {"lat": lat, "unmatched": unmatched, "ambiguous": ambiguous,
            "compute": np.array([c for *_, c in torques]), "n_torques": len(torques),
            "relay": np.asarray(relay.lat)}


def measure_services(node, clients, n: int) -> list[np.ndarray]:
    """(ii): round trips (s) of each client in ``clients``, called in turn (same load)."""
    state = GraspState()
    state.joint_names = NAMES
    state.position_rad = [0.2] * 12
    state.f_g_n = 3.0
    state.hand_pose.orientation.w = 1.0
    request = PredictTorques.Request(grasp_state=state)
    for client in clients:
        if not client.wait_for_service(timeout_sec=20.0):
            raise RuntimeError(f"service {client.srv_name} not available")
    rtt = [[] for _ in clients]
    for i in range(n + 10):  # the first 10 are warm-up
        for client, out in zip(clients, rtt, strict=True):
            t0 = time.perf_counter()
            future = client.call_async(request)
            _wait(future, 5.0)
            t1 = time.perf_counter()
            if future.result() is None or not future.result().success:
                raise RuntimeError(f"{client.srv_name}: no successful answer")
            if i >= 10:
                out.append(t1 - t0)
            time.sleep(0.002)
    return [np.asarray(r) for r in rtt]


def _ms(x: np.ndarray) -> tuple[float, float]:
    return tuple(float(v) for v in np.percentile(x, [50, 99]) * 1e3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--ramp-s", type=float, default=5.5,
                        help="chain measurement per repeat (s); the scaled baseline's torques "
                             "stay below the limits up to F_g = 12.5 N, 6 s of the ramp")
    parser.add_argument("--n", type=int, default=200, help="service calls per client")
    parser.add_argument("--predictor", default="",
                        help="torque_predictor's predictor (default: its config), e.g. network")
    args = parser.parse_args()
    # node-qualified: a plain -p joins the /** entry of config/shared.yaml, which the node's
    # own file then overrides
    extra = ({"torque_predictor": ["-p", f"torque_predictor:predictor:={args.predictor}"]}
             if args.predictor else {})

    with open(config_path(SHARED_CONFIG)) as f:
        k_p = np.broadcast_to(np.asarray(yaml.safe_load(f)["/**"]["ros__parameters"]
                                         ["k_p_nm_per_rad"], dtype=float), (12,))
    log = tempfile.NamedTemporaryFile("w", prefix="bench_suite_", suffix=".log", delete=False)
    procs = [subprocess.Popen([executable_path(exe), "--ros-args", "--params-file",
                               config_path(SHARED_CONFIG), "--params-file", config_path(cfg),
                               *extra.get(exe, [])],
                              stdout=log, stderr=subprocess.STDOUT)
             for exe, cfg in SUITE]
    procs.append(subprocess.Popen([sys.executable, "-c", BASELINE], stdout=log,
                                  stderr=subprocess.STDOUT))
    print(f"suite: {', '.join(exe for exe, _ in SUITE)} + baseline process; log {log.name}",
          flush=True)
    try:
        missing = wait_for_nodes([exe for exe, _ in SUITE] + ["bench_suite_baseline"], 90.0)
        if missing:
            print(f"nodes did not come up: {missing}")
            return 1
        rclpy.init()
        node = rclpy.create_node("bench_suite_client")
        global EXECUTOR
        EXECUTOR = SingleThreadedExecutor()
        EXECUTOR.add_node(node)
        clients = {s: node.create_client(Trigger, f"impedance_setpoint/{s}")
                   for s in ("reset_ramp", "start_ramp")}
        res = _call(node.create_client(LoadScenario, "sim_bridge/load_scenario"),
                    LoadScenario.Request(grasp_file="", grasp_index=0, object_mass_kg=5.0,
                                         seed=0), 60.0)
        if not res.success:
            print(f"load_scenario failed: {res.message}")
            return 1
        services = [node.create_client(PredictTorques, "predict_torques"),
                    node.create_client(PredictTorques, "bench_baseline/predict_torques")]
        relay_client = Relay(node)
        rows = []
        for r in range(args.repeats):
            chain = measure_chain(node, args.ramp_s, k_p, clients, relay_client)
            relay = chain["relay"]
            s_node, s_base = measure_services(node, services, args.n)
            if len(relay) < 50 or len(s_node) < 10 or len(s_base) < 10:
                print(f"repeat {r}: too few samples (relay {len(relay)}, service "
                      f"{len(s_node)} / {len(s_base)})")
                return 1
            if len(chain["lat"]) < 50:
                # the chain is attributed by distinct unclamped torques: a predictor whose
                # torques on this 5 kg box clamp from the start (the network) gives none; the
                # service and the compute times are still measured
                print(f"repeat {r}: chain not measured: {len(chain['lat'])} attributable "
                      f"set-points ({chain['n_torques']} torques, clamped from the start or "
                      f"unattributed {chain['unmatched']})", flush=True)
                c50 = c99 = float("nan")
            else:
                c50, c99 = _ms(chain["lat"])
            b50, b99 = _ms(relay)
            p50, p99 = _ms(chain["compute"]) if len(chain["compute"]) else (np.nan, np.nan)
            n50, n99 = _ms(s_node)
            q50, q99 = _ms(s_base)
            rows.append((c50, c99, b50, b99, p50, p99, n50, n99, q50, q99))
            print(f"repeat {r}: chain torques->set-point p50 {c50:.3f} ms p99 {c99:.3f} ms "
                  f"(n={len(chain['lat'])}, unattributed {chain['unmatched']}, ambiguous "
                  f"{chain['ambiguous']}) | relay p50 {b50:.3f} p99 {b99:.3f} ms | ratio p50 "
                  f"{c50 / b50:.2f}x p99 {c99 / b99:.2f}x | predictor compute p50 "
                  f"{p50 * 1e3:.1f} us p99 {p99 * 1e3:.1f} us | service p50 {n50:.3f} ms "
                  f"p99 {n99:.3f} ms vs bare p50 {q50:.3f} p99 {q99:.3f} ms, ratio p50 "
                  f"{n50 / q50:.2f}x p99 {n99 / q99:.2f}x", flush=True)
        m = np.nanmedian(np.array(rows), axis=0) if np.isfinite(np.array(rows)[:, 0]).any() \
            else np.concatenate([[np.nan, np.nan], np.median(np.array(rows)[:, 2:], axis=0)])
        print(f"median of {args.repeats} repeats: chain p50 {m[0]:.3f} ms p99 {m[1]:.3f} ms vs "
              f"relay p50 {m[2]:.3f} ms p99 {m[3]:.3f} ms (ratio p50 {m[0] / m[2]:.2f}x, p99 "
              f"{m[1] / m[3]:.2f}x); predictor compute_time_s p50 {m[4] * 1e3:.1f} us p99 "
              f"{m[5] * 1e3:.1f} us; predict_torques service p50 {m[6]:.3f} ms p99 "
              f"{m[7]:.3f} ms vs bare service p50 {m[8]:.3f} ms p99 {m[9]:.3f} ms (ratio p50 "
              f"{m[6] / m[8]:.2f}x, p99 {m[7] / m[9]:.2f}x)")
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        for proc in procs:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        log.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
