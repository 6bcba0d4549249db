"""Latency of the impedance_setpoint node: torque message in -> set-point out (p50/p99).

The node runs as its own process (as deployed, started like `ros2 run`); this script publishes a
JointTorques message, waits for the set-point it causes, and repeats (ping-pong, so the numbers
are latency, not throughput). The baseline, measured the same way in the same run, is a minimal
relay process (rclpy, same QoS, same message types) that republishes the torques unchanged with
no validation or Eq. (8): the ratio is the cost of the node over the bare DDS + rclpy round trip.

    scripts/tmd python bench/bench_impedance_latency.py [--n 500] [--repeats 3]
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

RELAY = textwrap.dedent("""
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    from tmd_torque_msgs.msg import JointTorques
    rclpy.init()
    node = rclpy.create_node("bench_relay")
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Float64MultiArray, "relay/commands", qos)
    def on(msg):
        out = Float64MultiArray()
        out.data = list(msg.effort_nm)
        pub.publish(out)
    node.create_subscription(JointTorques, "relay/torques", on, qos)
    print("relay up", flush=True)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
""")

NAMES = list(hand.ACTUATED_JOINT_NAMES)


def measure(node, tau_topic: str, cmd_topic: str, n: int, joint_pub=None) -> np.ndarray:
    got = []
    node.create_subscription(Float64MultiArray, cmd_topic,
                             lambda m: got.append(time.perf_counter()), COMMANDS_QOS)
    pub = node.create_publisher(JointTorques, tau_topic, COMMANDS_QOS)
    deadline = time.monotonic() + 20.0
    while (pub.get_subscription_count() == 0 or node.count_publishers(cmd_topic) == 0) \
            and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    lat = []
    rng = np.random.default_rng(0)
    for i in range(n + 20):  # the first 20 are warm-up
        if joint_pub is not None:
            joint_pub()
        msg = JointTorques()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.joint_names = NAMES
        msg.effort_nm = rng.uniform(-0.5, 0.5, 12).tolist()
        msg.f_g_n = 2.0
        msg.predictor = "bench"
        k = len(got)
        t0 = time.perf_counter()
        pub.publish(msg)
        t_end = time.monotonic() + 1.0
        while len(got) == k and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.001)
        if len(got) > k and i >= 20:
            lat.append(got[-1] - t0)
        time.sleep(0.005)
    return np.asarray(lat)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    env = dict(os.environ)
    node_proc = subprocess.Popen([executable_path("impedance_setpoint"), "--ros-args",
                                  "-p", "max_joint_state_age_s:=1.0"], env=env,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    relay_proc = subprocess.Popen([sys.executable, "-c", RELAY], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("bench_impedance_client")
    js_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)

    def publish_joint_state():
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = NAMES
        msg.position = [0.2] * 12
        js_pub.publish(msg)

    try:
        rows = []
        for r in range(args.repeats):
            base = measure(node, "relay/torques", "relay/commands", args.n)
            imp = measure(node, "torques", "hand_position_controller/commands", args.n,
                          joint_pub=publish_joint_state)
            if len(base) < args.n // 2 or len(imp) < args.n // 2:
                print(f"repeat {r}: too few replies (relay {len(base)}, node {len(imp)})")
                return 1
            b50, b99 = np.percentile(base, [50, 99]) * 1e3
            i50, i99 = np.percentile(imp, [50, 99]) * 1e3
            rows.append((b50, b99, i50, i99))
            print(f"repeat {r}: impedance_setpoint p50 {i50:.3f} ms p99 {i99:.3f} ms | "
                  f"relay baseline p50 {b50:.3f} ms p99 {b99:.3f} ms | "
                  f"ratio p50 {i50 / b50:.2f}x p99 {i99 / b99:.2f}x  (n={len(imp)})")
        med = np.median(np.array(rows), axis=0)
        print(f"median of {args.repeats} repeats: impedance_setpoint p50 {med[2]:.3f} ms "
              f"p99 {med[3]:.3f} ms; relay p50 {med[0]:.3f} ms p99 {med[1]:.3f} ms; "
              f"ratio p50 {med[2] / med[0]:.2f}x")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for proc in (node_proc, relay_proc):
            proc.terminate()
            proc.wait(timeout=10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
