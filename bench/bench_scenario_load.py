"""Joint-state gaps of sim_bridge while a scenario loads (issue 12).

``load_scenario`` runs the loading (files, meshes, the protocol's approach and closing) in a
worker thread while the node's executor keeps stepping the simulation and publishing
``joint_states``. This script starts ``sim_bridge`` as its own process (its built-in scenario),
listens to ``joint_states``, and for each ``--grasp-file`` loads that scenario ``--repeats``
times; it prints the largest gap between two joint-state messages during each load and, as the
baseline in the same run, during a quiet window of at least as long after it (ratio = load /
quiet).

    scripts/tmd python bench/bench_scenario_load.py [--grasp-file FILE] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

DEFAULT_GRASPS = ["grasps/ycb_021_bleach_cleanser.json", "grasps/ycb_002_master_chef_can.json"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grasp-file", action="append", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    files = args.grasp_file or DEFAULT_GRASPS

    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from tmd_torque.ros.bringup import stop_processes
    from tmd_torque.ros.sim_bridge_node import JOINT_STATES_QOS
    from tmd_torque_msgs.srv import LoadScenario

    proc = subprocess.Popen([sys.executable, "-m", "tmd_torque.ros.sim_bridge_node"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    rclpy.init()
    node = Node("bench_scenario_load")
    arrivals: list[float] = []
    node.create_subscription(JointState, "joint_states",
                             lambda _m: arrivals.append(time.monotonic()), JOINT_STATES_QOS)
    client = node.create_client(LoadScenario, "sim_bridge/load_scenario")
    rows = []

    def spin_for(s: float) -> None:
        end = time.monotonic() + s
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)

    def max_gap(t0: float, t1: float) -> float:
        ts = [t for t in arrivals if t0 <= t <= t1]
        return max((b - a for a, b in zip(ts, ts[1:], strict=False)), default=float("inf"))

    try:
        if not client.wait_for_service(timeout_sec=30.0):
            print("load_scenario did not appear within 30 s", file=sys.stderr)
            return 1
        spin_for(2.0)
        for path in files:
            for k in range(args.repeats):
                req = LoadScenario.Request()
                req.grasp_file, req.grasp_index, req.seed = path, 0, k
                t0 = time.monotonic()
                fut = client.call_async(req)
                while not fut.done() and time.monotonic() - t0 < 120.0:
                    rclpy.spin_once(node, timeout_sec=0.01)
                t1 = time.monotonic()
                res = fut.result()
                spin_for(0.2)   # the new scenario's first steps
                tq = time.monotonic()
                spin_for(max(1.0, t1 - t0))   # a quiet window, at least as long as the load
                t2 = time.monotonic()
                rows.append({"grasp_file": path, "success": bool(res and res.success),
                             "load_s": round(t1 - t0, 3),
                             "max_gap_loading_s": round(max_gap(t0, t1), 3),
                             "max_gap_quiet_s": round(max_gap(tq, t2), 3)})
                rows[-1]["ratio"] = round(rows[-1]["max_gap_loading_s"]
                                          / rows[-1]["max_gap_quiet_s"], 2)
                print(json.dumps(rows[-1]), flush=True)
    finally:
        stop_processes([proc])
        node.destroy_node()
        rclpy.shutdown()
    gaps = [r["max_gap_loading_s"] for r in rows]
    quiet = [r["max_gap_quiet_s"] for r in rows]
    print(json.dumps({"loads": len(rows), "max_gap_loading_s": max(gaps),
                      "max_gap_quiet_s": max(quiet), "ratio": round(max(gaps) / max(quiet), 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
