"""grasp_lift_demo: grasp and lift a YCB object of unknown mass with the running node suite.

The main job (paper Sec. V-D, in simulation). Against sim_bridge, torque_predictor and
impedance_setpoint (and the voxelizer, when it runs) it:

0. makes sure the managed nodes (impedance_setpoint, torque_predictor: lifecycle nodes,
   ``tmd_torque.ros.lifecycle``) are active: under bringup they already are; any that is
   unconfigured or inactive (started with ``autostart:=false`` and no manager) it configures
   and activates over ``/<node>/change_state`` (a failure ends the demo naming the node),
1. loads the scenario into the simulated hand (``sim_bridge/load_scenario``: the object on the
   table, the hand approaching along the grasp's approach direction, fingers closing until they
   touch; paper Sec. V-A),
2. starts the gravity-estimate ramp (``impedance_setpoint/start_ramp``): the estimate starts small
   and rises; torque_predictor turns it into torques, impedance_setpoint into set-points (Eq. 8,
   q_m latched at the closed grasp), and the arm lifts with the estimate as its lifting force;
   the ramp holds its first estimate until the first torques reach the hand (the suite's first
   grid: ``ramp.wait_for_torques``), and the demo waits for them up to ``--timeout-s`` on the
   suite's clock (simulated seconds under bringup, at most ``--wall-timeout-s`` of wall time),
3. waits (the same limits) until the ramp detects the lift from the object's measured rise (or
   saturates), keeps
   holding while the arm lifts on for ``--hold-s`` on the suite's clock (the object poses'
   stamps: simulated seconds under bringup, whatever the simulation's real-time factor),
   with ``--pause-s S`` it then deactivates impedance_setpoint for S seconds mid-hold (no
   set-points: sim_bridge's watchdog holds the hand at the last one, as after a crash),
   reactivates it (q_m latched again from the configuration held then: the set-point steps by
   k_p (q_now - q_m before), see impedance_node) and holds for ``--hold-s`` again; the result's
   ``pause`` says how many set-points came while inactive (0 expected), whether they resumed,
   and how far the object moved in the hand during and after the pause,
4. prints the outcome as JSON — lifted or not, final F_g estimate vs the true weight (which the
   suite never sees), the object's translation/rotation relative to the hand from the moment the
   torques were first applied to the end — and saves a picture of the grasp with the force of
   each finger (like the paper's Fig. 1), built from the suite's own topics: the object pose,
   the joint states (hand links by Pinocchio forward kinematics) and the contact-force markers.

Exit status 0 if the object was lifted with the hand (at the end, after a pause too) and every
torque the suite sent (topic ``torques``) and every effort the hand measured stayed within the
torque limits (and, with ``--pause-s``, no set-point came while impedance_setpoint was inactive
and set-points resumed after its reactivation).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from ament_index_python.packages import get_package_share_directory
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tmd_torque.grasps.format import load_grasps
from tmd_torque.hand import description as hand
from tmd_torque.hand.kinematics import HandKinematics
from tmd_torque.objects import load_object
from tmd_torque.ros import conversions as conv
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque.ros.lifecycle import LifecycleClient
from tmd_torque.ros.suite import MANAGED_NODES
from tmd_torque.ros.torque_predictor_node import LATCHED
from tmd_torque.sim.episode import EpisodeOutcome, episode_outcome
from tmd_torque.sim.figures import FingerForce, save_grasp_figure
from tmd_torque_msgs.msg import GravityRamp, JointTorques, SdfGrid
from tmd_torque_msgs.srv import LoadScenario

DEFAULT_GRASPS = "ycb_006_mustard_bottle.json"
TOL_NM = 1e-6


class Observer:
    """Collects what the suite publishes."""

    def __init__(self, node) -> None:
        self.node = node
        self.ramp: GravityRamp | None = None
        #: stamp of the first gravity_ramp that says LIFTED or SATURATED (the suite's clock)
        self.ramp_done_stamp_s: float | None = None
        self.object_pose: PoseStamped | None = None
        self.hand_pose_world: PoseStamped | None = None
        self.joint_state: JointState | None = None
        self.markers: MarkerArray | None = None
        self.torques: list[JointTorques] = []
        self.object_series: list[tuple[float, np.ndarray]] = []
        self.hand_series: list[tuple[float, np.ndarray]] = []
        self.max_effort_violation_nm = 0.0
        self.effort_names = None
        node.create_subscription(GravityRamp, "gravity_ramp", self._on_ramp, COMMANDS_QOS)
        node.create_subscription(JointTorques, "torques", self.torques.append, COMMANDS_QOS)
        node.create_subscription(PoseStamped, "object_pose", self._on_object,
                                 qos_profile_sensor_data)
        node.create_subscription(PoseStamped, "hand_pose_world", self._on_hand,
                                 qos_profile_sensor_data)
        node.create_subscription(JointState, "joint_states", self._on_js, qos_profile_sensor_data)
        node.create_subscription(MarkerArray, "contact_markers", self._on_markers,
                                 qos_profile_sensor_data)
        self.grid: SdfGrid | None = None
        node.create_subscription(SdfGrid, "sdf_grid", self._on_grid, LATCHED)
        #: arrival times (time.monotonic()) of impedance_setpoint's set-points
        self.command_times: list[float] = []
        node.create_subscription(Float64MultiArray, "hand_position_controller/commands",
                                 lambda _: self.command_times.append(time.monotonic()),
                                 COMMANDS_QOS)

    def _on_grid(self, msg):
        self.grid = msg

    def _on_ramp(self, msg):
        self.ramp = msg
        if self.ramp_done_stamp_s is None and msg.state in (GravityRamp.STATE_LIFTED,
                                                            GravityRamp.STATE_SATURATED):
            self.ramp_done_stamp_s = conv.stamp_to_s(msg.header.stamp)

    def _on_object(self, msg):
        self.object_pose = msg
        self.object_series.append((conv.stamp_to_s(msg.header.stamp),
                                   conv.pose_to_matrix(msg.pose)))

    def _on_hand(self, msg):
        self.hand_pose_world = msg
        self.hand_series.append((conv.stamp_to_s(msg.header.stamp),
                                 conv.pose_to_matrix(msg.pose)))

    def outcome(self, t0_s: float) -> EpisodeOutcome:
        t_o, T_o = zip(*self.object_series, strict=True)
        t_h, T_h = zip(*self.hand_series, strict=True)
        return episode_outcome(t_o, np.array(T_o), t_h, np.array(T_h), t0_s)

    def _on_markers(self, msg):
        if any(m.action == m.ADD for m in msg.markers):
            self.markers = msg

    def _on_js(self, msg):
        self.joint_state = msg
        effort16 = np.asarray(msg.effort, dtype=float)
        if len(effort16) == len(hand.JOINT_NAMES) and list(msg.name) == list(hand.JOINT_NAMES):
            tau12 = hand.coupling_matrix().T @ effort16  # actuator torques (j3 entries are 0)
            over = np.maximum(tau12 - hand.TAU_MAX_NM, hand.TAU_MIN_NM - tau12)
            self.max_effort_violation_nm = max(self.max_effort_violation_nm, float(over.max()))


def _call(node, client, request, timeout_s: float):
    if not client.wait_for_service(timeout_sec=timeout_s):
        raise RuntimeError(f"service {client.srv_name} not available")
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if future.result() is None:
        raise RuntimeError(f"service {client.srv_name} did not answer")
    return future.result()


def _spin_until(node, cond, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
        if cond():
            return True
    return False


def _suite_clock_s(obs: Observer) -> float | None:
    """The suite's clock (s): the stamp of the latest object pose (simulated seconds under
    bringup; None before the first pose)."""
    return obs.object_series[-1][0] if obs.object_series else None


def _spin_until_clock(node, obs: Observer, cond, clock_timeout_s: float,
                      wall_limit_s: float) -> bool:
    """Spin until ``cond()``, for at most ``clock_timeout_s`` on the suite's clock (from its
    time now, ``_suite_clock_s``) and at most ``wall_limit_s`` of wall time (a suite that
    stopped stepping). The suite's own waits (the first grid, the lift) take simulated time;
    on a busy machine the simulation runs slower than real time, and a wall-clock timeout
    would end the demo while the suite is still on time."""
    t0 = _suite_clock_s(obs)
    deadline = time.monotonic() + wall_limit_s

    def clock_out() -> bool:
        nonlocal t0
        now = _suite_clock_s(obs)
        if t0 is None:
            t0 = now
            return False
        return now is not None and now - t0 > clock_timeout_s

    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
        if cond():
            return True
        if clock_out():
            return False
    return False


def _figure(obs: Observer, obj, path: Path, title: str) -> Path:
    """The Fig. 1-like picture from the suite's topics (see the module docstring)."""
    T_w_obj = conv.pose_to_matrix(obs.object_pose.pose)
    verts = (T_w_obj[:3, :3] @ obj.mesh.vertices.T).T + T_w_obj[:3, 3]
    T_w_hand = conv.pose_to_matrix(obs.hand_pose_world.pose)
    q12 = conv.joint_state_positions(obs.joint_state, hand.ACTUATED_JOINT_NAMES)
    poses = HandKinematics().link_poses(q12)

    def world(name):
        R, p = poses[name]
        return T_w_hand[:3, :3] @ p + T_w_hand[:3, 3]

    segments = []
    for finger in hand.FINGER_NAMES:
        chain = [f"{finger}_l{k}" for k in range(4)] + [f"{finger}_tip"]
        pts = [world(n) for n in chain]
        segments += list(zip(pts[:-1], pts[1:], strict=True))
    forces = []
    scale = None
    for m in (obs.markers.markers if obs.markers else []):
        if m.action != m.ADD or len(m.points) != 2:
            continue
        p0 = np.array([m.points[0].x, m.points[0].y, m.points[0].z])
        p1 = np.array([m.points[1].x, m.points[1].y, m.points[1].z])
        scale = scale or _marker_scale()
        forces.append(FingerForce(m.text or f"id{m.id}", p0, (p1 - p0) / scale))
    palm = hand.default_hand().palm
    corners_hand = np.array(list(itertools.product(*zip(palm.box_min_m, palm.box_max_m,
                                                         strict=True))))
    palm_world = (T_w_hand[:3, :3] @ corners_hand.T).T + T_w_hand[:3, 3]
    return save_grasp_figure(path, vertices_world_m=verts, faces=obj.mesh.faces,
                             segments_world_m=segments, forces=forces, title=title,
                             boxes_world_m=[palm_world])


