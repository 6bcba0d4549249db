"""Benchmark: the real-time factor the sim_bridge node achieves (sim seconds per wall second).

    scripts/tmd python bench/bench_sim_bridge.py [--seconds 4] [--repeats 3]

On the example box grasp (``tmd_torque.sim.examples``), holding it with the scaled baseline's
Eq. (8) set-points, three rates are measured in the same run (medians over ``--repeats``):

1. **bare mj_step**: ``mujoco.mj_step`` of the bridge's scene in the held state, no Python in the
   loop (``nstep``) -- the baseline;
2. **BridgeSim core**: ``BridgeSim.step_periods`` one joint-state period (5 control periods) at a
   time plus ``joint_state()`` / poses, as the node does, without ROS;
3. **sim_bridge node** with ``real_time_factor`` 0 (as fast as possible), spun by a
   single-threaded executor for ``--seconds`` wall seconds with its default outputs (joint
   states and poses 100 Hz, points 1 Hz, markers 10 Hz, all in sim time) and a subscriber on
   ``joint_states`` so the messages really go through DDS.

It prints each as a real-time factor and the ratios node / bare and core / bare. Bounded:
repeats x (seconds of the node + about a second of each baseline). The latency joint state ->
set-point of the whole suite is measured elsewhere (``bench_impedance_latency.py``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import mujoco

from tmd_torque.control.impedance import setpoint_q_d
from tmd_torque.hand.description import TAU_MAX_NM, TAU_MIN_NM
from tmd_torque.objects import load_object
from tmd_torque.sim.bridge import BridgeSim
from tmd_torque.sim.examples import BOX_SPEC, box_pinch_grasp
from tmd_torque.torques.baselines import baseline_scaled_nm


def _held_bridge() -> BridgeSim:
    obj = load_object(BOX_SPEC)
    b = BridgeSim()
    b.load(box_pinch_grasp(obj), obj, seed=0)
    b.set_position_setpoints(setpoint_q_d(baseline_scaled_nm(4.0), b.closed.q_closed_rad,
                                          b.settings.k_p_nm_per_rad, TAU_MIN_NM, TAU_MAX_NM))
    b.step(0.2)
    return b


def bare_rtf(sim_s: float) -> float:
    b = _held_bridge()
    n = round(sim_s / b.settings.timestep_s)
    t0 = time.perf_counter()
    mujoco.mj_step(b.model, b.data, nstep=n)
    return n * b.settings.timestep_s / (time.perf_counter() - t0)


def core_rtf(sim_s: float) -> float:
    b = _held_bridge()
    chunk = 5  # one 100 Hz joint-state period of 500 Hz control periods
    n = round(sim_s / (chunk * b.control_period_s))
    t0 = time.perf_counter()
    for _ in range(n):
        b.step_periods(chunk)
        b.joint_state()
        b.object_pose_world()
        b.hand_pose_in_object()
    return n * chunk * b.control_period_s / (time.perf_counter() - t0)


def node_rtf(wall_s: float) -> tuple[float, int]:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    from tmd_torque.ros.sim_bridge_node import SimBridgeNode

    rclpy.init()
    try:
        node = SimBridgeNode(parameter_overrides=[Parameter("real_time_factor", value=0.0)])
        listener = rclpy.create_node("bench_sim_bridge_listener")
        got = []
        listener.create_subscription(JointState, "joint_states", lambda m: got.append(1),
                                     qos_profile_sensor_data)
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        ex.add_node(listener)
        deadline = time.monotonic() + 5.0
        while listener.count_publishers("joint_states") == 0 or not got:
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() > deadline:
                raise SystemExit("no joint states arrived")
        q_d = setpoint_q_d(baseline_scaled_nm(4.0), node.bridge.closed.q_closed_rad,
                           node.settings.k_p_nm_per_rad, TAU_MIN_NM, TAU_MAX_NM)
        node.bridge.set_position_setpoints(q_d)
        s0, n0 = node.sim_clock_s, len(got)
        t0 = time.monotonic()
        while time.monotonic() - t0 < wall_s:
            ex.spin_once(timeout_sec=0.01)
        wall = time.monotonic() - t0
        rtf = (node.sim_clock_s - s0) / wall
        received = len(got) - n0
        ex.shutdown()
        node.destroy_node()
        listener.destroy_node()
        return rtf, received
    finally:
        rclpy.try_shutdown()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=4.0, help="wall seconds per node run")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    if args.repeats < 1 or not 0.5 <= args.seconds <= 60.0:
        raise SystemExit("--repeats >= 1 and 0.5 <= --seconds <= 60")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    bare = statistics.median(bare_rtf(5.0) for _ in range(args.repeats))
    core = statistics.median(core_rtf(2.0) for _ in range(args.repeats))
    runs = [node_rtf(args.seconds) for _ in range(args.repeats)]
    node = statistics.median(r[0] for r in runs)
    print(f"example box grasp held (scaled baseline, 4 N), 500 Hz control, 2 ms step; "
          f"medians of {args.repeats}")
    print(f"  bare mj_step:               {bare:8.1f} x real time")
    print(f"  BridgeSim core (+ state):   {core:8.1f} x real time  = {core / bare:.3f} x bare")
    print(f"  sim_bridge node (rtf 0):    {node:8.1f} x real time  = {node / bare:.3f} x bare"
          f"  ({runs[0][1] / args.seconds:.0f} joint states/s received)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
