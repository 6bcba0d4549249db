"""Joint-state gaps of sim_bridge while a scenario loads (issue 12).

``load_scenario`` runs the loading (files, meshes, the protocol's approach and closing) in a
worker thread while the node's executor keeps stepping the simulation and publishing
``joint_states``. This script starts ``sim_bridge`` as its own process (its built-in scenario),
listens to ``joint_states``, and for each ``--grasp-file`` loads that scenario ``--repeats``
times; it prints the largest gap between two joint-state messages during each load and, as the
baseline in the same run, during a quiet window of at least as long after it (ratio = load /
quiet), and the node process's resident size after each load (``rss_mb``, /proc/PID/statm).

``--memory N``: instead, memory per scenario load in this process, without ROS: the scenario
(``make_scenario`` + ``BridgeSim.load``, what sim_bridge holds) loaded N times over, each
time replacing the one before, once the old way (``before``: no ``reclaim_memory``) and once
as sim_bridge does now (``after``: ``reclaim_memory`` after each switch), each in a fresh
child process; per load (least-squares slope over the second half): the resident-size growth
(MB, everything; tracemalloc's own bookkeeping taken off) and tracemalloc's traced growth (MB,
Python objects and numpy arrays), so native = RSS - traced.

    scripts/tmd python bench/bench_scenario_load.py [--grasp-file FILE] [--repeats 3]
    scripts/tmd python bench/bench_scenario_load.py --memory 30 [--grasp-file FILE]
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time

DEFAULT_GRASPS = ["grasps/ycb_021_bleach_cleanser.json", "grasps/ycb_002_master_chef_can.json"]


def rss_mb(pid: str | int = "self") -> float:
    """Resident set size of a process (MB), from /proc/PID/statm."""
    with open(f"/proc/{pid}/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _slope(ys: list[float]) -> float | None:
    """Least-squares growth per step of a series (MB per load); None below 2 points."""
    if len(ys) < 2:
        return None
    import numpy as np
    return round(float(np.polyfit(np.arange(len(ys)), ys, 1)[0]), 4)


def memory_per_load(grasp_file: str, n: int, reclaim: bool) -> dict:
    """Load the scenario of ``grasp_file`` n times (module docstring); growth per load over the
    second half, RSS and traced (MB per load)."""
    import tracemalloc

    from tmd_torque.sim.bridge import BridgeSim
    from tmd_torque.sim.scenario import make_scenario, reclaim_memory

    if reclaim:   # as sim_bridge's main does
        gc.collect()
        gc.freeze()
    tracemalloc.start()
    held, rss, traced, reclaim_ms = None, [], [], []
    for k in range(n):
        scenario = make_scenario("", grasp_file, 0, 0.0, k % 3)
        bridge = BridgeSim()
        bridge.load(scenario.grasp, scenario.obj, scenario.seed)
        held = (scenario, bridge)
        del scenario, bridge
        if reclaim:
            t0 = time.perf_counter()
            reclaim_memory()
            reclaim_ms.append(1e3 * (time.perf_counter() - t0))
        rss.append(rss_mb() - tracemalloc.get_tracemalloc_memory() / 2**20)  # less its own
        traced.append(tracemalloc.get_traced_memory()[0] / 2**20)
    del held
    return {"mode": "after" if reclaim else "before", "grasp_file": grasp_file, "loads": n,
            "rss_mb_first": round(rss[0], 1), "rss_mb_last": round(rss[-1], 1),
            "rss_mb_per_load": _slope(rss[n // 2:]), "traced_mb_per_load": _slope(traced[n // 2:]),
            "reclaim_ms_max": round(max(reclaim_ms[1:]), 1) if reclaim else None}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--grasp-file", action="append", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--memory", type=int, default=0, metavar="N",
                    help="memory per load over N in-process loads, before/after (no ROS)")
    ap.add_argument("--memory-mode", choices=("before", "after"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    files = args.grasp_file or DEFAULT_GRASPS
    if args.memory_mode:   # one child of --memory
        print(json.dumps(memory_per_load(files[0], args.memory, args.memory_mode == "after")))
        return 0
    if args.memory:
        if args.memory < 4:
            print("--memory needs at least 4 loads", file=sys.stderr)
            return 1
        for path in files:
            for mode in ("before", "after"):
                done = subprocess.run([sys.executable, __file__, "--memory", str(args.memory),
                                       "--memory-mode", mode, "--grasp-file", path],
                                      capture_output=True, text=True, check=False)
                if done.returncode != 0:
                    print(done.stderr.strip()[-500:], file=sys.stderr)
                    return 1
                print(done.stdout.strip().splitlines()[-1], flush=True)
        return 0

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
                             "load_s": round(t1 - t0, 3), "rss_mb": round(rss_mb(proc.pid), 1),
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
    rss = [r["rss_mb"] for r in rows][1:]   # after the first load (warm-up)
    print(json.dumps({"loads": len(rows), "max_gap_loading_s": max(gaps),
                      "node_rss_mb_first_last": [rss[0], rss[-1]] if rss else None,
                      "node_rss_mb_per_load": _slope(rss),
                      "max_gap_quiet_s": max(quiet), "ratio": round(max(gaps) / max(quiet), 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
