"""impedance_setpoint: torques -> joint position set-points (paper Eq. 8) + the gravity ramp (V-D).

A managed (lifecycle) node, as ros2_control's controllers are (``tmd_torque.ros.lifecycle``:
the states, ``autostart``, the ``~/change_state`` / ``~/get_state`` services):

    unconfigured  parameters declared; no topic, no service of its own
    configure     parameters read and checked (k_p, limits, q_m_mode, ramp; a bad one: FAILURE,
                  logged, unconfigured), the ramp made (IDLE), publishers (lifecycle),
                  subscriptions, ~/start_ramp, ~/reset_ramp, ~/latch and the ramp timer made
    inactive      joint states are taken (the hand's epoch is tracked), torques are ignored
                  (counted in ``inactive_torques``): no set-point and no ``gravity_ramp`` is
                  published; the ramp is paused; ~/start_ramp answers success=false "not
                  active", ~/reset_ramp and ~/latch work (they only clear state)
    activate      q_m is latched afresh: from a joint state received after the activation, at
                  the first accepted torques (q_m_mode latched; the latest one in latest mode);
                  the ramp goes on from where it was paused (the inactive time does not count:
                  ``GravityRamp.skip_to``), ``ramp.auto_start`` starts it at the first
                  activation after configure
    active        set-points for every accepted torque message, ``gravity_ramp`` at its rate;
                  with ``ramp.wait_for_torques`` (default) the ramp's time counts only while
                  set-points are sent from torques at most ``max_torque_age_s`` old: until the
                  suite's first torques (its first grid) and whenever they stop, the estimate
                  holds (``RampConfig.torques_gap_s``), so it never rises for a hand that
                  does not apply it
    deactivate    hold: set-points and ``gravity_ramp`` stop; sim_bridge's watchdog then holds
                  the hand at its last valid set-point after ``command_timeout_s`` and the arm
                  keeps the last lifting force, exactly as after a crash of this node (its
                  /diagnostics say hold, ERROR while lifting). Reactivated, the node latches q_m
                  at the configuration the hand holds then, so the set-point steps by k_p
                  (q_now - q_m before): the same caveat as a restart after a crash
                  (test/test_ros_suite_faults.py reports the object's motion)
    cleanup       releases everything configure made (back to unconfigured)

Parameters: tmd_torque/ros/params/impedance_setpoint.yaml (``tmd_torque.ros.parameters``):
writable while unconfigured or inactive, read at configure; while active only the dynamic ones
(the input ages, ``torque_reject_factor``, ``ramp.rate_n_per_s``,
``ramp.lift_height_threshold_m``, ``ramp.publish_rate_hz``) change, validated and applied at
once; the others are refused with the reason. ``k_p_nm_per_rad`` is not dynamic: it must equal
the hand's own stiffness.

With ``autostart`` (default true) it configures and activates
itself at start, as before it was managed; bringup starts it with ``autostart:=false`` and drives
configure and activate itself.

Subscribes
    ``torques`` (tmd_torque_msgs/JointTorques, reliable, depth 50): the torques to apply.
    ``joint_states`` (sensor_msgs/JointState, best effort, depth 50): measured joint positions
        q_m. (Depth 50: a flood of invalid messages from another writer cannot push a valid
        one out before it is taken; each callback also takes what else is waiting
        (``node_main.subscribe_draining``), and rejections are logged through
        ``node_main.ThrottledLog``, a clock check instead of rclpy's per-call caller lookup.)
    ``hand_epoch`` (tmd_torque_msgs/HandEpoch, latched): the hand's restart id (below).
    ``object_lifted`` (std_msgs/Bool): explicit lift signal for the ramp.
    ``lift_pose`` (geometry_msgs/PoseStamped): measured pose of the lifted body (object or hand);
        its rise in z since the ramp started is the measured lift. A rise to the ramp's
        threshold freezes the estimate at its value at the pose's stamp
        (``GravityRamp.observe_lift_height``), not at the time the message is processed; a
        stamp before the ramp's start or more than ``max_joint_state_age_s`` ahead of the node's
        clock (unstamped, another clock) counts at now (counted in
        ``rejections['lift_pose_stamp']``).
Publishes (lifecycle publishers: only while active)
    ``hand_position_controller/commands`` (std_msgs/Float64MultiArray, reliable, depth 1):
        q_d = clamp(tau) / k_p + q_m, one value per joint in ``joint_names`` order, as a
        ros2_control forward position controller takes it.
    ``gravity_ramp`` (tmd_torque_msgs/GravityRamp): estimate and state of the ramp, for the torque
        predictor and the arm's lifting force.
    ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, every second in every state;
        ``diagnostics.NodeDiagnostics``): ``impedance_setpoint: set-points and gravity ramp``
        with the lifecycle and ramp state, the F_g estimate, q_m mode and latch, the ages of
        the latest joint state and torques, the set-point latency (p50 / p99, ms), counts and
        rejections per reason. OK while idle or inactive; WARN while rejections grow or the
        ramp runs without fresh joint states.
Services
    ``~/start_ramp``, ``~/reset_ramp`` (std_srvs/Trigger; both also re-latch q_m),
    ``~/latch`` (std_srvs/Trigger): latch q_m again at the next torque message.

Clock. The ramp (F_g(t) of ``tmd_torque.control.gravity_ramp``), its timer and the input ages
run on the node's ROS clock: with ``use_sim_time`` (bringup's default, sim_bridge publishing
``/clock``) the simulation's, so that F_g rises per simulated second and the estimate at the lift
is the same whatever the simulation's real-time factor (a busy machine); on the system clock a
simulation that runs slower than real time lifts the object later in wall time, and the ramp
overshoots by its rate times the difference.

A set-point is computed for every accepted torque message. Eq. (8) needs the measured joint angles
q_m at the moment the torques are set; with ``q_m_mode: latched`` (default, as in the paper's
protocol where q_m is the closed grasp) q_m is latched from the latest joint state at the first
accepted torque message after activation, after ``~/start_ramp``/``~/reset_ramp`` or after
``~/latch``, and kept for all later torque messages, so the controller keeps its stiffness about
that configuration: a joint that moves by dq from it sees its torque change by -k_p dq.
With ``q_m_mode: latest`` every message uses the latest joint state, which makes the controller a
pure torque source (no impedance correction; offered for comparison).

Torques outside [tau_min, tau_max] are clamped (Eq. 8 takes clamp(tau)); as a sound predictor
sends them already clamped, each such message is counted (``clamped_count``) and warned about
(throttled). A torque above ``torque_reject_factor`` (default 10, ``tmd_torque.bounds``) times
its limit is not clamped but rejected: only a bug upstream produces 1e30 N m, and its sender's
other values are not to be trusted either (counted in ``rejections['absurd_torques']``).
Joint states with a position outside the joint range + margin are rejected
(``tmd_torque.bounds``).

Hand restarts. The sim bridge numbers its epochs (a new one at every start and scenario load)
on the latched ``hand_epoch`` topic (tmd_torque_msgs/HandEpoch) that only it publishes. When the
epoch changes, the latched q_m belongs to a hand state that no longer exists: the node drops the
latch and resets the ramp to IDLE (reason ``hand restarted ...``, logged as a warning, counted
in ``hand_restarts``); the suite then waits for ``~/start_ramp`` like after a fresh start.

Pinned inputs (``tmd_torque.ros.pinning``; parameter ``pin_publishers``, default true):
``torques``, ``joint_states``, ``hand_epoch`` and ``lift_pose`` are taken only from the
publisher pinned on each topic (pinned afresh at every activation). When a second publisher
appears on one of them (or a foreign one replaces the pinned one), the node goes to its safe
state: no set-point (sim_bridge holds the last valid one), the ramp pauses (no
``gravity_ramp``), the latest q_m is forgotten (a fresh one from the pinned publisher is needed
after), and it reports ERROR on ``/diagnostics`` (status ``impedance_setpoint: input
publishers``); a forged ``hand_epoch`` so never resets a held grasp. It leaves the safe state
when the pinned publisher is alone again, with the latched q_m it had. ``object_lifted`` is the
operator's explicit signal and is not pinned.

Every callback catches everything (``node_main.guarded``): a service answers success=false with
the reason. With a latched q_m, a joint that has moved far from it would see an impedance torque
k_p (q_d - q) beyond the limits; the set-point is therefore also limited to
q + [tau_min, tau_max] / k_p at the latest measured q (counted in ``safety_clipped_count``, warned).

Nothing is published from a torque message that is stale, unstamped, non-finite, of the wrong
length, or names unknown/missing joints, nor when the latest joint state is older than
``max_joint_state_age_s``; each rejection is logged (throttled) and counted.
"""

