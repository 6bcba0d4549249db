"""sim_bridge: the MuJoCo simulated hand (``tmd_torque.sim.bridge``) standing in for the real one.

On start (and on ``~/load_scenario``) it runs the paper's protocol up to the closed grasp (Sec.
V-A: object on the table, approach, fingers closing in the last 2 cm) and then simulates live:
the 12 joint impedance actuators track the latest position set-points (Eq. 8 is applied by the
impedance_setpoint node: q_d = tau / k_p + q_m), the arm lifts with the gravity ramp's estimate
as its lifting force (Sec. V-D; the object rises only when the estimate exceeds its weight and
the grasp holds), and a simulated depth camera sees the object.

Subscribes
    ``hand_position_controller/commands`` (std_msgs/Float64MultiArray, reliable, depth 50):
        12 set-points q_d (rad), ACTUATED_JOINT_NAMES order (a ros2_control forward position
        controller's input). NaN/inf, a wrong length or a set-point more than
        ``tmd_torque.bounds.SETPOINT_REJECT_MARGIN_RAD`` outside the joint range: rejected,
        logged, counted in ``self.rejections['command']``; they never reach the actuators.
        Within that, set-points are clamped into the joint range +- tau_max / k_p
        (``bounds.limit_setpoints``; counted in ``self.rejections['command_clamped']``), so
        MuJoCo never sees a huge control.
    ``gravity_ramp`` (tmd_torque_msgs/GravityRamp, reliable, depth 50): ``f_g_estimate_n`` is
        the arm's lifting force while the state is RAMPING, LIFTED or SATURATED (else 0);
        outside ``bounds.FORCE_N``: rejected. Every callback takes all messages waiting (the
        latest wins), also between the chunks of a tick (Timing, below).
Publishes
    ``joint_states`` (sensor_msgs/JointState, reliable, depth 10, as joint_state_broadcaster
        publishes) at ``joint_state_rate_hz``: the 16 JOINT_NAMES with position (rad), velocity
        (rad/s), effort (N m: the actuator torque
        at the 12 actuated joints, 0 at the coupled distal joints f{i}_j3, see
        ``tmd_torque.sim.bridge``).
    ``hand_epoch`` (tmd_torque_msgs/HandEpoch, latched): the hand's epoch (below), published at
        start and at every (re)load.
    ``object_pose`` (geometry_msgs/PoseStamped, sensor-data QoS, frame ``world_frame``): the
        object frame in the world.
    ``lift_pose`` (geometry_msgs/PoseStamped, sensor-data QoS, frame ``world_frame``): the
        same pose; its rise in z is the measured lift of the impedance node's ramp.
    ``hand_pose`` (geometry_msgs/PoseStamped, sensor-data QoS, frame ``object_frame``): the hand
        (palm) in the object frame, T_object_hand (what the predictor needs).
    ``hand_pose_world`` (geometry_msgs/PoseStamped, sensor-data QoS, frame ``world_frame``):
        the hand (palm) in the world (for the voxelizer's T_W_hand).
    ``points`` (sensor_msgs/PointCloud2, sensor-data QoS, frame ``world_frame``) at
        ``point_cloud_rate_hz``: x, y, z FLOAT32 hits of the depth camera on the object (and
        on the table top with ``camera.include_table``; never on the hand).
    ``contact_markers`` (visualization_msgs/MarkerArray, reliable, depth 1) at
        ``markers_rate_hz``: an arrow per finger (and the palm) with its summed contact force
        on the object, ``marker_scale_m_per_n`` metres per newton.
    ``~/scenario`` (std_msgs/String, latched): JSON of the loaded scenario (object spec, mass,
        seed, the grasp itself, q_closed), published on every load: recorded with an episode
        so that it can be replayed.
    ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, reliable, depth 1, as ros2's
        diagnostic_updater publishes; ``tmd_torque.ros.diagnostics``) at ``status_rate_hz``
        (wall time) and on every change of mode: one DiagnosticStatus named
        ``"<node name>: simulated hand"`` (``sim_bridge: simulated hand``; in a namespace the
        name with it, ``left/sim_bridge: simulated hand``, so that two hands differ), hardware_id
        ``tmd_hand`` (the hand model's name), message ``"<mode>: <reason>"`` plus what raised
        the level, and the status as key-values (``STATUS_TYPES``: ``epoch``, ``loading``,
        ``mode`` (``commanded`` or ``hold``), ``reason``, times, ``rejections`` (JSON object of
        counts since start), ``overruns``, lift force and height, table state, ``scenario``
        (JSON), ``ramp_state``, ``command_age_s`` (input freshness), ``tick_latency`` (p50 /
        p99 of a stepping tick, ms)). Level (``status_level``):
        ERROR  hold after a fault (a hold other than the one before a scenario's first
               set-point) while the arm's lifting force is on: the object hangs in a hand
               that no one commands; or a non-finite time, lift force or height;
        WARN   hold after a fault (the watchdog fired while a gravity ramp runs, or with a
               lifting force on); or a rejection count or ``overruns``
               grew since the previous report (so a burst of bad messages shows for one
               report; the counts themselves stay in the key-values);
        OK     otherwise: commanded, the hold before a scenario's first set-point
               (``HOLD_NO_SETPOINT_YET``, ``HOLD_NEW_SCENARIO``), also while loading, and the
               idle hold: no set-points while the latest gravity_ramp is IDLE and no lifting
               force is on, the normal state between episodes.
    ``/clock`` (rosgraph_msgs/Clock, reliable, depth 1) when ``publish_clock``: after every
        stepped chunk of a tick and before the outputs stamped with it, so that no message is
        stamped ahead of the clock its subscribers run on (``use_sim_time``).
Services
    ``~/load_scenario`` (tmd_torque_msgs/LoadScenario): load (object, grasp file, index, mass,
        seed); on failure success=false and the current scenario runs on unchanged. Mass,
        object size, mesh faces and file sizes are checked against ``tmd_torque.bounds``. The
        loading (files, the protocol's approach and closing) runs in a worker thread while the
        simulation keeps stepping (a grasp file over ``sim.scenario.GRASP_FILE_CHILD_BYTES`` is
        parsed in a child process: its JSON parse would hold the GIL for seconds); one load at a
        time
        (a request meanwhile answers "busy").
    ``~/reset`` (std_srvs/Trigger): reload the current scenario (same grasp, object, seed).
    ``~/remove_table`` (std_srvs/Trigger): move the table away (protocol step 5).

Timing. A wall-clock timer (steady clock, ``tick_rate_hz``) advances the simulation in whole
control periods T = 1 / ``control_rate_hz`` so that sim time follows ``real_time_factor`` x wall
time (0: as fast as possible, one joint-state period per tick); if it falls behind by more than
``max_lag_s`` of sim time it drops the backlog (counted in ``self.overruns``, logged). One
single-threaded executor: commands received between ticks act from the next control period; a
tick steps in chunks up to the next joint-state publication and takes the set-points and
``gravity_ramp`` messages that arrived meanwhile between its chunks, so an input waits at most
one joint-state period of sim time even while the simulation runs behind real time (both inputs
drain their queues: the latest message wins, never a backlog of old lifting forces).
Stamps and the watchdog use the bridge's *sim clock* (sim seconds since the node started,
monotonic across scenario reloads) when ``publish_clock`` is set, else the node's ROS clock.

Epoch. Every start of the node and every (re)load of a scenario starts a new *epoch*
``<boot id>.<load count>`` (boot id: random per process start): a state that has nothing to do
with the set-points computed before. It is in ``/diagnostics``, ``~/scenario`` and on the
latched ``hand_epoch`` topic that only this node publishes, so that impedance_setpoint (which
pins its publisher, ``tmd_torque.ros.pinning``) notices a restarted hand and drops its latched
q_m and its ramp.

Pinned inputs (``tmd_torque.ros.pinning``; parameter ``pin_publishers``, default true): the
set-points and ``gravity_ramp`` are taken only from the one publisher pinned on each topic. When
a second one appears (or a foreign one replaces the pinned one), the bridge holds the last valid
set-point and the last lifting force (hold reason ``input publishers: ...``) and reports ERROR
on ``/diagnostics`` (status ``sim_bridge: input publishers``) until the pinned one is alone
again.

Memory per load is constant: after a switch the previous scenario is freed at once
(``tmd_torque.sim.scenario.reclaim_memory``: its trimesh meshes sit in reference cycles, which
the cyclic collector would reach only rarely; then the heap is trimmed), and ``main`` freezes
the imported modules' objects (``gc.freeze``) so that this collection takes milliseconds.

Loading answers at once: a ``~/load_scenario`` or ``~/reset`` while a load is under way answers
success=false ``busy: still loading ...`` immediately (it is not queued).

Every subscription, timer and service callback catches everything: a failing service answers
success=false with the reason, and the node keeps serving.

Watchdog. Without a fresh valid set-point within ``command_timeout_s`` the bridge is in *hold*
mode: it keeps applying the last valid set-point (or, before the first one of a scenario, the
closed grasp's light-touch set-point), warns (throttled) and says so on ``/diagnostics``
(level WARN or ERROR, see above).
"""

