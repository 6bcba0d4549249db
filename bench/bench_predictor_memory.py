"""Memory of torque_predictor after oversized predict_torques requests (issue 12).

A request whose grid is far above ``tmd_torque.bounds.GRID_VOXELS_MAX`` (default: 464^3 float32
voxels, 400 MB) is rejected by the node, but rclpy and the DDS layer deserialise it before any
callback runs. This script starts ``torque_predictor`` as its own process (the baseline_scaled
predictor, F_g from a parameter: no other node needed), sends a valid request, then
``--repeats`` oversized ones, then a valid one again, and prints the node's resident set size
(VmRSS, MB, read from /proc after ``--settle-s``) after each, and its peak (VmHWM). Run as

    scripts/tmd python bench/bench_predictor_memory.py [--size 464] [--repeats 3] [--env K=V]

The ratio printed at the end (the baseline in the same run) is the RSS after the last oversized
request over the RSS after the first valid one. ``--env`` sets variables of the node's process
only (e.g. ``--env TMD_TORQUE_RELEASE_MEMORY=0`` switches the node's memory release off).
"""

from __future__ import annotations

import argparse
import array
import json
import os
import subprocess
import sys
import time


def rss_mb(pid: int) -> tuple[float, float]:
    """(VmRSS, VmHWM) of process ``pid`` in MB, from /proc/PID/status."""
    vals = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                k, v = line.split(":")
                vals[k] = float(v.split()[0]) / 1024.0
    return vals["VmRSS"], vals["VmHWM"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=464, help="voxels per axis of the big grid")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle-s", type=float, default=1.0)
    ap.add_argument("--env", action="append", default=[], help="K=V for the node's process")
    args = ap.parse_args()

    import rclpy
    from rclpy.node import Node

    from tmd_torque.hand import description as hand
    from tmd_torque.ros.bringup import stop_processes
    from tmd_torque_msgs.srv import PredictTorques

    env = dict(os.environ)
    for kv in args.env:
        k, _, v = kv.partition("=")
        env[k] = v
    proc = subprocess.Popen(
        [sys.executable, "-m", "tmd_torque.ros.torque_predictor_node", "--ros-args",
         "-p", "predictor:=baseline_scaled", "-p", "f_g_source:=parameter", "-p", "f_g_n:=5.0",
         "-p", "realtime_priority:=0"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    rclpy.init()
    node = Node("bench_predictor_memory")
    client = node.create_client(PredictTorques, "predict_torques")
    rows: list[dict] = []

    def request(big: bool):
        req = PredictTorques.Request()
        req.grasp_state.joint_names = list(hand.ACTUATED_JOINT_NAMES)
        req.grasp_state.position_rad = [0.1] * 12
        req.grasp_state.f_g_n = 2.0
        req.grasp_state.hand_pose.orientation.w = 1.0
        if big:
            n = args.size
            req.use_grid = True
            g = req.grid
            g.header.frame_id = hand.PALM_NAME
            g.size_x = g.size_y = g.size_z = n
            g.resolution_m = 0.005
            g.truncation_m = 0.02
            data = array.array("f")
            data.frombytes(bytes(4 * n ** 3))
            g.data = data
        return req

    def call(big: bool, what: str) -> None:
        req = request(big)
        t = time.perf_counter()
        fut = client.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=180.0)
        dt = time.perf_counter() - t
        del req
        res = fut.result()
        time.sleep(args.settle_s)
        rss, hwm = rss_mb(proc.pid)
        rows.append({"request": what, "success": None if res is None else bool(res.success),
                     "message": None if res is None else res.message[:60],
                     "reply_s": round(dt, 2), "rss_mb": round(rss, 1), "hwm_mb": round(hwm, 1)})
        print(json.dumps(rows[-1]), flush=True)

    try:
        if not client.wait_for_service(timeout_sec=30.0):
            print("predict_torques did not appear within 30 s", file=sys.stderr)
            return 1
        call(False, "valid")
        for k in range(args.repeats):
            call(True, f"grid {args.size}^3 ({4 * args.size ** 3 / 1e6:.0f} MB) #{k + 1}")
        call(False, "valid")
    finally:
        stop_processes([proc])
        node.destroy_node()
        rclpy.shutdown()
    base = rows[0]["rss_mb"]
    last_big = [r for r in rows if r["request"].startswith("grid")][-1]["rss_mb"]
    print(json.dumps({"env": args.env, "rss_baseline_mb": base, "rss_after_big_mb": last_big,
                      "ratio": round(last_big / base, 2),
                      "peak_mb": max(r["hwm_mb"] for r in rows)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