from __future__ import annotations

import collections
import dataclasses
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from tmd_torque import bounds
from tmd_torque.control.gravity_ramp import GravityRamp, RampConfig, RampState
from tmd_torque.control.impedance import setpoint_q_d
from tmd_torque.hand import description as hand
from tmd_torque.ros import conversions as conv
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.lifecycle import ManagedNode
from tmd_torque.ros.node_main import (
    ThrottledLog,
    guarded,
    guarded_service,
    run_node,
)
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.pinning import PublisherPins
from tmd_torque.ros.qos import LATCHED
from tmd_torque_msgs.msg import GravityRamp as GravityRampMsg
from tmd_torque_msgs.msg import HandEpoch, JointTorques

#: the <what> of the node's DiagnosticStatus name ``"impedance_setpoint: <what>"``
STATUS_WHAT = "set-points and gravity ramp"
COMMANDS_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
#: the torques subscription keeps 50 samples (50 ms of a 1 kHz flood): with depth 1, a flood of
#: invalid messages from another writer would overwrite the valid ones before they are taken
TORQUES_IN_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
#: joint states: best effort like sensor data, 50 deep for the same reason
JOINT_STATES_IN_QOS = QoSProfile(depth=50, reliability=qos_profile_sensor_data.reliability,
                                 durability=qos_profile_sensor_data.durability)