from __future__ import annotations

import collections
import functools
import gc
import json
import secrets
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from tmd_torque import bounds
from tmd_torque.control.pacing import Pacer
from tmd_torque.hand import description as hand
from tmd_torque.ros import conversions as conv
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.node_main import (
    ThrottledLog,
    guarded,
    guarded_service,
    run_node,
)
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.pinning import PublisherPins
from tmd_torque.ros.qos import LATCHED, RELIABLE_1, deep_service_qos
from tmd_torque.ros.services import serve_draining
from tmd_torque.sim.bridge import ArmLiftSettings, BridgeSim, camera_rays
from tmd_torque.sim.scenario import (  # noqa: F401
    Scenario,
    make_scenario,
    reclaim_memory,
    sim_settings_for,
)
from tmd_torque_msgs.msg import GravityRamp, HandEpoch
from tmd_torque_msgs.srv import LoadScenario

INPUT_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
#: as ros2_control's joint_state_broadcaster publishes (system default: reliable, volatile,
#: depth 10); serves reliable and best-effort subscribers alike
JOINT_STATES_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: ramp states in which the estimate is the arm's lifting force
LIFTING_RAMP_STATES = (GravityRamp.STATE_RAMPING, GravityRamp.STATE_LIFTED,
                       GravityRamp.STATE_SATURATED)