def _object_shift_in_hand_mm(obs: Observer, i0: int, i1: int | None = None) -> float | None:
    """Largest translation (mm) of the object in the hand frame over the samples [i0, i1) of
    the pose series, relative to the first (None: no samples)."""
    n = min(len(obs.object_series), len(obs.hand_series))
    rows = range(i0, n if i1 is None else min(i1, n))
    if len(rows) < 1:
        return None
    p = [(np.linalg.inv(obs.hand_series[i][1]) @ obs.object_series[i][1])[:3, 3] for i in rows]
    return round(1e3 * float(np.max(np.linalg.norm(np.array(p) - p[0], axis=1))), 2)


#: set-points published before the deactivation completed may still be taken by this process
#: this long after it (in flight, or queued while it was busy) (s)
IN_FLIGHT_S = 0.3


def _pause(node, obs: Observer, lifecycle: LifecycleClient, pause_s: float,
           hold_s: float) -> dict:
    """Deactivate impedance_setpoint for ``pause_s`` mid-hold, reactivate it, hold ``hold_s``
    (module docstring, step 3)."""
    n_series = len(obs.object_series)
    t_off = time.monotonic()
    lifecycle.transition("impedance_setpoint", "deactivate")
    t_inactive = time.monotonic()  # the node answered: inactive from here
    _spin_until(node, lambda: False, pause_s)
    while_inactive = sum(1 for t in obs.command_times if t > t_inactive + IN_FLIGHT_S)
    n_off = len(obs.object_series)
    t_on = time.monotonic()
    lifecycle.transition("impedance_setpoint", "activate")
    resumed = _spin_until(node, lambda: any(t > t_on for t in obs.command_times), 10.0)
    _spin_until(node, lambda: False, hold_s)
    return {"inactive_s": round(t_on - t_off, 2),
            "set_points_while_inactive": while_inactive,
            "resumed": resumed,
            "set_points_after_reactivation": sum(1 for t in obs.command_times if t > t_on),
            "object_shift_in_hand_mm": {
                "inactive": _object_shift_in_hand_mm(obs, n_series, n_off),
                "after_reactivation": _object_shift_in_hand_mm(obs, n_off)},
            "ok": bool(while_inactive == 0 and resumed)}


