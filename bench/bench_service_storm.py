"""Latency of a request storm: N concurrent ``predict_torques`` (and M ``load_scenario``).

Starts ``torque_predictor`` (``--predictor``, default network; ``f_g_source: parameter`` so it
needs no ramp) and, with ``--loads M``, ``sim_bridge`` as their own processes, sends all
requests at once from one client with a deep history (``qos.deep_service_qos``) and prints, as
JSON, how many were answered, how many computed / loaded and how many refused ("busy"), and the
latency (send -> answer received, ms) of each kind: p50, p99, max. Every request must be
answered (``answered == sent``); a server over its capacity answers "busy" at once.

    scripts/tmd python bench/bench_service_storm.py [--requests 500] [--predictor network]
        [--loads 50]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np


def _stats(values_s) -> dict:
    if not values_s:
        return {"n": 0}
    ms = 1e3 * np.asarray(values_s)
    return {"n": len(ms), "p50_ms": round(float(np.percentile(ms, 50)), 1),
            "p99_ms": round(float(np.percentile(ms, 99)), 1), "max_ms": round(float(ms.max()), 1)}


def storm(node, executor, srv_type, name, requests, timeout_s):
    """All requests at once; returns [(latency s or None, response or None)]."""
    from tmd_torque.ros.qos import deep_service_qos
    client = node.create_client(srv_type, name, qos_profile=deep_service_qos())
    if not client.wait_for_service(timeout_sec=120.0):
        raise SystemExit(f"{name} not available")
    sent, futures = [], []
    wall0 = time.time() - time.monotonic()  # monotonic -> wall clock (the server's stamps)
    for req in requests:
        sent.append(time.monotonic())
        futures.append(client.call_async(req))
    storm.sent_wall = [t + wall0 for t in sent]
    done = [None] * len(futures)
    for i, f in enumerate(futures):  # the receipt time, when the executor hands the answer
        f.add_done_callback(lambda _f, i=i: done.__setitem__(i, time.monotonic()))
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not all(f.done() for f in futures):
        executor.spin_once(timeout_sec=0.005)
    for i, f in enumerate(futures):  # a callback of a future done last may not have run yet
        if done[i] is None and f.done():
            done[i] = time.monotonic()
    node.destroy_client(client)
    return [(None, None) if t is None else (t - t0, f.result())
            for t, t0, f in zip(done, sent, futures, strict=True)]


def summarize(rows, ok_word: str, sent_wall=None) -> dict:
    answered = [(lat, r) for lat, r in rows if r is not None]
    server = []
    if sent_wall is not None:  # computed answers carry the server's stamp: send -> computed
        for (_, r), t_wall in zip(rows, sent_wall, strict=True):
            if r is not None and r.success:
                st = r.torques.header.stamp
                server.append(st.sec + 1e-9 * st.nanosec - t_wall)
    ok = [lat for lat, r in answered if r.success]
    busy = [lat for lat, r in answered if not r.success and "busy" in r.message]
    other = [r.message for _, r in answered if not r.success and "busy" not in r.message]
    out = {"sent": len(rows), "answered": len(answered), ok_word: _stats(ok),
           "busy": _stats(busy), "other_refusals": other[:3]}
    if server:
        out["computed_at_server_after_send"] = _stats(server)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--requests", type=int, default=500)
    ap.add_argument("--predictor", default="network")
    ap.add_argument("--loads", type=int, default=0, help="also M concurrent load_scenario")
    ap.add_argument("--grasp-file", default="grasps/ycb_006_mustard_bottle.json")
    args = ap.parse_args()

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tmd_torque.hand import description as hand
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID
    from tmd_torque.ros import conversions as conv
    from tmd_torque.ros.bringup import config_path, executable_path, stop_processes
    from tmd_torque.ros.qos import LATCHED
    from tmd_torque_msgs.msg import GraspState, SdfGrid
    from tmd_torque_msgs.srv import LoadScenario, PredictTorques

    procs = [subprocess.Popen([executable_path("torque_predictor"), "--ros-args",
                               "--params-file", config_path("torque_predictor.yaml"),
                               "-p", f"predictor:={args.predictor}",
                               "-p", "f_g_source:=parameter", "-p", "f_g_n:=3.0"])]
    if args.loads:
        procs.append(subprocess.Popen([executable_path("sim_bridge")]))
    rclpy.init()
    node = rclpy.create_node("bench_service_storm")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    out = {"predictor": args.predictor}
    try:
        state = GraspState()
        state.joint_names = list(hand.ACTUATED_JOINT_NAMES)
        state.position_rad = [0.2] * 12
        state.f_g_n = 3.0
        state.hand_pose.orientation.w = 1.0
        state.hand_pose.position.z = 0.1
        # the predictor's grid (a network needs one): free space, latched on sdf_grid
        grid_pub = node.create_publisher(SdfGrid, "sdf_grid", LATCHED)
        grid_pub.publish(conv.make_sdf_grid(
            np.full(DEFAULT_GRID.shape, DEFAULT_GRID.truncation_m, dtype=np.float32),
            DEFAULT_GRID, stamp=node.get_clock().now().to_msg(), frame_id=hand.PALM_NAME))
        # one request first: the server is up and its first (slow) prediction is done
        for _ in range(100):  # until the grid has arrived
            (_, first), = storm(node, executor, PredictTorques, "predict_torques",
                                [PredictTorques.Request(grasp_state=state)], 120.0)
            if first is not None and first.success:
                break
            time.sleep(0.2)
        t0 = time.monotonic()
        rows = storm(node, executor, PredictTorques, "predict_torques",
                     [PredictTorques.Request(grasp_state=state) for _ in range(args.requests)],
                     300.0)
        out["predict_torques"] = {**summarize(rows, "computed", storm.sent_wall),
                                  "wall_s": round(time.monotonic() - t0, 2)}
        if args.loads:
            t0 = time.monotonic()
            rows = storm(node, executor, LoadScenario, "sim_bridge/load_scenario",
                         [LoadScenario.Request(grasp_file=args.grasp_file, seed=i)
                          for i in range(args.loads)], 300.0)
            out["load_scenario"] = {**summarize(rows, "loaded"),
                                    "wall_s": round(time.monotonic() - t0, 2)}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        stop_processes(procs)
    print(json.dumps(out, indent=1))
    ok = all(v["answered"] == v["sent"] for k, v in out.items() if isinstance(v, dict))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
