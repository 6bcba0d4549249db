"""The valid chain under a flood of invalid messages: torques in -> set-point out of the
impedance_setpoint node (p50/p95/max, losses) while another process floods its input topics.

The node runs as its own process (as deployed). This script plays the predictor and the hand:
per cycle (``--period-ms``, 20 ms = the predictor's 50 Hz) a fresh valid joint state, then a
valid JointTorques message; the latency is from publishing the torques to receiving the
set-point they cause (a cycle without a set-point within 0.25 s counts as lost). Flood processes
(``--flooders``, sharing the rate) publish invalid messages at ``--rate-hz`` per topic in all on
``torques`` (NaN efforts), ``joint_states`` (q = 1e11 rad, far outside the range) and
``lift_pose`` (NaN z), each from its own timer. Baseline: the same measurement in the same run
without the flood (and again after it).

    scripts/tmd python bench/bench_flood.py [--n 300] [--rate-hz 1000] [--flooders 2] [--repeats 2]

Prints per phase p50/p95/max (ms) of the delivered set-points, lost cycles, p95 with each lost
cycle counted as 250 ms, the flood rate reached, and the ratio of the last p95 flood / baseline.
``--node-source DIR`` runs the node from another source tree (before/after comparisons).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import textwrap
import time

import numpy as np
import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tmd_torque.hand import description as hand
from tmd_torque.ros.bringup import executable_path
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque_msgs.msg import JointTorques

NAMES = list(hand.ACTUATED_JOINT_NAMES)
#: a set-point later than this (s) counts as lost (older than the node's own torque age limit)
LOST_AFTER_S = 0.25
Q_MID = (0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD)).tolist()

FLOOD = textwrap.dedent("""
    import sys, time
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from tmd_torque.hand import description as hand
    from tmd_torque_msgs.msg import JointTorques
    rate = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node("bench_flood")
    reliable = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    tau_pub = node.create_publisher(JointTorques, "torques", reliable)
    js_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    pose_pub = node.create_publisher(PoseStamped, "lift_pose", qos_profile_sensor_data)
    names = list(hand.ACTUATED_JOINT_NAMES)
    tau = JointTorques(joint_names=names, effort_nm=[float("nan")] * 12, f_g_n=1.0)
    js = JointState(name=names, position=[1e11] * 12)
    pose = PoseStamped()
    pose.pose.position.z = float("nan")
    sent = [0]
    def flood():
        stamp = node.get_clock().now().to_msg()
        tau.header.stamp = js.header.stamp = pose.header.stamp = stamp
        tau_pub.publish(tau)
        js_pub.publish(js)
        pose_pub.publish(pose)
        sent[0] += 1
    node.create_timer(1.0 / rate, flood)
    t0 = time.monotonic()
    def report():
        print(f"flood {sent[0] / (time.monotonic() - t0):.0f} Hz per topic", flush=True)
    node.create_timer(2.0, report)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