def _marker_scale() -> float:
    """The sim bridge's marker scale (m per N): its installed configuration's override if it
    sets one, else the default of its parameter schema (``ros/params/sim_bridge.yaml``)."""
    import yaml

    from tmd_torque.ros.parameters import load_schema
    from tmd_torque.ros.suite import node_section

    name = "marker_scale_m_per_n"
    cfg = Path(get_package_share_directory("tmd_torque")) / "config" / "sim_bridge.yaml"
    own = (yaml.safe_load(cfg.read_text()) or {}).get(node_section("sim_bridge"), {})
    value = (own.get("ros__parameters") or {}).get(name)
    return float(load_schema("sim_bridge")[name].default if value is None else value)


def _quantile_ms(torques, q: float):
    """The q-th percentile of the predictor's compute time over the torque messages (ms)."""
    t = [m.compute_time_s for m in torques]
    return round(1e3 * float(np.percentile(t, q)), 3) if t else None


#: the latency goals of torque_predictor in the running suite (ms, p99 over the whole run from
#: its first message): a new grid (encoder + contact field + the first step), a torque message
#: on the cached grid (docs/EVALUATION.md, Latency)
LATENCY_GOALS_MS = {"new_grid_p99_ms": 2.0, "cached_grid_p99_ms": 0.5}


