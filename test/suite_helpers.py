"""Helpers for tests that run the node suite as separate processes over real DDS.

``SuiteProcesses`` starts the installed node executables (found like `ros2 run`, with their
installed configuration: ``tmd_torque.ros.bringup.executable_path`` / ``config_path``), keeps
each node's output, and can SIGKILL and restart one node. ``SuiteObserver`` is a test-side rclpy
node spinning in a background thread that records what the suite publishes, checks every
torque against the hand's limits and offers service calls and rogue publishers.

Torque checks (ARCHITECTURE.md): the sim's ``joint_states.effort`` holds the actuator torque at
the 12 actuated joints and 0 at the coupled distal joints, so the actuator torques are
tau_act = C^T effort16 (C the 16x12 coupling matrix); every tau_act and every ``torques`` message
of the real predictor must lie in [TAU_MIN_NM, TAU_MAX_NM].
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import Log
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from tmd_torque.hand import description as hand
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.bringup import config_path, executable_path, stop_processes
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque.ros.sim_bridge_node import STATUS_TYPES, STATUS_WHAT
from tmd_torque.ros.suite import SHARED_CONFIG
from tmd_torque_msgs.msg import GravityRamp, JointTorques
from tmd_torque_msgs.srv import LoadScenario, PredictTorques

#: the suite the fault tests run (the voxelizer is left out: the scaled baseline needs no grid)
FAULT_SUITE = (("sim_bridge", "sim_bridge.yaml"),
               ("impedance_setpoint", "impedance_setpoint.yaml"),
               ("torque_predictor", "torque_predictor.yaml"))
#: arguments every start of a node gets after its config: the fault tests run the scaled
#: baseline (its torques are checked exactly and it needs no grid), not the config's default
#: (the network, which needs the voxelizer's grid); node-qualified, see bringup
BASE_ARGS = {"torque_predictor": ["-p", "torque_predictor:predictor:=baseline_scaled"]}
#: the fault tests' rogue publishers (``SuiteObserver(rogues=True)``) test the value checks
#: *behind* the pin (what a pinned but faulty sender's messages meet): there the nodes run with
#: pinning off; test_ros_suite_pinning.py runs the suite pinned and tests the pin itself
UNPINNED_ARGS = {exe: ["-p", f"{exe}:pin_publishers:=false"]
                 for exe in ("sim_bridge", "impedance_setpoint", "torque_predictor")}
#: predictor name the test's rogue torque messages carry (the observer ignores them in the checks)
ROGUE = "rogue_fault_test"
#: numerical slack of the limit checks (N m)
TOL_NM = 1e-6
C_16x12 = hand.coupling_matrix()
#: /rosout is published reliable + transient local (depth 1000): a transient-local reader also
#: gets the lines a node logged before discovery matched it (its start line)
ROSOUT_QOS = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _collect(stream, lines: list[str]) -> None:
    for line in iter(stream.readline, ""):
        lines.append(line)


class SuiteProcesses:
    """The node processes, started as `ros2 run tmd_torque <exe> --ros-args --params-file ...`."""

    def __init__(self, nodes=FAULT_SUITE, pinned: bool = False) -> None:
        self.configs = dict(nodes)
        self.pinned = pinned
        self.procs: dict[str, subprocess.Popen] = {}
        self.output: dict[str, list[str]] = {}
        try:
            for exe in self.configs:
                self.start(exe)
        except BaseException:  # a failed start: stop the ones started already
            self.stop()
            raise

    def start(self, exe: str, extra_args: list[str] | None = None) -> subprocess.Popen:
        if exe in self.procs and self.procs[exe].poll() is None:
            raise RuntimeError(f"{exe} is still running")
        cmd = [executable_path(exe), "--ros-args", "--params-file", config_path(SHARED_CONFIG),
               "--params-file", config_path(self.configs[exe]), *BASE_ARGS.get(exe, []),
               *([] if self.pinned else UNPINNED_ARGS.get(exe, [])), *(extra_args or [])]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                bufsize=1, env=dict(os.environ))
        lines = self.output.setdefault(exe, [])
        lines.append(f"--- started pid {proc.pid}: {' '.join(cmd[1:])}\n")
        threading.Thread(target=_collect, args=(proc.stdout, lines), daemon=True).start()
        self.procs[exe] = proc
        return proc

    def kill(self, exe: str) -> None:
        """SIGKILL (no clean shutdown, like a crash) and reap."""
        proc = self.procs[exe]
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)

    def alive(self, exe: str) -> bool:
        return self.procs[exe].poll() is None

    def tail(self, n: int = 15) -> str:
        return "".join(f"[{exe}] {line}" for exe, lines in self.output.items()
                       for line in lines[-n:])

    def stop(self, timeout_s: float = 5.0) -> None:
        """SIGINT, SIGTERM, SIGKILL (bringup's ``stop_processes``): every node ended and reaped."""
        stop_processes(self.procs.values(), timeout_s)


def T_hand_object(msg: PoseStamped) -> np.ndarray:
    """4x4 T_hand_object from a ``hand_pose`` message (T_object_hand, position + xyzw)."""
    p, o = msg.pose.position, msg.pose.orientation
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()
    T[:3, 3] = [p.x, p.y, p.z]
    return np.linalg.inv(T)


class SuiteObserver:
    """Test-side node (own thread) recording the suite's topics; times are time.monotonic()."""

    def __init__(self, rogues: bool = True) -> None:
        self.node = rclpy.create_node("fault_test_observer")
        self.lock = threading.Lock()
        self.js: list[tuple[float, np.ndarray, np.ndarray]] = []  # (t, q12, tau_act12)
        self.js_stamps: list[tuple[float, float]] = []  # (t, header stamp (s))
        #: time.time() - time.monotonic(): a wall-clock stamp -> this observer's time axis
        self.wall_minus_mono_s = time.time() - time.monotonic()
        self.torques: list[tuple[float, JointTorques]] = []
        self.commands: list[tuple[float, np.ndarray]] = []
        self.status: list[tuple[float, dict]] = []  # sim_bridge's, rebuilt from /diagnostics
        self.status_levels: list[tuple[float, bytes, str]] = []  # (t, level, message)
        self.rosout: list[tuple[float, str, str]] = []  # (t, logger name, text)
        self.hand_pose: list[tuple[float, np.ndarray]] = []  # (t, T_hand_object)
        self.ramp: GravityRamp | None = None
        self.effort_violations: list[tuple[float, float]] = []  # (t, excess N m)
        self.torque_violations: list[tuple[float, float]] = []
        self.bad_commands: list[tuple[float, str]] = []
        #: every node's pin status (tmd_torque.ros.pinning): (t, status name, level, message)
        self.pin_status: list[tuple[float, str, bytes, str]] = []
        sub = self.node.create_subscription
        sub(JointState, "joint_states", self._on_js, qos_profile_sensor_data)
        sub(JointTorques, "torques", self._on_torques, COMMANDS_QOS)
        sub(Float64MultiArray, "hand_position_controller/commands", self._on_command,
            COMMANDS_QOS)
        sub(GravityRamp, "gravity_ramp", self._on_ramp, COMMANDS_QOS)
        sub(DiagnosticArray, diag.DIAGNOSTICS_TOPIC, self._on_diagnostics,
            diag.DIAGNOSTICS_READER_QOS)
        sub(PoseStamped, "hand_pose", self._on_hand_pose, qos_profile_sensor_data)
        sub(PoseStamped, "hand_pose_world", self._on_hand_pose_world, qos_profile_sensor_data)
        self.R_world_hand: np.ndarray | None = None
        sub(Log, "/rosout", self._on_log, ROSOUT_QOS)
        # rogue publishers and the clients, created before the executor thread starts
        pub = self.node.create_publisher
        if rogues:
            self.rogue_torques = pub(JointTorques, "torques", COMMANDS_QOS)
            self.rogue_js = pub(JointState, "joint_states", qos_profile_sensor_data)
            self.rogue_commands = pub(Float64MultiArray, "hand_position_controller/commands",
                                      COMMANDS_QOS)
        self.lifted_pub = pub(Bool, "object_lifted", COMMANDS_QOS)
        cli = self.node.create_client
        self.clients = {
            "load_scenario": cli(LoadScenario, "sim_bridge/load_scenario"),
            "predict_torques": cli(PredictTorques, "predict_torques"),
            **{s: cli(Trigger, f"impedance_setpoint/{s}")
               for s in ("start_ramp", "reset_ramp", "latch")},
        }
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self._running = True
        self.thread.start()

    def _spin(self) -> None:
        while self._running and rclpy.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._running = False
        self.thread.join(timeout=5)
        self.executor.remove_node(self.node)
        self.node.destroy_node()

    # -- callbacks ---------------------------------------------------------------------------
    def _on_js(self, msg: JointState) -> None:
        t = time.monotonic()
        if list(msg.name) != list(hand.JOINT_NAMES) or len(msg.effort) != len(hand.JOINT_NAMES):
            return  # the test's own injected joint states (12 actuated names, no effort)
        q16 = np.asarray(msg.position, dtype=float)
        tau_act = C_16x12.T @ np.asarray(msg.effort, dtype=float)
        q12 = q16[[hand.JOINT_NAMES.index(n) for n in hand.ACTUATED_JOINT_NAMES]]
        excess = float(np.max(np.maximum(tau_act - hand.TAU_MAX_NM, hand.TAU_MIN_NM - tau_act)))
        stamp_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        with self.lock:
            self.js.append((t, q12, tau_act))
            self.js_stamps.append((t, stamp_s))
            if not np.all(np.isfinite(tau_act)) or excess > TOL_NM:
                self.effort_violations.append((t, excess))

    def _on_torques(self, msg: JointTorques) -> None:
        t = time.monotonic()
        with self.lock:
            self.torques.append((t, msg))
            if msg.predictor == ROGUE:
                return
            tau = np.asarray(msg.effort_nm, dtype=float)
            idx = [list(msg.joint_names).index(n) for n in hand.ACTUATED_JOINT_NAMES]
            tau = tau[idx]
            excess = float(np.max(np.maximum(tau - hand.TAU_MAX_NM, hand.TAU_MIN_NM - tau)))
            if not np.all(np.isfinite(tau)) or excess > TOL_NM:
                self.torque_violations.append((t, excess))

    def _on_command(self, msg: Float64MultiArray) -> None:
        t = time.monotonic()
        q_d = np.asarray(msg.data, dtype=float)
        with self.lock:
            self.commands.append((t, q_d))
            if q_d.shape != (hand.N_ACTUATED,) or not np.all(np.isfinite(q_d)):
                self.bad_commands.append((t, repr(q_d.tolist())))

    def _on_ramp(self, msg: GravityRamp) -> None:
        self.ramp = msg

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """sim_bridge's status: the same dict its key-values were made from; every node's pin
        status."""
        for st in msg.status:
            if st.name.endswith(": input publishers"):
                with self.lock:
                    self.pin_status.append((time.monotonic(), st.name, st.level, st.message))
        status = diag.find_status(msg, f"sim_bridge: {STATUS_WHAT}")
        if status is None:
            return
        t = time.monotonic()
        content = diag.diagnostic_to_dict(status, STATUS_TYPES)
        with self.lock:
            self.status.append((t, content))
            self.status_levels.append((t, status.level, status.message))

    def _on_hand_pose(self, msg: PoseStamped) -> None:
        with self.lock:
            self.hand_pose.append((time.monotonic(), T_hand_object(msg)))

    def _on_hand_pose_world(self, msg: PoseStamped) -> None:
        o = msg.pose.orientation
        self.R_world_hand = Rotation.from_quat([o.x, o.y, o.z, o.w]).as_matrix()

    def _on_log(self, msg: Log) -> None:
        with self.lock:
            self.rosout.append((time.monotonic(), msg.name, msg.msg))

    # -- queries ---------------------------------------------------------------------------
    def since(self, name: str, t0: float, t1: float = float("inf")) -> list:
        with self.lock:
            return [row for row in getattr(self, name) if t0 <= row[0] < t1]

    def last(self, name: str):
        with self.lock:
            rows = getattr(self, name)
            return rows[-1] if rows else None

    def wait_for(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if cond():
                return True
            time.sleep(0.01)
        return bool(cond())

    def mode(self) -> str | None:
        row = self.last("status")
        return None if row is None else row[1]["mode"]

    def logs(self, node_name: str, contains: str, t0: float) -> list[str]:
        return [text for t, name, text in self.since("rosout", t0)
                if name == node_name and contains in text]

    def wait_log(self, node_name: str, contains: str, t0: float, timeout_s: float = 2.5) -> bool:
        """A /rosout line of ``node_name`` containing ``contains`` since t0 (waits: the nodes'
        warnings are throttled to one a second per call site)."""
        return self.wait_for(lambda: bool(self.logs(node_name, contains, t0)), timeout_s)

    def drained(self, t: float, timeout_s: float = 3.0) -> float:
        """When this observer had received what the suite published up to time ``t``: the
        receipt time of the first joint state stamped after ``t`` (sim_bridge stamps them with
        the wall clock when it publishes them). On a loaded machine the observer's executor
        lags: torques published before a kill were seen received a second after it. Waits up
        to ``timeout_s`` for such a joint state; ``t`` itself if none comes (sim_bridge down,
        or stamped with the sim clock)."""
        t_wall = t + self.wall_minus_mono_s

        def first():
            with self.lock:
                return next((tr for tr, ts in self.js_stamps
                             if ts > t_wall and abs(ts - (tr + self.wall_minus_mono_s)) < 60.0),
                            None)
        self.wait_for(lambda: first() is not None, timeout_s)
        return max(t, first() or t)

    def torques_published(self, t0: float, t1: float = float("inf")) -> list[JointTorques]:
        """The suite's torque messages by their header stamp (the predictor's wall-clock
        publishing time) in [t0, t1) on this observer's time axis, whenever they arrived."""
        return [m for _, m in self.real_torques(-float("inf"))
                if t0 <= m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                - self.wall_minus_mono_s < t1]

    def real_torques(self, t0: float, t1: float = float("inf")) -> list[tuple[float, JointTorques]]:
        return [(t, m) for t, m in self.since("torques", t0, t1) if m.predictor != ROGUE]

    def object_motion_mm(self, t0: float, t1: float) -> tuple[float, float]:
        """The object's motion in the hand over [t0, t1) relative to its pose at t0 (from
        ``hand_pose`` = T_object_hand): (largest translation (mm), largest drop (mm), i.e. fall
        along world -z relative to the hand, with R_world_hand from ``hand_pose_world``; the arm
        only translates, so R_world_hand is constant)."""
        rows = self.since("hand_pose", t0, t1)
        if not rows or self.R_world_hand is None:
            raise AssertionError("no hand_pose / hand_pose_world received in the window")
        d_hand_m = np.array([T[:3, 3] for _, T in rows]) - rows[0][1][:3, 3]
        drop_m = -(d_hand_m @ self.R_world_hand.T)[:, 2]
        return (1e3 * float(np.max(np.linalg.norm(d_hand_m, axis=1))),
                1e3 * float(max(0.0, np.max(drop_m))))

    def assert_within_limits(self, t0: float, require_js: bool = True,
                             rogue_commands: tuple[float, float] | None = None) -> None:
        """Every real torque message and every measured actuator torque since t0 within limits,
        every set-point finite with 12 values (except all-NaN ones the test itself sent straight
        at the hand within the ``rogue_commands`` window (t_a, t_b))."""
        assert not self.since("torque_violations", t0), self.since("torque_violations", t0)[:5]
        assert not self.since("effort_violations", t0), self.since("effort_violations", t0)[:5]
        bad = self.since("bad_commands", t0)
        if rogue_commands is not None:
            nan12 = repr(np.full(hand.N_ACTUATED, np.nan).tolist())
            bad = [(t, r) for t, r in bad if not (rogue_commands[0] <= t < rogue_commands[1]
                                                  and r == nan12)]
        assert not bad, bad[:5]
        if require_js:
            assert self.since("js", t0), "no joint states from the sim since t0"

    # -- actions ---------------------------------------------------------------------------
    #: services whose request may be sent twice with the effect of once (a Trigger that only
    #: resets or latches, a prediction): ``call`` resends them every RESEND_S without an answer.
    #: After a server restarts, the client's availability check can pass while the server's
    #: reply writer has not yet matched the client's reader; that reply is then lost for good
    #: (seen once under heavy load: reset_ramp unanswered for 30 s).
    IDEMPOTENT = frozenset({"reset_ramp", "latch", "predict_torques"})
    RESEND_S = 5.0

    def call(self, name: str, request=None, timeout_s: float = 30.0):
        client = self.clients[name]
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise AssertionError(f"service {client.srv_name} not available")
        request = request if request is not None else Trigger.Request()
        deadline = time.monotonic() + timeout_s
        sent = 0
        while True:
            future = client.call_async(request)
            sent += 1
            resend_at = time.monotonic() + (self.RESEND_S if name in self.IDEMPOTENT
                                            else timeout_s)
            while not future.done() and time.monotonic() < min(deadline, resend_at):
                time.sleep(0.005)
            if future.done():
                return future.result()
            client.remove_pending_request(future)
            if time.monotonic() >= deadline:
                raise AssertionError(f"service {client.srv_name} did not answer in {timeout_s} s "
                                     f"({sent} request(s) sent)")

    def stamp(self, offset_s: float = 0.0):
        t_ns = self.node.get_clock().now().nanoseconds + int(offset_s * 1e9)
        return Time(nanoseconds=t_ns).to_msg()

    def publish_rogue_torques(self, tau_nm, stamp_offset_s: float = 0.0) -> None:
        msg = JointTorques()
        msg.header.stamp = self.stamp(stamp_offset_s)
        msg.joint_names = list(hand.ACTUATED_JOINT_NAMES)
        msg.effort_nm = [float(v) for v in tau_nm]
        msg.f_g_n = 1.0
        msg.predictor = ROGUE
        self.rogue_torques.publish(msg)

    def publish_joint_state(self, q12, stamp_offset_s: float = 0.0) -> None:
        msg = JointState()
        msg.header.stamp = self.stamp(stamp_offset_s)
        msg.name = list(hand.ACTUATED_JOINT_NAMES)
        msg.position = [float(v) for v in q12]
        self.rogue_js.publish(msg)