#: the <what> of the node's DiagnosticStatus name ``"<node name>: <what>"``
STATUS_WHAT = "simulated hand"
#: the DiagnosticStatus hardware_id: the hand model's name (URDF robot, MJCF model)
HARDWARE_ID = "tmd_hand"
#: hold reasons that are no fault: the light-touch set-point before a scenario's first command
HOLD_NO_SETPOINT_YET = "no set-point yet"
HOLD_NEW_SCENARIO = "new scenario: light-touch set-point until the first command"
EXPECTED_HOLDS = (HOLD_NO_SETPOINT_YET, HOLD_NEW_SCENARIO)
#: the key-values of the node's DiagnosticStatus and their types, in publication order
#: (``diagnostics.diagnostic_to_dict(status, STATUS_TYPES)`` rebuilds the status dict)
STATUS_TYPES: dict[str, object] = {
    "epoch": str,                # <boot id>.<load count> (module docstring)
    "loading": str | None,       # what the loader thread is loading, None when idle
    "mode": str,                 # "commanded" or "hold"
    "reason": str,               # why that mode
    "sim_clock_s": float,        # sim seconds since the node started (s)
    "scenario_time_s": float,    # sim seconds since the scenario's closed grasp (s)
    "real_time_factor": float,
    "rejections": dict,          # counts since start: command, command_clamped, gravity_ramp
    "overruns": int,             # sim time backlogs dropped since start
    "lift_force_n": float,       # the arm's lifting force (N)
    "object_weight_n": float,    # the object's true weight (N)
    "lift_height_m": float,      # the hand's rise since the closed grasp (m)
    "table_removed": bool,
    "scenario": dict,            # Scenario.describe()
    "ramp_state": str,           # the latest gravity_ramp's state (IDLE, RAMPING, ...; none)
    "command_age_s": float | None,  # age of the latest valid set-point (s; sim clock)
    "tick_latency": dict,        # wall time of a stepping tick: n, p50_ms, p99_ms
}
#: GravityRamp state -> name
RAMP_STATE_NAMES = {GravityRamp.STATE_IDLE: "IDLE", GravityRamp.STATE_RAMPING: "RAMPING",
                    GravityRamp.STATE_LIFTED: "LIFTED", GravityRamp.STATE_SATURATED: "SATURATED"}
#: ramp states in which no one is expected to command the hand: a hold is then idle, not a fault
#: (without any gravity_ramp, "none", a hold after commands stays a fault)
IDLE_RAMP_STATES = ("IDLE",)
#: numbers in the status that are finite in any sane state
_FINITE_FIELDS = ("sim_clock_s", "scenario_time_s", "lift_force_n", "lift_height_m")