#: stamps compared with the ramp's times agree to this (s): two float paths of the same time
STAMP_TOL_S = 1e-6


def effective_torque_limits(joint_names, tau_min_param, tau_max_param):
    """Parameter limits intersected with the hand's own limits for joints the hand description
    knows: parameters can tighten the limits, never widen them."""
    lo = np.asarray(tau_min_param, dtype=float).copy()
    hi = np.asarray(tau_max_param, dtype=float).copy()
    n = len(joint_names)
    if lo.shape != (n,) or hi.shape != (n,):
        raise ValueError(f"tau_min_nm and tau_max_nm need {n} values each")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo > hi):
        raise ValueError("torque limits must be finite with tau_min_nm <= tau_max_nm")
    for i, name in enumerate(joint_names):
        if name in hand.ACTUATED_JOINT_NAMES:
            j = hand.ACTUATED_JOINT_NAMES.index(name)
            lo[i] = max(lo[i], hand.TAU_MIN_NM[j])
            hi[i] = min(hi[i], hand.TAU_MAX_NM[j])
    if np.any(lo > hi):
        raise ValueError("torque limit parameters do not overlap the hand's own limits")
    return lo, hi


class ImpedanceSetpointNode(ManagedNode):
    """The managed impedance set-point node (module docstring: its states and transitions)."""

    def __init__(self, **kwargs) -> None:
        super().__init__("impedance_setpoint", **kwargs)
        #: the parameters (tmd_torque/ros/params/impedance_setpoint.yaml)
        self.params = NodeParameters(self, "impedance_setpoint", on_change=self._on_params)
        self.diagnostics = diag.NodeDiagnostics(self, STATUS_WHAT, self.status,
                                                level=self.status_level)
        self.start_up()

    # -- parameters and status ----------------------------------------------------------------
    def _on_params(self, names: list[str]) -> None:
        """Apply the dynamic parameters that changed (the schema lets only those change while
        active; the others are read at the next configure)."""
        if not hasattr(self, "ramp_timer") or self.lifecycle_state == "unconfigured":
            return
        gp = self.get_parameter
        self.max_torque_age_s = float(gp("max_torque_age_s").value)
        self.max_joint_state_age_s = float(gp("max_joint_state_age_s").value)
        self.torque_reject_factor = float(gp("torque_reject_factor").value)
        self.ramp.config = dataclasses.replace(
            self.ramp.config, rate_n_per_s=float(gp("ramp.rate_n_per_s").value),
            lift_height_threshold_m=float(gp("ramp.lift_height_threshold_m").value),
            torques_gap_s=self._torques_gap_s())
        if "ramp.publish_rate_hz" in names:
            was_running = not self.ramp_timer.is_canceled()
            self._owned.remove(self.ramp_timer)
            self.destroy_timer(self.ramp_timer)
            self.ramp_timer = self.own(self.create_timer(
                1.0 / float(gp("ramp.publish_rate_hz").value), self._on_ramp_timer))
            if not was_running:
                self.ramp_timer.cancel()
        self.get_logger().info(f"parameters changed: {', '.join(names)}")

    def status(self) -> dict:
        """The node's /diagnostics content (``STATUS_WHAT``): lifecycle and ramp state, the
        age of the latest joint state and torques, the set-point latency (torque message in
        -> command out, wall time), counts and rejections per reason."""
        state = self.lifecycle_state
        content = {"state": state}
        if state == "unconfigured" or not hasattr(self, "ramp"):
            return content
        now = self._now_s()
        content.update({
            "ramp_state": self.ramp.state.name,
            "f_g_estimate_n": float(self.ramp.f_g_estimate_n),
            "q_m_mode": self.q_m_mode,
            "q_m_latched": self.q_m_latched is not None,
            "joint_state_age_s": diag.age_s(now, self.q_m_stamp_s),
            "torques_age_s": diag.age_s(now, self.torques_stamp_s),
            "setpoint_latency": self.setpoint_latency.summary(),
            "setpoints": self.setpoints,
            "clamped": self.clamped_count,
            "safety_clipped": self.safety_clipped_count,
            "hand_restarts": self.hand_restarts,
            "inactive_torques": self.inactive_torques,
            "rejections": dict(self.rejections),
        })
        return content

    def status_level(self, content, previous) -> tuple[bytes, str]:
        """OK while idle or inactive (normal states); WARN while rejections grow, or while the
        ramp runs (RAMPING) and no fresh joint state arrives (no set-point can be made)."""
        problems = []
        age = content.get("joint_state_age_s")
        if content.get("state") == "active" and content.get("ramp_state") == "RAMPING" and (
                age is None or age > self.max_joint_state_age_s):
            problems.append((diag.WARN, "ramp running without a fresh joint state"))
        level, message = diag.node_level(content, previous, problems)
        if "ramp_state" in content:
            message = message.replace(content["state"], f"{content['state']}, ramp "
                                      f"{content['ramp_state']}", 1)
        return level, message

    # -- lifecycle (module docstring) --------------------------------------------------------
    def summary(self) -> str:
        return (f"{len(self.joint_names)} joints, k_p {self.k_p.tolist()} N m/rad, tau in "
                f"[{self.tau_min.min():.2f}, {self.tau_max.max():.2f}] N m")

    def _configure(self) -> None:
        """Read and check the parameters; make the ramp, the state, the topics, services and
        the (cancelled) ramp timer."""
        gp = self.get_parameter
        self.joint_names = list(gp("joint_names").value)
        # one value for every joint or one per joint, each within bounds.K_P_NM_PER_RAD
        self.k_p = np.asarray(gp("k_p_nm_per_rad").value, dtype=float)
        if self.k_p.ndim == 0:
            self.k_p = np.full(len(self.joint_names), float(self.k_p))
        if self.k_p.shape != (len(self.joint_names),):
            raise ValueError(f"k_p_nm_per_rad needs one value or {len(self.joint_names)} "
                             f"(one per joint), got {self.k_p.size}")
        self.tau_min, self.tau_max = effective_torque_limits(
            self.joint_names, gp("tau_min_nm").value, gp("tau_max_nm").value)
        self.q_m_mode = gp("q_m_mode").value  # latched or latest (the schema checks)
        self.max_torque_age_s = float(gp("max_torque_age_s").value)
        self.max_joint_state_age_s = float(gp("max_joint_state_age_s").value)
        self.torque_reject_factor = float(gp("torque_reject_factor").value)
        self.ramp = GravityRamp(RampConfig(
            f_g_start_n=float(gp("ramp.f_g_start_n").value),
            f_g_max_n=float(gp("ramp.f_g_max_n").value),
            rate_n_per_s=float(gp("ramp.rate_n_per_s").value),
            lift_height_threshold_m=float(gp("ramp.lift_height_threshold_m").value),
            torques_gap_s=self._torques_gap_s()))
        #: ramp.auto_start: start the ramp at the first activation after this configure
        self._ramp_auto_start = bool(gp("ramp.auto_start").value)

        self.q_m: np.ndarray | None = None
        self.q_m_stamp_s: float | None = None
        self.lift_z0_m: float | None = None
        self.lift_height_m: float | None = None
        self.lifted_signal = False
        self.last_q_d: np.ndarray | None = None
        #: q_m used by Eq. (8) in latched mode; None: latch at the next accepted torques
        self.q_m_latched: np.ndarray | None = None
        self.rejections: collections.Counter[str] = collections.Counter()
        #: accepted torque messages with a torque outside [tau_min, tau_max] (clamped, warned)
        self.clamped_count = 0
        #: set-points limited so that the torque at the latest measured q is within the limits
        self.safety_clipped_count = 0
        #: the hand's epoch of the latest joint state ("" until one names it)
        self.hand_epoch = ""
        #: epoch changes seen (each dropped the latch and reset the ramp)
        self.hand_restarts = 0
        #: torque messages that arrived while inactive (ignored: no set-point)
        self.inactive_torques = 0
        #: set-points published, the stamp of the latest accepted torques, and the wall time
        #: from a torque message's callback to its command
        self.setpoints = 0
        self.torques_stamp_s: float | None = None
        self.setpoint_latency = diag.LatencyWindow()
        #: rejection warnings, throttled cheaply (a flood must not cost more than its checks)
        self.throttled = ThrottledLog(self.get_logger(), 1.0)

        own = self.own
        self.cmd_pub = own(self.create_lifecycle_publisher(
            Float64MultiArray, "hand_position_controller/commands", COMMANDS_QOS))
        self.ramp_pub = own(self.create_lifecycle_publisher(
            GravityRampMsg, "gravity_ramp", COMMANDS_QOS))
        pins = self.pins = PublisherPins(self, bool(gp("pin_publishers").value),
                                         on_change=self._on_pins_changed)
        own(pins.subscribe(JointTorques, "torques", self._on_torques, TORQUES_IN_QOS,
                           draining=True))
        own(pins.subscribe(JointState, "joint_states", self._on_joint_state,
                           JOINT_STATES_IN_QOS, draining=True))
        own(pins.subscribe(HandEpoch, "hand_epoch", self._on_hand_epoch, LATCHED))
        own(self.create_subscription(Bool, "object_lifted", self._on_lifted, COMMANDS_QOS))
        own(pins.subscribe(PoseStamped, "lift_pose", self._on_lift_pose,
                           qos_profile_sensor_data, draining=True))
        for entity in pins.make_monitor():
            own(entity)
        own(self.create_service(Trigger, "~/start_ramp", self._on_start_ramp))
        own(self.create_service(Trigger, "~/reset_ramp", self._on_reset_ramp))
        own(self.create_service(Trigger, "~/latch", self._on_latch))
        self.ramp_timer = own(self.create_timer(
            1.0 / float(gp("ramp.publish_rate_hz").value), self._on_ramp_timer))
        self.ramp_timer.cancel()  # runs while active
        pins.check(force_report=True)

    def _activate(self) -> None:
        """Serve: q_m is latched afresh from a joint state received from now on, the ramp
        goes on from where it was (the inactive time does not count), its timer runs."""
        now = self._now_s()
        self.q_m = self.q_m_stamp_s = None
        self.q_m_latched = None
        self.last_q_d = None
        if self.ramp.t_last_s is None or now >= self.ramp.t_last_s:
            self.ramp.skip_to(now)
        if self._ramp_auto_start and self.ramp.state == RampState.IDLE:
            self.ramp.start(now)
        self._ramp_auto_start = False
        self.ramp_timer.reset()
        self.pins.repin()  # the publishers of now are the ones to follow
        self.get_logger().info(
            f"active: set-points from the next torques, q_m latched from the next joint state; "
            f"ramp {self.ramp.state.name} at {self.ramp.f_g_estimate_n:.3f} N")

    def _deactivate(self) -> None:
        """Hold: no set-point and no gravity_ramp from now on (sim_bridge's watchdog holds the
        hand at the last valid set-point, as after a crash of this node); the ramp pauses."""
        self.ramp_timer.cancel()
        try:  # bring the ramp up to now: the pause starts here
            self.ramp.update(self._now_s(), lifted=self.lifted_signal or None,
                             lift_height_m=self.lift_height_m)
        except ValueError as err:  # the clock went backwards: pause at the last update
            self.get_logger().warning(f"ramp not updated at deactivation: {err}")
        self.get_logger().info(
            f"inactive: no set-points (the hand holds its last one); ramp "
            f"{self.ramp.state.name} paused at {self.ramp.f_g_estimate_n:.3f} N")

    # -- helpers --------------------------------------------------------------------------
    def _torques_gap_s(self) -> float | None:
        """The ramp's ``torques_gap_s``: ``max_torque_age_s`` with ``ramp.wait_for_torques``
        (the ramp's time counts while set-points from torques at most that old are sent),
        else None."""
        if not bool(self.get_parameter("ramp.wait_for_torques").value):
            return None
        return float(self.get_parameter("max_torque_age_s").value)

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _reject(self, reason: str, detail: str) -> None:
        self.rejections[reason] += 1
        self.throttled.warning(reason, lambda: f"{detail}; no set-point published")

    # -- callbacks ------------------------------------------------------------------------
    def _on_pins_changed(self, pins: PublisherPins) -> None:
        """Enter the safe state (module docstring) while an input is unsafe."""
        if pins.unsafe:
            self.q_m = self.q_m_stamp_s = None  # a fresh one from the pinned publisher after
            self.get_logger().error(
                f"safe state: no set-points, ramp paused: {pins.unsafe_reason()}",
                throttle_duration_sec=1.0)

    @guarded
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            conv.check_age(msg.header.stamp, self._now_s(), self.max_joint_state_age_s,
                           "joint_states")
            q = conv.joint_state_positions(msg, self.joint_names)
        except conv.ConversionError as err:
            self.rejections["joint_state"] += 1
            self.throttled.warning("joint_state", f"ignoring joint state: {err}")
            return
        self.q_m = q
        self.q_m_stamp_s = conv.stamp_to_s(msg.header.stamp)

    @guarded
    def _on_hand_epoch(self, msg: HandEpoch) -> None:
        try:
            epoch = conv.hand_epoch_text(msg)
        except conv.ConversionError as err:
            self.rejections["hand_epoch"] += 1
            self.throttled.warning("hand_epoch", f"ignoring hand_epoch: {err}")
            return
        if epoch != self.hand_epoch:
            if self.hand_epoch:
                self._on_hand_restart(self.hand_epoch, epoch)
            self.hand_epoch = epoch

    def _on_hand_restart(self, old: str, new: str) -> None:
        """A new hand epoch (module docstring): drop the latch, ramp to IDLE, say so."""
        self.hand_restarts += 1
        was = self.ramp.state.name
        self.q_m_latched = None
        self.last_q_d = None
        self.ramp.reset(f"hand restarted (epoch {old} -> {new}): ramp reset from {was}")
        self.lift_z0_m, self.lift_height_m, self.lifted_signal = None, None, False
        self.get_logger().warning(
            f"hand restarted (epoch {old} -> {new}): latched q_m dropped, ramp {was} -> IDLE; "
            "call ~/start_ramp to begin again")
        self.ramp_pub.publish(conv.make_gravity_ramp(self.ramp, self.get_clock().now().to_msg()))

    @guarded
    def _on_torques(self, msg: JointTorques) -> None:
        t0 = time.perf_counter()
        if not self.is_active:
            self.inactive_torques += 1
            return
        now = self._now_s()
        try:
            conv.check_age(msg.header.stamp, now, self.max_torque_age_s, "torques")
            tau = conv.joint_torques_array(msg, self.joint_names)
        except conv.ConversionError as err:
            self._reject("torques", str(err))
            return
        try:
            bounds.check_torque_magnitude(tau, self.tau_min, self.tau_max,
                                          self.torque_reject_factor, self.joint_names)
        except bounds.BoundsError as err:
            self._reject("absurd_torques", str(err))
            return
        if self.pins.unsafe:
            self._reject("input_publishers", f"safe state: {self.pins.unsafe_reason()}")
            return
        if self.q_m is None:
            self._reject("no_joint_state", "no joint state received yet")
            return
        age = now - self.q_m_stamp_s
        if age > self.max_joint_state_age_s:
            self._reject("stale_joint_state",
                         f"latest joint state is {age * 1e3:.1f} ms old "
                         f"> {self.max_joint_state_age_s * 1e3:.1f} ms")
            return
        if self.q_m_mode == "latest":
            q_ref = self.q_m
        else:
            if self.q_m_latched is None:
                self.q_m_latched = self.q_m.copy()
                self.get_logger().info(f"latched q_m = {np.round(self.q_m_latched, 4).tolist()}")
            q_ref = self.q_m_latched
        excess = np.maximum(tau - self.tau_max, self.tau_min - tau)
        if np.any(excess > 0.0):
            j = int(np.argmax(excess))
            self.clamped_count += 1
            self.throttled.warning("clamped", lambda: (
                f"torques outside the limits clamped ({self.clamped_count} messages so far): "
                f"{self.joint_names[j]} {tau[j]:.3f} N m not in [{self.tau_min[j]:.2f}, "
                f"{self.tau_max[j]:.2f}] N m"))
        q_d = setpoint_q_d(tau, q_ref, self.k_p, self.tau_min, self.tau_max)
        # Safety: the impedance torque k_p (q_d - q) at the latest measured q stays within the
        # limits too (with a latched q_m a finger that moved far would otherwise see more).
        q_d_safe = np.clip(q_d, self.q_m + self.tau_min / self.k_p,
                           self.q_m + self.tau_max / self.k_p)
        if np.any(q_d_safe != q_d):
            self.safety_clipped_count += 1
            self.throttled.warning("safety_clipped", lambda: (
                "set-point limited so that k_p (q_d - q_m) stays within the torque limits at the "
                f"measured joint angles ({self.safety_clipped_count} messages so far)"))
            q_d = q_d_safe
        self.last_q_d = q_d
        self.cmd_pub.publish(conv.position_commands(q_d, self.joint_names))
        self.ramp.note_applied(now)  # the ramp's time counts from here (ramp.wait_for_torques)
        self.setpoints += 1
        self.torques_stamp_s = conv.stamp_to_s(msg.header.stamp)
        self.setpoint_latency.add(time.perf_counter() - t0)

    @guarded
    def _on_lifted(self, msg: Bool) -> None:
        self.lifted_signal = bool(msg.data)

    @guarded
    def _on_lift_pose(self, msg: PoseStamped) -> None:
        z = float(msg.pose.position.z)
        if not np.isfinite(z):
            self.rejections["lift_pose"] += 1
            self.throttled.warning("lift_pose", "ignoring lift_pose with non-finite z")
            return
        if self.ramp.state == RampState.RAMPING and self.lift_z0_m is None:
            self.lift_z0_m = z
        if self.lift_z0_m is None:
            return
        self.lift_height_m = z - self.lift_z0_m
        if self.ramp.state != RampState.RAMPING or not self.is_active or self.pins.unsafe:
            return  # paused (inactive, safe state): the ramp's timer takes it up when resumed
        # the lift counts at the pose's own time (GravityRamp.observe_lift_height), not at
        # whenever this callback runs; a stamp off the node's clock counts at now
        now = self._now_s()
        t_meas = conv.stamp_to_s(msg.header.stamp)
        t_first = self.ramp.history[0][0] if self.ramp.history else now
        # (STAMP_TOL_S: a pose stamped at the ramp's start reads the same time through
        # sec + nanosec * 1e-9 as the clock's nanoseconds * 1e-9 only to about 1 ulp)
        if not t_first - STAMP_TOL_S <= t_meas <= now + self.max_joint_state_age_s:
            self.rejections["lift_pose_stamp"] += 1
            self.throttled.warning("lift_pose_stamp", lambda: (
                f"lift_pose stamped {t_meas:.3f} s, outside the ramp's time [{t_first:.3f}, "
                f"{now:.3f}] s (unstamped, or another clock?): counted at now"))
            t_meas = now
        if self.ramp.observe_lift_height(t_meas, self.lift_height_m):
            self.ramp_pub.publish(conv.make_gravity_ramp(self.ramp,
                                                         self.get_clock().now().to_msg()))

    @guarded
    def _on_ramp_timer(self) -> None:
        if self.pins.unsafe:  # safe state: the ramp pauses (as while inactive)
            self.ramp.skip_to(self._now_s())
            return
        self.ramp.update(self._now_s(), lifted=self.lifted_signal or None,
                         lift_height_m=self.lift_height_m)
        self.ramp_pub.publish(conv.make_gravity_ramp(self.ramp, self.get_clock().now().to_msg()))

    @guarded_service
    def _on_start_ramp(self, request, response):
        if not self.is_active:
            response.success = False
            response.message = f"not active ({self.lifecycle_state}): activate impedance_setpoint"
            return response
        try:
            self.ramp.start(self._now_s())
        except ValueError as err:
            response.success, response.message = False, str(err)
            return response
        self.lift_z0_m, self.lift_height_m, self.lifted_signal = None, None, False
        self.q_m_latched = None
        response.success, response.message = True, "ramp started"
        return response

    @guarded_service
    def _on_reset_ramp(self, request, response):
        self.ramp.reset()
        self.lift_z0_m, self.lift_height_m, self.lifted_signal = None, None, False
        self.q_m_latched = None
        response.success, response.message = True, "ramp reset"
        return response

    @guarded_service
    def _on_latch(self, request, response):
        self.q_m_latched = None
        response.success, response.message = True, "q_m is latched at the next torque message"
        return response


def main(args=None) -> None:
    run_node(ImpedanceSetpointNode, args)


if __name__ == "__main__":
    main()