def latency_summary(new_grid: dict | None, compute_times_s) -> dict:
    """The goals' numbers (ms) from the node's ``new_grid_latency`` summary ({"n", "p50_ms",
    "p99_ms"}) and the ``compute_time_s`` of every torque message of the run, with the goals
    and whether each p99 is below its goal (None without data)."""
    ng = new_grid or {}
    t = np.asarray(list(compute_times_s), dtype=float) * 1e3

    def q(p):
        return round(float(np.percentile(t, p)), 3) if t.size else None

    out = {"new_grid_p50_ms": ng.get("p50_ms"), "new_grid_p99_ms": ng.get("p99_ms"),
           "new_grids": ng.get("n"), "cached_grid_p50_ms": q(50), "cached_grid_p99_ms": q(99),
           "cached_grid_max_ms": q(100), "torque_messages": int(t.size)}
    out["goals_ms"] = dict(LATENCY_GOALS_MS)
    out["goals_met"] = {k: None if out[k] is None else bool(out[k] < goal)
                        for k, goal in LATENCY_GOALS_MS.items()}
    return out


class PredictorLatency:
    """torque_predictor's compute times over the whole run, the numbers of its latency goals:
    a step on the cached grid (each ``torques`` message's ``compute_time_s``, all of them from
    the first) and a new grid (encoder, contact field, features and head: the node's
    ``new_grid_latency`` on /diagnostics, over every grid since its configure)."""

    def __init__(self, node) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        from tmd_torque.ros.diagnostics import DIAGNOSTICS_READER_QOS, DIAGNOSTICS_TOPIC
        from tmd_torque.ros.torque_predictor_node import STATUS_WHAT

        ns = node.get_namespace().strip("/")  # the suite's (the status is named with it)
        self.name = f"{ns + '/' if ns else ''}torque_predictor: {STATUS_WHAT}"
        self.new_grid: dict | None = None
        self.reports = 0
        node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diagnostics,
                                 DIAGNOSTICS_READER_QOS)

    def _on_diagnostics(self, msg) -> None:
        from tmd_torque.ros.diagnostics import diagnostic_to_dict, find_status

        status = find_status(msg, self.name)
        if status is not None:
            content = diagnostic_to_dict(status, {"new_grid_latency": dict | None})
            if content.get("new_grid_latency") is not None:
                self.new_grid = content["new_grid_latency"]
                self.reports += 1

    def summary(self, node, torques) -> dict:
        """The goals' numbers (ms); waits for one more report of the node (about 1 s) so that
        its new-grid numbers include the last grids."""
        seen = self.reports
        _spin_until(node, lambda: self.reports > seen, 2.5)
        return latency_summary(self.new_grid, [m.compute_time_s for m in torques])


