"""replay: replay a recorded grasp episode against the sim bridge and compare the outcomes.

    replay episode [--use-running-bridge] [--speed 1.0] [--out result.json]

From the bag (a rosbag2 directory written by ``recorder``, e.g. ``bringup --demo --record
episode``, or a recovered one; the single ``.mcap`` files of earlier versions too) it takes
the scenario (``/sim_bridge/scenario``: object, mass, seed and the grasp itself), the set-points
the suite sent (``/hand_position_controller/commands``) and the gravity-ramp estimates
(``/gravity_ramp``, the arm's lifting force), and the recorded object and hand poses.

It loads the same scenario into a sim_bridge (its own process unless ``--use-running-bridge``;
then no other node may publish set-points), publishes the recorded set-points and ramp messages
open loop with their recorded timing (scaled by ``--speed``), records the resulting poses, and
prints as JSON the outcome of the recorded and of the replayed episode (``tmd_torque.sim.episode``:
lifted, hand/object rise, translation/rotation of the object in the hand from the first
set-point on), their differences, and the RMS distance between the two object trajectories
relative to their start (mm). Exit status 0 if both were replayed and the outcomes agree on
``lifted``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.executors import ExternalShutdownException
from rclpy.qos import qos_profile_sensor_data
from std_msgs.msg import Float64MultiArray

from tmd_torque.atomic import atomic_write_text
from tmd_torque.grasps.format import grasp_from_dict, save_grasps
from tmd_torque.ros import conversions as conv
from tmd_torque.ros.bag import BagError, read_bag
from tmd_torque.ros.bringup import Suite, wait_for_nodes
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque.ros.node_main import RCLError
from tmd_torque.sim.episode import EpisodeOutcome, episode_outcome
from tmd_torque_msgs.msg import GravityRamp
from tmd_torque_msgs.srv import LoadScenario

CMD_TOPIC = "/hand_position_controller/commands"


@dataclass
class Episode:
    scenario: dict
    t0_s: float                                   # log time of the first set-point (s)
    events: list[tuple[float, str, object]]       # (offset from t0 (s), topic, message)
    object_series: list[tuple[float, np.ndarray]]  # (offset (s), T_world_object)
    hand_series: list[tuple[float, np.ndarray]]    # (offset (s), T_world_hand)
    duration_s: float                             # last recorded offset


def load_episode(path: str) -> Episode:
    """Read what a replay needs from a recorded bag (see the module docstring)."""
    msgs = list(read_bag(path))
    cmd_times = [m.t_ns for m in msgs if m.topic == CMD_TOPIC]
    if not cmd_times:
        raise BagError(f"{path}: no {CMD_TOPIC} messages: nothing to replay")
    t0_ns = cmd_times[0]
    scenarios = [m for m in msgs if m.topic == "/sim_bridge/scenario"]
    before = [m for m in scenarios if m.t_ns <= t0_ns]
    if not scenarios:
        raise BagError(f"{path}: no /sim_bridge/scenario message: the scenario is unknown")
    scenario_msg = before[-1] if before else scenarios[0]
    try:
        scenario = json.loads(scenario_msg.msg.data)
        scenario["grasp"] = grasp_from_dict(scenario["grasp"])
    except (ValueError, KeyError) as err:
        raise BagError(f"{path}: scenario message is not valid: {err}") from err
    t_start_ns = scenario_msg.t_ns
    events, obj, hand_s = [], [], []
    for m in msgs:
        if m.t_ns < t_start_ns:
            continue
        dt = (m.t_ns - t0_ns) * 1e-9
        if m.topic in (CMD_TOPIC, "/gravity_ramp"):
            events.append((dt, m.topic, m.msg))
        elif m.topic == "/object_pose":
            obj.append((dt, conv.pose_to_matrix(m.msg.pose)))
        elif m.topic == "/hand_pose_world":
            hand_s.append((dt, conv.pose_to_matrix(m.msg.pose)))
    if not obj or not hand_s:
        raise BagError(f"{path}: the bag holds no /object_pose or /hand_pose_world")
    return Episode(scenario, t0_ns * 1e-9, events, obj, hand_s, msgs[-1].t_ns * 1e-9 - t0_ns * 1e-9)


def outcome_of(object_series, hand_series) -> EpisodeOutcome:
    t_o, T_o = zip(*object_series, strict=True)
    t_h, T_h = zip(*hand_series, strict=True)
    return episode_outcome(t_o, np.array(T_o), t_h, np.array(T_h), 0.0)


def trajectory_rms_mm(a, b, dt_s: float = 0.05) -> float:
    """RMS distance (mm) between two object position trajectories, each relative to its pose at
    offset 0, sampled every dt_s over the common time span."""
    def relative(series):
        t = np.array([s[0] for s in series])
        p = np.array([s[1][:3, 3] for s in series])
        p0 = p[max(int(np.searchsorted(t, 0.0, side="right")) - 1, 0)]
        return t, p - p0
    ta, pa = relative(a)
    tb, pb = relative(b)
    grid = np.arange(0.0, min(ta[-1], tb[-1]), dt_s)
    if len(grid) == 0:
        return float("nan")
    ia = np.clip(np.searchsorted(ta, grid, side="right") - 1, 0, len(ta) - 1)
    ib = np.clip(np.searchsorted(tb, grid, side="right") - 1, 0, len(tb) - 1)
    return 1e3 * float(np.sqrt(np.mean(np.sum((pa[ia] - pb[ib]) ** 2, axis=1))))


def replay(episode: Episode, speed: float = 1.0, tail_s: float = 0.5) -> dict:
    """Replay into the sim bridge visible in the ROS graph; rclpy must be initialised."""
    node = rclpy.create_node("tmd_replay")
    try:
        cmd_pub = node.create_publisher(Float64MultiArray, CMD_TOPIC, COMMANDS_QOS)
        ramp_pub = node.create_publisher(GravityRamp, "/gravity_ramp", COMMANDS_QOS)
        obj, hand_s = [], []
        t_ref = [None]

        def offset(msg) -> float | None:
            if t_ref[0] is None:
                return None
            return conv.stamp_to_s(msg.header.stamp) - t_ref[0]

        def on_obj(msg):
            dt = offset(msg)
            if dt is not None:
                obj.append((dt, conv.pose_to_matrix(msg.pose)))

        def on_hand(msg):
            dt = offset(msg)
            if dt is not None:
                hand_s.append((dt, conv.pose_to_matrix(msg.pose)))

        node.create_subscription(PoseStamped, "/object_pose", on_obj, qos_profile_sensor_data)
        node.create_subscription(PoseStamped, "/hand_pose_world", on_hand,
                                 qos_profile_sensor_data)
        client = node.create_client(LoadScenario, "/sim_bridge/load_scenario")
        if not client.wait_for_service(timeout_sec=30.0):
            raise RuntimeError("sim_bridge/load_scenario is not available")
        sc = episode.scenario
        with tempfile.TemporaryDirectory() as tmp:
            grasp_path = os.path.join(tmp, "grasp.json")
            save_grasps(grasp_path, [sc["grasp"]])
            future = client.call_async(LoadScenario.Request(
                object_spec=sc.get("object_spec", ""), grasp_file=grasp_path, grasp_index=0,
                object_mass_kg=float(sc.get("mass_kg", 0.0)), seed=int(sc.get("seed", 0))))
            rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
        res = future.result()
        if res is None or not res.success:
            raise RuntimeError(f"load_scenario failed: {None if res is None else res.message}")
        deadline = time.monotonic() + 10.0
        while cmd_pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        t_wall0 = time.monotonic()
        t_ref[0] = node.get_clock().now().nanoseconds * 1e-9
        for dt, topic, msg in episode.events:
            due = t_wall0 + max(dt, 0.0) / speed
            while time.monotonic() < due:
                rclpy.spin_once(node, timeout_sec=max(0.0, min(0.005, due - time.monotonic())))
            if topic == CMD_TOPIC:
                cmd_pub.publish(msg)
            else:
                msg.header.stamp = node.get_clock().now().to_msg()
                ramp_pub.publish(msg)
        end = time.monotonic() + tail_s
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
        if not obj or not hand_s:
            raise RuntimeError("no object/hand poses from the sim bridge during the replay")
        recorded = outcome_of(episode.object_series, episode.hand_series)
        replayed = outcome_of(obj, hand_s)
        r, p = recorded.to_dict(), replayed.to_dict()
        return {
            "scenario": {k: v for k, v in sc.items() if k not in ("grasp", "q_closed_rad")},
            "set_points": sum(1 for e in episode.events if e[1] == CMD_TOPIC),
            "recorded": r, "replayed": p,
            "difference": {k: round(p[k] - r[k], 2) for k in r if k != "lifted"},
            "same_lifted": r["lifted"] == p["lifted"],
            "object_trajectory_rms_mm": round(trajectory_rms_mm(episode.object_series, obj), 2),
        }
    finally:
        node.destroy_node()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="replay", description=__doc__.splitlines()[0])
    parser.add_argument("bag", help="episode bag written by the recorder (rosbag2 directory)")
    parser.add_argument("--use-running-bridge", action="store_true",
                        help="replay into a sim_bridge that is already running")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--out", default="", help="also write the result JSON here")
    args = parser.parse_args(argv)
    if not (args.speed > 0.0 and np.isfinite(args.speed)):
        parser.error("--speed must be > 0")
    try:
        episode = load_episode(args.bag)
    except (BagError, FileNotFoundError) as err:
        print(f"replay: {err}", file=sys.stderr)
        return 2
    suite = None if args.use_running_bridge else Suite([("sim_bridge", "sim_bridge.yaml")])
    try:
        if suite is not None and wait_for_nodes(["sim_bridge"]):
            print("replay: sim_bridge did not come up", file=sys.stderr)
            return 1
        rclpy.init()
        stopped = False
        try:
            result = replay(episode, speed=args.speed)
        except (KeyboardInterrupt, ExternalShutdownException):
            stopped = True
        except RuntimeError:
            # rclpy's signal handler shutting the context down as a spin waits (RCLError) or
            # takes a message (pybind11's RuntimeError): the stop by a signal
            # (node_main.run_node's rule); with the context up, a real error (below)
            if rclpy.ok():
                raise
            stopped = True
        finally:
            try:
                rclpy.try_shutdown()
            except RCLError:  # the signal's shutdown between try_shutdown's check and call
                pass
        if stopped:
            print("replay: stopped by a signal", file=sys.stderr)
            return 1
    except KeyboardInterrupt:  # Ctrl-C while the sim bridge starts
        print("replay: stopped by a signal", file=sys.stderr)
        return 1
    except RuntimeError as err:
        print(f"replay: {err}", file=sys.stderr)
        return 1
    finally:
        if suite is not None:
            suite.stop()
    text = json.dumps(result, indent=2)
    print(text, flush=True)
    if args.out:
        atomic_write_text(args.out, text + "\n")
    return 0 if result["same_lifted"] else 1


if __name__ == "__main__":
    sys.exit(main())