""")


def measure(node, tau_pub, js_pub, got, n: int, period_s: float):
    """Latencies (s) of the cycles that got a set-point, and the number of lost cycles."""
    lat, lost = [], 0
    rng = np.random.default_rng(0)
    for i in range(n + 20):  # the first 20 are warm-up
        js = JointState(name=NAMES, position=Q_MID)
        js.header.stamp = node.get_clock().now().to_msg()
        js_pub.publish(js)
        msg = JointTorques(joint_names=NAMES, effort_nm=rng.uniform(-0.5, 0.5, 12).tolist(),
                           f_g_n=2.0, predictor="bench")
        msg.header.stamp = node.get_clock().now().to_msg()
        k = len(got)
        t_next = time.perf_counter() + period_s
        t0 = time.perf_counter()
        tau_pub.publish(msg)
        t_end = time.monotonic() + LOST_AFTER_S
        while len(got) == k and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.001)
        if i >= 20:
            if len(got) > k:
                lat.append(got[k] - t0)
            else:
                lost += 1
        while time.perf_counter() < t_next:
            rclpy.spin_once(node, timeout_sec=max(0.0, t_next - time.perf_counter()))
    return np.asarray(lat), lost


def summary(name: str, lat: np.ndarray, lost: int) -> tuple[float, float, float]:
    """Prints p50/p95/max of the delivered set-points and p95 with every lost cycle counted as
    ``LOST_AFTER_S`` (the honest figure when cycles are lost); returns (p50, p95 with losses,
    max)."""
    p50, p95 = np.percentile(lat, [50, 95]) * 1e3 if len(lat) else (np.nan, np.nan)
    mx = lat.max() * 1e3 if len(lat) else np.nan
    p95_all = np.percentile(np.concatenate([lat, np.full(lost, LOST_AFTER_S)]), 95) * 1e3
    print(f"  {name:<9} p50 {p50:7.2f} ms  p95 {p95:7.2f} ms  max {mx:8.2f} ms  "
          f"lost {lost}/{len(lat) + lost}  p95 with lost as {LOST_AFTER_S * 1e3:.0f} ms: "
          f"{p95_all:.2f} ms", flush=True)
    return p50, p95_all, mx


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="measured cycles per phase")
    parser.add_argument("--rate-hz", type=float, default=1000.0,
                        help="flood rate per topic (Hz)")
    parser.add_argument("--flooders", type=int, default=2,
                        help="flood processes sharing --rate-hz (one rclpy process reached "
                             "660-900 Hz per topic on this 2-core machine, not 1 kHz)")
    parser.add_argument("--period-ms", type=float, default=20.0, help="valid cycle period")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--node-log", default="", help="write the node's warnings here")
    parser.add_argument("--node-source", default="",
                        help="run the node from this source tree instead (a folder holding "
                             "tmd_torque/, e.g. `git archive COMMIT tmd_torque | tar -x`)")
    args = parser.parse_args()

    log = open(args.node_log, "w") if args.node_log else subprocess.DEVNULL  # noqa: SIM115
    if args.node_source:  # the node from another source tree (e.g. an older commit)
        cmd = [sys.executable, "-c", f"import sys; sys.path.insert(0, {args.node_source!r}); "
               "from tmd_torque.ros.impedance_node import main; main()"]
    else:
        cmd = [executable_path("impedance_setpoint")]
    node_proc = subprocess.Popen(cmd + ["--ros-args", "--log-level",
                                        "warn" if args.node_log else "error"],
                                 env=dict(os.environ), stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("bench_flood_client")
    got: list[float] = []
    node.create_subscription(Float64MultiArray, "hand_position_controller/commands",
                             lambda m: got.append(time.perf_counter()), COMMANDS_QOS)
    tau_pub = node.create_publisher(JointTorques, "torques", COMMANDS_QOS)
    js_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    if args.flooders < 1:
        parser.error("--flooders must be >= 1")
    floods: list = []
    rows = []
    try:
        deadline = time.monotonic() + 30.0
        while (tau_pub.get_subscription_count() == 0
               or node.count_publishers("hand_position_controller/commands") == 0) \
                and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        for r in range(args.repeats):
            print(f"repeat {r}:", flush=True)
            base = summary("baseline", *measure(node, tau_pub, js_pub, got, args.n,
                                                args.period_ms * 1e-3))
            floods = [subprocess.Popen(
                [sys.executable, "-c", FLOOD, str(args.rate_hz / args.flooders)],
                env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                text=True) for _ in range(args.flooders)]
            time.sleep(3.0)  # discovery and the flood at full rate
            fl = summary("flood", *measure(node, tau_pub, js_pub, got, args.n,
                                           args.period_ms * 1e-3))
            reached = []
            for proc in floods:
                proc.terminate()
                out, _ = proc.communicate(timeout=10)
                lines = [ln for ln in out.splitlines() if ln.startswith("flood")]
                reached.append(float(lines[-1].split()[1]) if lines else float("nan"))
            floods = []
            print(f"  flood reached {sum(reached):.0f} Hz per topic ({args.flooders} processes: "
                  f"{', '.join(f'{r:.0f}' for r in reached)} Hz), asked {args.rate_hz:.0f} Hz",
                  flush=True)
            rows.append((base[1], fl[1], fl[2]))
            print(f"  ratio p95 flood / baseline {fl[1] / base[1]:.2f}x", flush=True)
        med = np.median(np.array(rows), axis=0)
        print(f"median of {args.repeats} (p95 with lost cycles): baseline {med[0]:.2f} ms, "
              f"under a {args.rate_hz:.0f} Hz flood {med[1]:.2f} ms (max delivered "
              f"{med[2]:.2f} ms), ratio {med[1] / med[0]:.2f}x")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for proc in (*floods, node_proc):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