def init_ros(ros_args: list[str], signal_handlers: bool = True) -> None:
    """``rclpy.init`` of the demo's (default) context. ``signal_handlers`` false: without
    rclpy's SIGINT/SIGTERM handlers, for a caller that handles the signals itself (bringup):
    rclpy's handler shuts down *every* context of the process, from another thread, so under
    bringup a Ctrl-C in the demo would also take down bringup's lifecycle manager before it
    could deactivate the managed nodes (and land in a spin as the context goes)."""
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=["grasp_lift_demo", *ros_args],
               signal_handler_options=None if signal_handlers else SignalHandlerOptions.NO)


def main(argv=None, *, signal_handlers: bool = True) -> int:
    """The demo (module docstring); returns the exit status. ``signal_handlers``: see
    ``init_ros`` (bringup passes False). Stopped by Ctrl-C or SIGTERM with rclpy's handlers,
    it prints its result with the error ``stopped by a signal`` and returns 1."""
    from rclpy.executors import ExternalShutdownException

    parser = argparse.ArgumentParser(prog="grasp_lift_demo", description=__doc__.splitlines()[0])
    parser.add_argument("--grasp-file", default=None,
                        help=f"grasp file (default: share/tmd_torque/grasps/{DEFAULT_GRASPS})")
    parser.add_argument("--index", type=int, default=0, help="grasp index in the file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--hold-s", type=float, default=2.0,
                        help="keep holding (and lifting) this long after the lift (s, on the "
                             "suite's clock: simulated seconds under bringup)")
    parser.add_argument("--pause-s", type=float, default=0.0,
                        help="after the hold, deactivate impedance_setpoint this long and "
                             "reactivate it (0: no pause)")
    parser.add_argument("--timeout-s", type=float, default=40.0,
                        help="the longest wait for the first torques and for the lift (s, on "
                             "the suite's clock: simulated seconds under bringup)")
    parser.add_argument("--wall-timeout-s", type=float, default=600.0,
                        help="the longest wall time any of those waits may take (s: a suite "
                             "that stopped stepping)")
    parser.add_argument("--out", default="out", help="folder for the picture")
    # ROS arguments last (``--ros-args -r __ns:=/left``: the demo in the suite's namespace)
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = argv[argv.index("--ros-args"):] if "--ros-args" in argv else []
    args = parser.parse_args(argv[:len(argv) - len(ros_args)])

    grasp_file = args.grasp_file or os.path.join(
        get_package_share_directory("tmd_torque"), "grasps", DEFAULT_GRASPS)
    grasp = load_grasps(grasp_file)[args.index]
    obj = load_object(grasp.object_spec)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)

    init_ros(ros_args, signal_handlers)
    node = rclpy.create_node("tmd_grasp_lift_demo")
    obs = Observer(node)
    latency = PredictorLatency(node)
    result: dict = {"ok": False, "object": obj.spec, "grasp_file": grasp_file,
                    "grasp_index": args.index}
    lifecycle = LifecycleClient(node, lambda future, timeout_s: rclpy.spin_until_future_complete(
        node, future, timeout_sec=timeout_s))
    try:
        result["lifecycle"] = lifecycle.bring_up(MANAGED_NODES)
        req = LoadScenario.Request(grasp_file=os.path.abspath(grasp_file),
                                   grasp_index=args.index, seed=args.seed)
        res = _call(node, node.create_client(LoadScenario, "sim_bridge/load_scenario"), req, 60.0)
        if not res.success:
            raise RuntimeError(f"load_scenario failed: {res.message}")
        for srv in ("reset_ramp", "start_ramp"):
            r = _call(node, node.create_client(Trigger, f"impedance_setpoint/{srv}"),
                      Trigger.Request(), 10.0)
            if not r.success:
                raise RuntimeError(f"{srv} failed: {r.message}")
        # the reference pose: object in the hand frame when the first torques arrive (the
        # ramp holds its estimate until then: impedance_setpoint's ramp.wait_for_torques)
        n_before = len(obs.torques)
        t_wait = time.monotonic()
        if not _spin_until_clock(node, obs, lambda: len(obs.torques) > n_before
                                 and obs.object_series and obs.hand_series,
                                 args.timeout_s, args.wall_timeout_s):
            raise RuntimeError(
                f"no torques from torque_predictor after the ramp started ({args.timeout_s} s "
                f"on the suite's clock, {time.monotonic() - t_wait:.1f} s wall)")
        result["time_to_first_torques_s"] = round(time.monotonic() - t_wait, 2)
        t0_s = conv.stamp_to_s(obs.torques[n_before].header.stamp)
        t_start = time.monotonic()
        done = _spin_until_clock(node, obs, lambda: obs.ramp is not None and obs.ramp.state in (
            GravityRamp.STATE_LIFTED, GravityRamp.STATE_SATURATED), args.timeout_s,
            args.wall_timeout_s)
        t_lift = time.monotonic() - t_start
        # hold on the suite's clock (the simulation's under bringup): hold_s of simulated
        # lift, however slowly the simulation runs on this machine
        t_hold_end = (obs.ramp_done_stamp_s if obs.ramp_done_stamp_s is not None
                      else t0_s) + args.hold_s
        _spin_until(node, lambda: obs.object_series[-1][0] >= t_hold_end,
                    args.wall_timeout_s)
        pause = _pause(node, obs, lifecycle, args.pause_s, args.hold_s) \
            if args.pause_s > 0 else None
        outcome = obs.outcome(t0_s)
        # lifted: the ramp saw the lift, the arm rose, and the object came along with the hand
        lifted = bool(done and obs.ramp.state == GravityRamp.STATE_LIFTED and outcome.lifted)
        tau = np.array([t.effort_nm for t in obs.torques]) if obs.torques else np.zeros((0, 12))
        within = bool(len(tau) and np.all(tau <= hand.TAU_MAX_NM + TOL_NM)
                      and np.all(tau >= hand.TAU_MIN_NM - TOL_NM)
                      and obs.max_effort_violation_nm <= TOL_NM)
        picture = _figure(obs, obj, out_dir / "grasp_lift.png",
                          f"{obj.name}: F_g estimate {obs.ramp.f_g_estimate_n:.2f} N, "
                          f"true weight {obj.weight_n:.2f} N")
        result.update({
            "ok": lifted and within and (pause is None or pause["ok"]),
            "lifted": lifted,
            "ramp_state": {0: "idle", 1: "ramping", 2: "lifted", 3: "saturated"}[obs.ramp.state],
            "ramp_reason": obs.ramp.reason,
            "time_to_lift_s": round(t_lift, 2),
            # the same on the suite's clock (the simulation's under bringup: use_sim_time)
            "time_to_lift_clock_s": None if obs.ramp_done_stamp_s is None
            else round(obs.ramp_done_stamp_s - t0_s, 3),
            "f_g_estimate_n": round(obs.ramp.f_g_estimate_n, 3),
            "true_weight_n": round(obj.weight_n, 3),
            "estimate_minus_weight_n": round(obs.ramp.f_g_estimate_n - obj.weight_n, 3),
            **{k: v for k, v in outcome.to_dict().items() if k != "lifted"},
            "predictor": obs.torques[-1].predictor if obs.torques else None,
            "torque_messages": len(obs.torques),
            "predictor_compute_p50_ms": _quantile_ms(obs.torques, 50),
            "predictor_compute_p99_ms": _quantile_ms(obs.torques, 99),
            "predictor_latency": latency.summary(node, obs.torques),
            "max_abs_tau_nm": round(float(np.abs(tau).max()), 3) if len(tau) else None,
            "torques_within_limits": within,
            "picture": str(picture),
            **({} if pause is None else {"pause": pause}),
            "sdf_grid": None if obs.grid is None else {
                "source": obs.grid.source,
                "size": [obs.grid.size_x, obs.grid.size_y, obs.grid.size_z],
                "occupied_voxels": int(np.sum(np.asarray(obs.grid.data) < 0.0))},
        })
    except (KeyboardInterrupt, ExternalShutdownException):
        result["error"] = "stopped by a signal"
    except RuntimeError as err:
        # with the context down (rclpy's signal handler, landing in a spin: RCLError, or
        # pybind11's RuntimeError from take_message) it is the same stop by a signal
        result["error"] = str(err) if rclpy.ok() else "stopped by a signal"
    finally:
        node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RuntimeError:  # "rcl_shutdown already called": the signal's shutdown won the race
            pass
    print(json.dumps(result, indent=2), flush=True)
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