def status_level(status: dict, previous: dict | None = None) -> tuple[bytes, str]:
    """The level and message of the node's status (the rule in the module docstring);
    ``previous`` is the status of the previous report (None: the first, compared with zero
    counts)."""
    level, notes = diag.OK, []
    bad = [k for k in _FINITE_FIELDS if not diag.is_finite_number(status.get(k))]
    if bad:
        level = diag.ERROR
        notes.append(f"non-finite {', '.join(bad)}")
    idle = status.get("ramp_state") in IDLE_RAMP_STATES and not (
        diag.is_finite_number(status.get("lift_force_n")) and status["lift_force_n"] > 0)
    if status["mode"] == "hold" and status["reason"] not in EXPECTED_HOLDS and not idle:
        lifting = diag.is_finite_number(status.get("lift_force_n")) and status["lift_force_n"] > 0
        level = max(level, diag.ERROR if lifting else diag.WARN)
        if lifting:
            notes.append(f"lifting force {status['lift_force_n']:.3g} N on an uncommanded hand")
    before = previous["rejections"] if previous else {}
    grown = {k: n - before.get(k, 0) for k, n in status["rejections"].items()
             if n > before.get(k, 0)}
    if grown:
        level = max(level, diag.WARN)
        notes.append("rejected since the last report: "
                     + ", ".join(f"{k} +{n}" for k, n in sorted(grown.items())))
    overruns = status["overruns"] - (previous["overruns"] if previous else 0)
    if overruns > 0:
        level = max(level, diag.WARN)
        notes.append(f"{overruns} sim time backlog(s) dropped since the last report")
    message = f"{status['mode']}: {status['reason']}"
    if status["mode"] == "hold" and idle and status["reason"] not in EXPECTED_HOLDS:
        message += " (idle: no gravity ramp running)"
    if status.get("loading"):
        message += f"; loading {status['loading']}"
    return level, "; ".join([message, *notes])


class SimBridgeNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("sim_bridge", **kwargs)
        #: the parameters (tmd_torque/ros/params/sim_bridge.yaml)
        self.params = NodeParameters(self, "sim_bridge", on_change=self._on_params)

        gp = self.get_parameter
        self.settings = sim_settings_for(float(gp("control_rate_hz").value),
                                         float(gp("k_p_nm_per_rad").value),
                                         float(gp("k_d_nms_per_rad").value))
        self.lift_settings = ArmLiftSettings(float(gp("lift.speed_m_s").value),
                                             float(gp("lift.max_height_m").value))
        self.camera_pos_m = np.asarray(gp("camera.position_m").value, dtype=float)
        self.camera_look_at_m = np.asarray(gp("camera.look_at_m").value, dtype=float)
        self.camera_size = (int(gp("camera.width").value), int(gp("camera.height").value))
        self.camera_fov_deg = float(gp("camera.fov_deg").value)
        self.camera_range_m = float(gp("camera.max_range_m").value)
        self.camera_include_table = bool(gp("camera.include_table").value)
        camera_rays(  # validates the camera once, at start
            self.camera_pos_m, self.camera_look_at_m, *self.camera_size, self.camera_fov_deg)
        self.command_timeout_s = float(gp("command_timeout_s").value)
        self.rtf = float(gp("real_time_factor").value)
        self.publish_clock = bool(gp("publish_clock").value)
        self.world_frame = str(gp("world_frame").value)
        self.object_frame = str(gp("object_frame").value)
        self.marker_scale = float(gp("marker_scale_m_per_n").value)
        self.max_lag_s = float(gp("max_lag_s").value)
        T = 1.0 / self.settings.control_hz  # noqa: N806
        self.period_s = T

        self.js_every = self._every(float(gp("joint_state_rate_hz").value))
        self.pc_every = self._every(float(gp("point_cloud_rate_hz").value))
        self.mk_every = self._every(float(gp("markers_rate_hz").value))

        # state
        self.rejections: collections.Counter[str] = collections.Counter()
        self.throttled = ThrottledLog(self.get_logger(), 1.0)
        self.pacer = Pacer(self.period_s, self.rtf, self.max_lag_s,
                           fixed_periods=self.js_every or 1)
        #: wall time of a stepping tick (steps and publications)
        self.tick_latency = diag.LatencyWindow()
        #: the state of the latest gravity_ramp (None before one): no ramp running means no
        #: one drives the hand, and a hold is the idle state, not a fault
        self.ramp_state: int | None = None
        self.n_periods = 0  # control periods stepped since the node started (the sim clock)
        self.hold_mode = True
        self.hold_reason = HOLD_NO_SETPOINT_YET
        self._last_status: dict | None = None  # the previous report (status_level)
        self._last_cmd_s: float | None = None
        self.boot_id = secrets.token_hex(4)
        self.n_loads = 0
        self._loading: str | None = None  # what the worker thread is loading, if anything
        self.busy_answers = 0  # load requests answered busy (another load under way)

        self.scenario = make_scenario(
            str(gp("object_spec").value), str(gp("grasp_file").value),
            int(gp("grasp_index").value), float(gp("object_mass_kg").value),
            int(gp("seed").value))
        self.bridge = self._new_bridge(self.scenario)

        # interfaces
        sensor = qos_profile_sensor_data
        self.js_pub = self.create_publisher(JointState, "joint_states", JOINT_STATES_QOS)
        self.object_pose_pub = self.create_publisher(PoseStamped, "object_pose", sensor)
        self.lift_pose_pub = self.create_publisher(PoseStamped, "lift_pose", sensor)
        self.hand_pose_pub = self.create_publisher(PoseStamped, "hand_pose", sensor)
        self.hand_pose_world_pub = self.create_publisher(PoseStamped, "hand_pose_world", sensor)
        self.points_pub = self.create_publisher(PointCloud2, "points", sensor)
        self.markers_pub = self.create_publisher(MarkerArray, "contact_markers", RELIABLE_1)
        self.diagnostics_pub = self.create_publisher(
            DiagnosticArray, diag.DIAGNOSTICS_TOPIC, diag.DIAGNOSTICS_QOS)
        self.scenario_pub = self.create_publisher(String, "~/scenario", LATCHED)
        self.epoch_pub = self.create_publisher(HandEpoch, "hand_epoch", LATCHED)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", RELIABLE_1) \
            if self.publish_clock else None
        # inputs keep 50 samples: with depth 1, a flood of invalid messages from another writer
        # would overwrite the valid ones before they are taken (bench/bench_flood.py)
        self.pins = PublisherPins(self, bool(gp("pin_publishers").value),
                                  on_change=self._on_pins_changed)
        #: the inputs, also taken between the chunks of a tick (``_take_inputs``)
        self._input_subs = (
            self.pins.subscribe(Float64MultiArray, "hand_position_controller/commands",
                                self._on_command, INPUT_QOS, draining=True),
            self.pins.subscribe(GravityRamp, "gravity_ramp", self._on_ramp, INPUT_QOS,
                                draining=True))
        self.pins.make_monitor()
        # the loading services in a reentrant group of their own: while one awaits its worker
        # thread, the default group (stepping timer, commands) keeps running, and a request
        # meanwhile is answered at once ("busy") instead of waiting unanswered in the queue
        loader_group = ReentrantCallbackGroup()
        serve_draining(self, LoadScenario, "~/load_scenario", self._on_load_scenario,
                       drained=self._busy_load, depth=100, callback_group=loader_group)
        self.create_service(Trigger, "~/reset", self._on_reset, callback_group=loader_group,
                            qos_profile=deep_service_qos(100))
        self.create_service(Trigger, "~/remove_table", self._on_remove_table)
        self.k_p_nm_per_rad = float(gp("k_p_nm_per_rad").value)

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        tick = 1e-4 if self.rtf == 0.0 else 1.0 / float(gp("tick_rate_hz").value)
        self._anchor()
        self.create_timer(tick, self._on_tick, clock=steady)
        self._steady = steady
        self.status_timer = self.create_timer(1.0 / float(gp("status_rate_hz").value),
                                              self._publish_status, clock=steady)
        self._publish_outputs(force_all=True)
        self._publish_scenario()
        self.pins.check(force_report=True)
        self.get_logger().info(
            f"sim_bridge up: {self.scenario.describe()}, q_closed "
            f"{np.round(self.bridge.closed.q_closed_rad, 3).tolist()} rad, fingers in contact "
            f"{list(self.bridge.closed.fingers_in_contact)}, real_time_factor {self.rtf}")

    def _on_params(self, names: list[str]) -> None:
        """Apply the dynamic parameters that changed (the schema allows no other change)."""
        gp = self.get_parameter
        self.command_timeout_s = float(gp("command_timeout_s").value)
        self.marker_scale = float(gp("marker_scale_m_per_n").value)
        self.max_lag_s = self.pacer.max_lag_s = float(gp("max_lag_s").value)
        self.pc_every = self._every(float(gp("point_cloud_rate_hz").value))
        self.mk_every = self._every(float(gp("markers_rate_hz").value))
        if "status_rate_hz" in names:
            self.destroy_timer(self.status_timer)
            self.status_timer = self.create_timer(1.0 / float(gp("status_rate_hz").value),
                                                  self._publish_status, clock=self._steady)
        self.get_logger().info(f"parameters changed: {', '.join(names)}")

    def _every(self, rate_hz: float) -> int:
        """Control periods between publications at ``rate_hz`` (sim time; 0: off)."""
        return 0 if rate_hz <= 0.0 else max(1, round(1.0 / (rate_hz * self.period_s)))

    # -- scenario ----------------------------------------------------------------------
    def _new_bridge(self, scenario: Scenario) -> BridgeSim:
        b = BridgeSim(self.settings, self.lift_settings)
        b.load(scenario.grasp, scenario.obj, scenario.seed)
        return b

    def _publish_scenario(self) -> None:
        """The current scenario with its grasp, latched: what a recorded episode needs to be
        replayed (tmd_torque.ros.replay)."""
        sc = self.scenario
        self.scenario_pub.publish(String(data=json.dumps({
            **sc.describe(), "object_spec": sc.obj.spec, "grasp": sc.grasp.to_dict(),
            "q_closed_rad": self.bridge.closed.q_closed_rad.tolist(),
            "sim_clock_s": self.sim_clock_s, "epoch": self.epoch})))
        self.epoch_pub.publish(conv.make_hand_epoch(self.epoch, stamp=self._stamp()))

    @property
    def epoch(self) -> str:
        """``<boot id>.<load count>``: new at every start and every (re)load (module docstring)."""
        return f"{self.boot_id}.{self.n_loads}"

    def _switch_to(self, scenario: Scenario, bridge: BridgeSim) -> None:
        self.scenario, self.bridge = scenario, bridge
        reclaim_memory()   # the previous scenario's meshes, now unreachable (module docstring)
        self.n_loads += 1
        self._publish_scenario()
        self._last_cmd_s = None
        self._set_hold(True, HOLD_NEW_SCENARIO)
        self._anchor()
        self._publish_outputs(force_all=True)

    # -- time --------------------------------------------------------------------------
    @property
    def sim_clock_s(self) -> float:
        """Sim seconds stepped since the node started (monotonic across reloads)."""
        return self.n_periods * self.period_s

    def now_s(self) -> float:
        if self.publish_clock:
            return self.sim_clock_s
        return self.get_clock().now().nanoseconds * 1e-9

    def _stamp(self):
        if self.publish_clock:
            return conv.s_to_stamp(self.sim_clock_s)
        return self.get_clock().now().to_msg()

    def _anchor(self) -> None:
        self.pacer.anchor(time.monotonic(), self.n_periods)

    @property
    def overruns(self) -> int:
        """Sim time backlogs dropped since start (``control.pacing.Pacer``)."""
        return self.pacer.overruns

    # -- callbacks ---------------------------------------------------------------------
    def _on_pins_changed(self, pins: PublisherPins) -> None:
        """Safe state while an input has a second (or a foreign) publisher: hold the last
        valid set-point (and the last lifting force: gravity_ramp is refused too)."""
        if pins.unsafe:
            self._set_hold(True, f"input publishers: {pins.unsafe_reason()}")
            self.get_logger().error(
                f"holding the last valid set-point: {pins.unsafe_reason()}",
                throttle_duration_sec=1.0)

    @guarded
    def _on_command(self, msg: Float64MultiArray) -> None:
        try:
            q_d = conv.commands_array(msg, hand.N_ACTUATED)
            q_d, clamped = bounds.limit_setpoints(q_d, self.k_p_nm_per_rad)
            self.bridge.set_position_setpoints(q_d)
        except ValueError as err:
            self.rejections["command"] += 1
            self.throttled.warning("command", f"rejected set-point command: {err}")
            return
        if clamped:
            self.rejections["command_clamped"] += 1
            self.throttled.warning("command_clamped", lambda: (
                "set-points beyond the joint range +- tau_max / k_p clamped "
                f"({self.rejections['command_clamped']} commands so far)"))
        self._last_cmd_s = self.now_s()
        if self.hold_mode:
            self._set_hold(False, "fresh set-points")

    @guarded
    def _on_ramp(self, msg: GravityRamp) -> None:
        f = float(msg.f_g_estimate_n)
        try:
            bounds.check_force(f, "gravity_ramp.f_g_estimate_n")
        except bounds.BoundsError as err:
            self.rejections["gravity_ramp"] += 1
            self.throttled.warning("gravity_ramp", f"ignoring gravity_ramp: {err}")
            return
        self.bridge.set_lift_force(f if msg.state in LIFTING_RAMP_STATES else 0.0)
        self.ramp_state = int(msg.state)

    async def _load_off_loop(self, what: str, build):
        """Run ``build()`` (files, protocol approach and closing: seconds for a big mesh) in a
        worker thread while this executor keeps stepping the simulation; returns its result
        or raises its exception. One at a time: ValueError if a load is under way."""
        if self._loading is not None:
            raise ValueError(f"busy: still loading {self._loading}")
        self._loading = what
        done: Future = Future()

        def work():
            try:
                done.set_result(build())
            except BaseException as err:  # handed to the awaiting callback  # noqa: BLE001
                done.set_exception(err)

        try:
            threading.Thread(target=work, name="scenario-loader", daemon=True).start()
            return await done
        finally:
            self._loading = None

    def _busy_load(self, request, response):
        """The answer to a load request taken while another one is handled (serve_draining)."""
        self.busy_answers += 1
        what = self._loading or "the scenario requested before"
        response.success = False
        response.message = f"busy: still loading {what}; scenario not loaded"
        return response

    @guarded_service
    async def _on_load_scenario(self, request, response):
        def build():
            scenario = make_scenario(request.object_spec, request.grasp_file,
                                     int(request.grasp_index), float(request.object_mass_kg),
                                     int(request.seed))
            return scenario, self._new_bridge(scenario)

        try:
            scenario, bridge = await self._load_off_loop(
                f"scenario {request.object_spec or request.grasp_file or '<built-in>'}", build)
        except (ValueError, FileNotFoundError, OSError, RecursionError) as err:
            response.success, response.message = False, f"scenario not loaded: {err}"
            self.get_logger().error(response.message)
            return response
        self._switch_to(scenario, bridge)
        response.success = True
        response.message = f"loaded {scenario.describe()}; fingers in contact " \
                           f"{list(bridge.closed.fingers_in_contact)}; epoch {self.epoch}"
        response.q_closed_rad = [float(v) for v in bridge.closed.q_closed_rad]
        self.get_logger().info(response.message)
        return response

    @guarded_service
    async def _on_reset(self, request, response):
        scenario = self.scenario
        try:
            bridge = await self._load_off_loop("reset", lambda: self._new_bridge(scenario))
        except ValueError as err:  # the scenario loaded before, so this is unexpected
            response.success, response.message = False, f"reset failed: {err}"
            return response
        self._switch_to(scenario, bridge)
        response.success = True
        response.message = f"reloaded {scenario.describe()}; epoch {self.epoch}"
        return response

    @guarded_service
    def _on_remove_table(self, request, response):
        removed = self.bridge.remove_table()
        response.success = removed
        response.message = "table removed" if removed else "table already removed"
        return response

    # -- stepping ----------------------------------------------------------------------
    @guarded
    def _on_tick(self) -> None:
        t0 = time.perf_counter()
        n, dropped = self.pacer.due(time.monotonic(), self.n_periods)
        if dropped:
            self.get_logger().warning(
                f"simulation cannot keep real_time_factor {self.rtf}: dropping "
                f"{dropped * self.period_s:.3f} s of sim time", throttle_duration_sec=5.0)
        if n <= 0:
            return
        self._check_watchdog()
        while n > 0:
            # step up to the next joint-state publication, then publish what is due
            k = n if not self.js_every else min(n, self.js_every - self.n_periods % self.js_every)
            self.bridge.step_periods(k)
            self.n_periods += k
            n -= k
            if self.clock_pub is not None:  # the clock first: no output stamped ahead of it
                self.clock_pub.publish(ClockMsg(clock=self._stamp()))
            self._publish_outputs()
            if n > 0:
                self._take_inputs()
        self.tick_latency.add(time.perf_counter() - t0)

    def _take_inputs(self) -> None:
        """Hand the set-points and gravity_ramp messages waiting now to their callbacks (the
        draining subscriptions take all that wait), between the chunks of a tick: a tick that
        steps a backlog (up to ``max_lag_s``) applies the inputs that arrived meanwhile from the
        next joint-state period on, not only after the whole tick."""
        for sub in self._input_subs:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is not None:  # (message, info): the pinned callbacks take both
                sub.callback(*taken)

    def _check_watchdog(self) -> None:
        now = self.now_s()
        if self._last_cmd_s is None:
            return  # already in hold mode with the light-touch set-point
        age = now - self._last_cmd_s
        if age > self.command_timeout_s:
            if not self.hold_mode:
                self._set_hold(True, f"no set-point for {age:.3f} s > {self.command_timeout_s} s")
            self.get_logger().warning(
                f"no fresh set-point for {age:.2f} s: holding the last valid one",
                throttle_duration_sec=2.0)

    def _set_hold(self, hold: bool, reason: str) -> None:
        changed = hold != self.hold_mode
        self.hold_mode, self.hold_reason = hold, reason
        if changed:
            self._publish_status()

    def _publish_outputs(self, force_all: bool = False) -> None:
        n = self.n_periods

        def due(every: int) -> bool:
            return every > 0 and (force_all or n % every == 0)

        if due(self.js_every):
            stamp = self._stamp()
            q, qd, eff = self.bridge.joint_state()
            self.js_pub.publish(conv.make_joint_state(hand.JOINT_NAMES, q, qd, eff, stamp=stamp))
            p_o, q_o = self.bridge.object_pose_world()
            pose = conv.make_pose_stamped(p_o, q_o, frame_id=self.world_frame, stamp=stamp)
            self.object_pose_pub.publish(pose)
            self.lift_pose_pub.publish(pose)
            p_h, q_h = self.bridge.hand_pose_in_object()
            self.hand_pose_pub.publish(
                conv.make_pose_stamped(p_h, q_h, frame_id=self.object_frame, stamp=stamp))
            p_h, q_h = self.bridge.hand_pose_world()
            self.hand_pose_world_pub.publish(
                conv.make_pose_stamped(p_h, q_h, frame_id=self.world_frame, stamp=stamp))
        if due(self.pc_every):
            pts = self.bridge.point_cloud_world(
                self.camera_pos_m, self.camera_look_at_m, *self.camera_size,
                self.camera_fov_deg, self.camera_range_m, self.camera_include_table)
            self.points_pub.publish(conv.make_point_cloud2(
                pts, frame_id=self.world_frame, stamp=self._stamp()))
        if due(self.mk_every):
            cf = self.bridge.contact_forces_hand()
            self.markers_pub.publish(conv.make_contact_markers(
                cf.names, cf.f_object_world_n, cf.p_world_m, frame_id=self.world_frame,
                stamp=self._stamp(), scale_m_per_n=self.marker_scale))

    @guarded
    def _publish_status(self) -> None:
        """The status on /diagnostics (module docstring; keys and types: STATUS_TYPES)."""
        b = self.bridge
        status = {
            "epoch": self.epoch,
            "loading": self._loading,
            "mode": "hold" if self.hold_mode else "commanded",
            "reason": self.hold_reason,
            "sim_clock_s": self.sim_clock_s,
            "scenario_time_s": b.time_s,
            "real_time_factor": self.rtf,
            "rejections": dict(self.rejections),
            "overruns": self.overruns,
            "lift_force_n": b.lift_force_n,
            "object_weight_n": b.object_weight_n,
            "lift_height_m": b.lift_height_m,
            "table_removed": b.table_removed,
            "scenario": self.scenario.describe(),
            "ramp_state": RAMP_STATE_NAMES.get(self.ramp_state, "none"),
            "command_age_s": diag.age_s(self.now_s(), self._last_cmd_s),
            "tick_latency": self.tick_latency.summary(),
        }
        rule = functools.partial(status_level, previous=self._last_status)
        self.diagnostics_pub.publish(diag.diagnostic_array([diag.status_to_diagnostic(
            f"{self.get_fully_qualified_name().lstrip('/')}: {STATUS_WHAT}", HARDWARE_ID,
            status, rule)],
            stamp=self._stamp()))
        self._last_status = status


def main(args=None) -> None:
    # everything imported so far lives as long as the process: out of the cyclic collector's
    # sight, so that reclaim_memory's gc.collect after a load takes milliseconds, not ~70 ms
    gc.collect()
    gc.freeze()
    run_node(SimBridgeNode, args)


if __name__ == "__main__":
    main()
