"""torque_predictor: joint torques for the current grasp (paper Eq. 7), as a topic and a service.

A managed (lifecycle) node (``tmd_torque.ros.lifecycle``: the states, ``autostart``, the
``~/change_state`` / ``~/get_state`` services):

    unconfigured  parameters declared; no topic, no service of its own
    configure     parameters read and checked, the predictor made: the network loads and
                  hash-checks its weights here (missing or corrupt weights, an unknown
                  predictor or runtime, a bad ``f_g_source``: FAILURE with the reason logged,
                  unconfigured) and warms up (its runtime's first inferences on a dummy grid of
                  the real shape, ``runtime.NetworkPredictor.warm_up``); in the node's own
                  process the objects made so far leave the garbage collector's sweeps
                  (``gc.freeze``) and the executor thread takes ``realtime_priority`` (so
                  the latched grid's encoder, which runs when the grid arrives, runs under
                  it); the
                  subscriptions, the ``torques`` lifecycle publisher, ``predict_torques`` and
                  the (stopped) publishing timer made
    inactive      inputs are taken and kept (checked as always), no torques are published;
                  ``predict_torques`` answers success=false "not active (inactive) ..."
    activate      the timer starts: torques at ``publish_rate_hz`` while the inputs are fresh,
                  ``predict_torques`` serves
    deactivate    the timer stops: no torques (impedance_setpoint then publishes no set-point
                  and sim_bridge holds), ``predict_torques`` says not active
    cleanup       releases everything configure made, the predictor (and its runtime) included

With ``autostart`` (default true) it configures and activates itself at start, so that
``ros2 run tmd_torque torque_predictor`` alone works as before and a failing configure ends the
process with its error; bringup starts it with ``autostart:=false`` and drives the transitions.

Subscribes
    ``joint_states`` (sensor_msgs/JointState, sensor-data QoS): measured joint angles q.
    ``hand_pose`` (geometry_msgs/PoseStamped, frame_id ``object_frame``): the hand (palm) pose
        in the object frame; only predictors that need it (network, optimizer) wait for it.
    ``gravity_ramp`` (tmd_torque_msgs/GravityRamp): the F_g estimate, if ``f_g_source`` is
        ``gravity_ramp``.
    ``sdf_grid`` (tmd_torque_msgs/SdfGrid, transient local, frame_id ``hand_frame``): the latest
        observation (kept as the message; a predictor that needs a grid gets it converted once,
        and its per-grid work, the network's encoder, runs here, when the grid arrives, so that
        a torque message's compute time is the per-step part, the head).
    A message in another frame than these parameters say is ignored with the reason.
Publishes
    ``torques`` (tmd_torque_msgs/JointTorques, reliable, depth 1) at ``publish_rate_hz`` while
    active and the inputs are fresh; always clamped to the hand's torque limits, with the
    predictor's name and its compute time.
    ``/diagnostics`` (every second in every state): ``torque_predictor: torque prediction`` (in a
        namespace with it: ``left/torque_predictor: torque prediction``)
        with the lifecycle state, the predictor, why no torques are published
        (``waiting_for``), the inputs' ages, the compute time per torque message (a step on
        the cached grid), per grid (the encoder and the grid's contact field) and of a new grid
        (that and the first step on it, where one ran: ``new_grid_latency``) (p50 / p99, ms,
        since configure), rejections per reason. OK while publishing, inactive, or waiting for
        the gravity ramp to start (the idle state); WARN while an input is missing or stale
        although the ramp runs, or while rejections grow.
Services
    ``predict_torques`` (tmd_torque_msgs/PredictTorques): a prediction for the grasp state in the
    request (and its grid, or the latest one on the topic), while active. Bad requests (and any
    request while inactive) get success=false and a message saying why; nothing else changes.

Parameters: tmd_torque/ros/params/torque_predictor.yaml: writable while unconfigured or
inactive, read at configure; dynamic while active: ``f_g_n``, ``publish_rate_hz``,
``max_input_age_s``, ``max_ramp_age_s``. The predictor's options: ``torques.options``.

Pinned inputs (``tmd_torque.ros.pinning``; parameter ``pin_publishers``, default true):
``joint_states``, ``hand_pose``, ``gravity_ramp`` and ``sdf_grid`` are taken only from the
publisher pinned on each topic (afresh at every activation). While one of them has a second (or
a foreign) publisher the node is in its safe state: no torques are published (impedance_setpoint
then sends no set-point and sim_bridge holds), its fresh inputs are forgotten,
``predict_torques`` on the topic's grid answers success=false, and it reports ERROR on
``/diagnostics`` (status ``torque_predictor: input publishers``).

Every request is answered. ``predict_torques`` keeps ``qos.SERVICE_DEPTH`` requests (the rclpy
default of 10 dropped all but about 20 of a burst of 500 without an answer) and answers the ones
waiting in the same executor turn (``services.serve_draining``); the predictions it computes may
take at most ``service_time_share`` of the wall time (a budget refilled at that rate, at most
one publishing period's share: the torques topic keeps its rate), and a request that finds the
budget spent answers success=false "busy" at once.

F_g comes from the gravity ramp (``f_g_source: gravity_ramp``, default; objects of unknown mass,
Sec. V-D) or from the ``f_g_n`` parameter (``f_g_source: parameter``, known mass). A missing or
stale input publishes nothing and says so (throttled log, ``self.rejections``).
"""

from __future__ import annotations

import collections
import gc
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from tmd_torque import torques as predictors
from tmd_torque.hand import description as hand
from tmd_torque.ros import conversions as conv
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.lifecycle import ManagedNode
from tmd_torque.ros.node_main import ThrottledLog, guarded, run_node, set_realtime_priority
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.pinning import PublisherPins
from tmd_torque.ros.qos import LATCHED, RELIABLE_1
from tmd_torque.ros.services import serve_draining
from tmd_torque.torques.options import check_trained_grid, predictor_options
from tmd_torque_msgs.msg import GravityRamp, JointTorques, SdfGrid
from tmd_torque_msgs.srv import PredictTorques

F_G_SOURCES = ("gravity_ramp", "parameter")
#: the <what> of the node's DiagnosticStatus name ``"torque_predictor: <what>"``
STATUS_WHAT = "torque prediction"
#: why no torques are published that is the normal idle state (the ramp waits to start)
IDLE_REASONS = ("no gravity_ramp estimate received yet",
                "gravity ramp is idle (call impedance_setpoint/start_ramp)")
#: Ramp states whose estimate is meaningful for a prediction.
ACTIVE_RAMP_STATES = (GravityRamp.STATE_RAMPING, GravityRamp.STATE_LIFTED,
                      GravityRamp.STATE_SATURATED)


class TorquePredictorNode(ManagedNode):
    """The managed torque predictor (module docstring: its states and transitions)."""

    #: set by ``main``: the node runs in its own process, so ``realtime_priority`` may change
    #: the scheduling of its executor thread
    own_process = False

    def __init__(self, **kwargs) -> None:
        super().__init__("torque_predictor", **kwargs)
        #: the parameters (tmd_torque/ros/params/torque_predictor.yaml)
        self.params = NodeParameters(self, "torque_predictor", on_change=self._on_params)
        # named with the namespace (``left/torque_predictor: ...``): the demo of each hand reads
        # its own
        self.diagnostics = diag.NodeDiagnostics(self, STATUS_WHAT, self.status,
                                                level=self.status_level, qualified=True)
        self.start_up()

    # -- parameters and status ----------------------------------------------------------------
    def _on_params(self, names: list[str]) -> None:
        """Apply the dynamic parameters that changed (f_g_n is read at every prediction)."""
        if not hasattr(self, "timer") or self.lifecycle_state == "unconfigured":
            return
        gp = self.get_parameter
        self.max_input_age_s = float(gp("max_input_age_s").value)
        self.max_ramp_age_s = float(gp("max_ramp_age_s").value)
        if "publish_rate_hz" in names:
            was_running = not self.timer.is_canceled()
            self._owned.remove(self.timer)
            self.destroy_timer(self.timer)
            self.timer = self.own(self.create_timer(1.0 / float(gp("publish_rate_hz").value),
                                                    self._on_timer))
            if not was_running:
                self.timer.cancel()
        self.get_logger().info(f"parameters changed: {', '.join(names)}")

    def status(self) -> dict:
        """The node's /diagnostics content (``STATUS_WHAT``): lifecycle state, the predictor,
        why no torques are published (None while they are), the inputs' ages, the compute
        time per torque message and per grid (p50 / p99, ms), rejections per reason."""
        state = self.lifecycle_state
        content = {"state": state}
        if state == "unconfigured" or getattr(self, "predictor", None) is None:
            return content
        now = self._now_s()
        ramp_s = None if self.ramp is None else conv.stamp_to_s(self.ramp.header.stamp)
        grid_s = None if self.grid_msg is None else conv.stamp_to_s(self.grid_msg.header.stamp)
        content.update({
            "predictor": self.predictor.name,
            "f_g_source": self.f_g_source,
            "waiting_for": self.waiting_for,
            "joint_state_age_s": diag.age_s(now, self.q_stamp_s),
            "hand_pose_age_s": diag.age_s(now, self.hand_pose_stamp_s),
            "gravity_ramp_age_s": diag.age_s(now, ramp_s),
            "sdf_grid_age_s": diag.age_s(now, grid_s),
            "compute_latency": self.compute_latency.summary(),
            "grid_latency": self.grid_latency.summary(),
            "new_grid_latency": self.new_grid_latency.summary(),
            "torques": self.published,
            "rejections": dict(self.rejections),
        })
        return content

    def status_level(self, content, previous) -> tuple[bytes, str]:
        """OK while publishing, inactive, or waiting for the ramp to start (the idle state);
        WARN while an input is missing or stale although the ramp runs, or while rejections
        (of messages and requests: not the waiting) grow."""
        problems = []
        waiting = content.get("waiting_for")
        if content.get("state") == "active" and waiting and waiting not in IDLE_REASONS:
            problems.append((diag.WARN, f"no torques: {waiting}"))
        counted = {k: v for k, v in (content.get("rejections") or {}).items() if k != "timer"}
        before = {k: v for k, v in ((previous or {}).get("rejections") or {}).items()
                  if k != "timer"}
        level, message = diag.node_level({**content, "rejections": counted},
                                         {"rejections": before} if previous else None, problems)
        if content.get("state") == "active" and waiting in IDLE_REASONS:
            message += "; idle: waiting for the gravity ramp"
        return level, message

    # -- lifecycle (module docstring) --------------------------------------------------------
    def summary(self) -> str:
        return f"predictor {self.predictor.name}, F_g from {self.f_g_source}"

    def _configure(self) -> None:
        """Read and check the parameters, make the predictor (the network loads and checks its
        weights here), the topics, the service and the (cancelled) publishing timer."""
        gp = self.get_parameter
        self.joint_names = list(hand.ACTUATED_JOINT_NAMES)
        name = gp("predictor").value
        # missing, corrupt or mismatched network weights fail the configure
        options = predictor_options(name, object_spec=gp("object_spec").value,
                                    network_weights=gp("network_weights").value,
                                    network_runtime=gp("network_runtime").value,
                                    network_warm_up_rounds=gp("network_warm_up_rounds").value)
        self.f_g_source = gp("f_g_source").value  # one of F_G_SOURCES (the schema checks)
        self.max_input_age_s = float(gp("max_input_age_s").value)
        self.max_ramp_age_s = float(gp("max_ramp_age_s").value)
        self.object_frame = str(gp("object_frame").value)
        self.hand_frame = str(gp("hand_frame").value)
        # the network predictor warms itself up as it is built (before the node can activate)
        self.predictor = predictors.make_predictor(name, **options)

        self.q: np.ndarray | None = None
        self.q_stamp_s: float | None = None
        self.hand_pose: tuple[np.ndarray, np.ndarray] | None = None
        self.hand_pose_stamp_s: float | None = None
        self.ramp: GravityRamp | None = None
        self.grid_msg: SdfGrid | None = None
        self._grid_cache: tuple | None = None
        #: ``conv.sdf_grid_array`` of the latest grid while ``_topic_grid`` has not taken it
        self._grid_converted: tuple | None = None
        self._grid_version = 0
        self.rejections: collections.Counter[str] = collections.Counter()
        self.throttled = ThrottledLog(self.get_logger(), 1.0)
        #: wall time (s) of the per-grid work (the network's encoder) on the latest grids
        self.prepare_times_s: collections.deque[float] = collections.deque(maxlen=1000)
        #: the predictor's compute time per torque message, and the per-grid work
        self.compute_latency = diag.LatencyWindow()
        self.grid_latency = diag.LatencyWindow()
        #: a new grid's whole cost: its per-grid work plus the first step on it (the encoder,
        #: the contact field, the features and the head); the per-grid part waits here for it
        #: (a grid replaced before any step ran on it, e.g. while the ramp is idle, counts
        #: with its per-grid work alone)
        self.new_grid_latency = diag.LatencyWindow()
        self._new_grid_prepare_s: float | None = None
        #: why the latest timer tick published nothing (None: it published)
        self.waiting_for: str | None = "not active yet"
        #: torque messages published
        self.published = 0

        own = self.own
        self.torque_pub = own(self.create_lifecycle_publisher(JointTorques, "torques",
                                                              RELIABLE_1))
        pins = self.pins = PublisherPins(self, bool(gp("pin_publishers").value),
                                         on_change=self._on_pins_changed)
        own(pins.subscribe(JointState, "joint_states", self._on_joint_state,
                           qos_profile_sensor_data))
        own(pins.subscribe(PoseStamped, "hand_pose", self._on_hand_pose,
                           qos_profile_sensor_data))
        own(pins.subscribe(GravityRamp, "gravity_ramp", self._on_ramp, RELIABLE_1))
        own(pins.subscribe(SdfGrid, "sdf_grid", self._on_grid, LATCHED))
        for entity in pins.make_monitor():
            own(entity)
        period_s = 1.0 / float(gp("publish_rate_hz").value)
        #: predict_torques' compute budget (s): refilled at service_time_share s per s, at most
        #: one publishing period's share (module docstring)
        self.service_share = float(gp("service_time_share").value)
        self.service_budget_cap_s = self.service_share * period_s
        self.service_budget_s = self.service_budget_cap_s
        self._service_budget_t = time.monotonic()
        #: predict_torques answered busy (over the budget)
        self.service_busy = 0
        own(serve_draining(self, PredictTorques, "predict_torques", self._on_predict))
        self.timer = own(self.create_timer(period_s, self._on_timer))
        self.timer.cancel()  # runs while active
        pins.check(force_report=True)
        if self.own_process:
            # what configure made lives as long as the node: out of the collector's sweeps, so
            # that a collection in a control step walks only the objects made since (a node
            # made inside another process, e.g. a test, leaves that process's collector alone)
            gc.collect()
            gc.freeze()
            self._set_scheduling()

    def _set_scheduling(self) -> None:
        """``realtime_priority`` for the executor thread (main() runs it in the main thread),
        once, at the end of the first configure: the inputs that arrive from then on (the
        latched sdf_grid first, whose encoder runs at once, while the node is still inactive)
        are taken under it, not only the steps after the activation."""
        if getattr(self, "_scheduling_set", False):
            return
        said = set_realtime_priority(int(self.get_parameter("realtime_priority").value))
        (self.get_logger().warning if said.startswith("could not") else
         self.get_logger().info)(f"scheduling: {said}")
        self._scheduling_set = True

    def _activate(self) -> None:
        self.timer.reset()
        self.pins.repin()  # the publishers of now are the ones to follow
        self.get_logger().info(f"active: publishing torques ({self.predictor.name}) and "
                               "answering predict_torques")

    def _deactivate(self) -> None:
        self.timer.cancel()
        self.get_logger().info("inactive: no torques published; predict_torques answers "
                               "success=false (not active)")

    def _release(self) -> None:
        super()._release()
        self.predictor = None  # the network's runtime session goes with it
        if self.own_process:
            gc.unfreeze()  # configure's objects may be collected again

    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _warn(self, reason: str, text: str) -> None:
        """Count the rejection and log it at most once a second PER REASON (rclpy's throttle is
        per call site: one reason logging every second would hide every other one)."""
        self.rejections[reason] += 1
        self.throttled.warning(reason, text)

    # -- inputs ---------------------------------------------------------------------------
    def _on_pins_changed(self, pins: PublisherPins) -> None:
        """Enter the safe state (module docstring): forget the fresh inputs, say so."""
        if pins.unsafe:
            self.q = self.q_stamp_s = None
            self.hand_pose = self.hand_pose_stamp_s = None
            self.get_logger().error(f"safe state: no torques published: "
                                    f"{pins.unsafe_reason()}", throttle_duration_sec=1.0)

    @guarded
    def _on_joint_state(self, msg: JointState) -> None:
        try:
            conv.check_age(msg.header.stamp, self._now_s(), self.max_input_age_s, "joint_states")
            self.q = conv.joint_state_positions(msg, self.joint_names)
            self.q_stamp_s = conv.stamp_to_s(msg.header.stamp)
        except conv.ConversionError as err:
            self._warn("joint_state", f"ignoring joint state: {err}")

    @guarded
    def _on_hand_pose(self, msg: PoseStamped) -> None:
        try:
            if msg.header.frame_id != self.object_frame:
                raise conv.ConversionError(f"hand_pose: frame_id {msg.header.frame_id!r}, "
                                           f"expected {self.object_frame!r}")
            conv.check_age(msg.header.stamp, self._now_s(), self.max_input_age_s, "hand_pose")
            self.hand_pose = conv.pose_to_arrays(msg.pose)
            self.hand_pose_stamp_s = conv.stamp_to_s(msg.header.stamp)
        except conv.ConversionError as err:
            self._warn("hand_pose", f"ignoring hand pose: {err}")

    @guarded
    def _on_ramp(self, msg: GravityRamp) -> None:
        if not np.isfinite(msg.f_g_estimate_n) or msg.f_g_estimate_n < 0.0:
            self._warn("gravity_ramp", f"ignoring gravity_ramp with F_g {msg.f_g_estimate_n}")
            return
        self.ramp = msg

    def _check_grid_frame(self, msg: SdfGrid) -> None:
        if msg.header.frame_id != self.hand_frame:
            raise conv.ConversionError(f"sdf_grid: frame_id {msg.header.frame_id!r}, expected "
                                       f"{self.hand_frame!r}")

    @guarded
    def _on_grid(self, msg: SdfGrid) -> None:
        try:
            # sizes, resolution, NaN (tmd_torque.bounds): converted once, the array kept
            converted = conv.sdf_grid_array(msg)
            self._check_grid_frame(msg)
        except conv.ConversionError as err:
            self._warn("sdf_grid", f"ignoring sdf_grid: {err}")
            return
        self.grid_msg = msg
        self._grid_cache = None  # converted once per received grid
        self._grid_converted = converted if self.predictor.needs_grid else None
        self._grid_version += 1
        if self.predictor.needs_grid and self.predictor.prepare is not None:
            # the per-grid work (the network's encoder) now, not in the next prediction: the
            # torques' compute time is then the per-step part (the head)
            try:
                grid, key = self._topic_grid()
                t0 = time.perf_counter()
                self.predictor.prepare(grid, key)
                self.prepare_times_s.append(time.perf_counter() - t0)
                self.grid_latency.add(self.prepare_times_s[-1])
                if self._new_grid_prepare_s is not None:  # replaced before a step ran on it
                    self.new_grid_latency.add(self._new_grid_prepare_s)
                self._new_grid_prepare_s = self.prepare_times_s[-1]
            except (ValueError, conv.ConversionError) as err:
                self._warn("sdf_grid", f"sdf_grid not usable: {err}")

    def _topic_grid(self):
        """(array, key) of the latest sdf_grid: converted and checked once per message; the key
        (a version counter) lets a predictor cache its work per grid (the network's encoder)."""
        if self._grid_cache is None:
            converted, self._grid_converted = self._grid_converted, None
            self._grid_cache = (self._grid_array(self.grid_msg, converted),
                                ("topic", self._grid_version))
        return self._grid_cache

    # -- prediction -----------------------------------------------------------------------
    def _f_g_now(self, now_s: float) -> float:
        if self.f_g_source == "parameter":
            return float(self.get_parameter("f_g_n").value)
        if self.ramp is None:
            raise ValueError("no gravity_ramp estimate received yet")
        if self.ramp.state not in ACTIVE_RAMP_STATES:
            raise ValueError("gravity ramp is idle (call impedance_setpoint/start_ramp)")
        age = now_s - conv.stamp_to_s(self.ramp.header.stamp)
        if age > self.max_ramp_age_s:
            raise ValueError(f"gravity_ramp estimate is stale ({age * 1e3:.0f} ms)")
        return float(self.ramp.f_g_estimate_n)

    def _grid_array(self, msg: SdfGrid | None, converted=None):
        """The grid array of ``msg`` for the predictor (None if it needs none); ``converted``:
        ``conv.sdf_grid_array(msg)`` if already made (``_on_grid``)."""
        if not self.predictor.needs_grid:
            return None
        if msg is None:
            raise ValueError("no SDF grid received yet")
        grid, spec = conv.sdf_grid_array(msg) if converted is None else converted
        check_trained_grid(spec)
        return grid

    def _publish(self, prediction: predictors.Prediction, f_g_n: float) -> JointTorques:
        return conv.make_joint_torques(
            self.joint_names, prediction.tau_nm, stamp=self.get_clock().now().to_msg(),
            f_g_n=f_g_n, predictor=prediction.predictor,
            compute_time_s=prediction.compute_time_s, clamped=prediction.clamped)

    @guarded
    def _on_timer(self) -> None:
        now = self._now_s()
        try:
            if self.pins.unsafe:
                raise ValueError(f"safe state: {self.pins.unsafe_reason()}")
            if self.q is None or now - self.q_stamp_s > self.max_input_age_s:
                raise ValueError("no fresh joint state")
            pose = None
            if self.predictor.needs_hand_pose:
                if self.hand_pose is None or now - self.hand_pose_stamp_s > self.max_input_age_s:
                    raise ValueError("no fresh hand pose")
                pose = self.hand_pose
            f_g = self._f_g_now(now)
            grid, key = self._topic_grid() if self.predictor.needs_grid else (None, None)
            inp = predictors.PredictionInput(
                q_rad=self.q, f_g_n=f_g,
                p_object_hand_m=None if pose is None else pose[0],
                quat_xyzw_object_hand=None if pose is None else pose[1],
                sdf=grid, grid_key=key)
            prediction = predictors.predict_safe(self.predictor, inp)
        except (ValueError, conv.ConversionError) as err:
            self.waiting_for = str(err)
            self._warn("timer", f"no torques published: {err}")
            return
        self.waiting_for = None
        self.compute_latency.add(prediction.compute_time_s)
        if self._new_grid_prepare_s is not None:  # the first step on a new grid
            self.new_grid_latency.add(self._new_grid_prepare_s + prediction.compute_time_s)
            self._new_grid_prepare_s = None
        self.published += 1
        self.torque_pub.publish(self._publish(prediction, f_g))

    def _on_predict(self, request: PredictTorques.Request, response: PredictTorques.Response):
        if not self.is_active:
            self.rejections["inactive"] += 1
            response.success = False
            response.message = (f"not active ({self.lifecycle_state}): activate "
                                f"{self.get_name()} over its change_state service")
            return response
        t_now = time.monotonic()
        self.service_budget_s = min(self.service_budget_cap_s, self.service_budget_s
                                    + self.service_share * (t_now - self._service_budget_t))
        self._service_budget_t = t_now
        if self.service_budget_s <= 0.0:
            self.service_busy += 1
            response.success = False
            response.message = (f"busy: the compute budget of predict_torques "
                                f"({self.service_share:.0%} of the time) is spent; try again")
            return response
        try:
            return self._predict(request, response)
        finally:
            self.service_budget_s -= time.monotonic() - t_now

    def _predict(self, request: PredictTorques.Request, response: PredictTorques.Response):
        try:
            q, f_g, p, quat = conv.grasp_state_arrays(request.grasp_state, self.joint_names)
            if request.use_grid:  # checked whether or not the predictor uses it
                conv.validate_sdf_grid(request.grid)
                self._check_grid_frame(request.grid)
            if request.use_grid or not self.predictor.needs_grid:
                grid, key = self._grid_array(request.grid if request.use_grid else None), None
            elif self.pins.enabled and self.pins.pins["sdf_grid"].unsafe:
                raise ValueError(f"safe state, the topic's grid is not used: "
                                 f"{self.pins.unsafe_reason()}")
            else:
                grid, key = self._topic_grid()
            inp = predictors.PredictionInput(q_rad=q, f_g_n=f_g, p_object_hand_m=p,
                                             quat_xyzw_object_hand=quat, sdf=grid,
                                             grid_key=key)
            prediction = predictors.predict_safe(self.predictor, inp)
        except (ValueError, conv.ConversionError) as err:
            self.rejections["service"] += 1
            response.success, response.message = False, f"rejected: {err}"
            return response
        except Exception as err:  # a handler never dies: answer and keep serving
            self.rejections["service"] += 1
            response.success = False
            response.message = f"internal error: {type(err).__name__}: {err}"
            self.get_logger().error(response.message)
            return response
        response.torques = self._publish(prediction, f_g)
        response.success = True
        response.message = "clamped to the torque limits" if prediction.clamped else "ok"
        return response


def main(args=None) -> None:
    # the node's own process: realtime_priority applies (a node made inside another process,
    # e.g. a test, leaves that process's scheduling alone)
    TorquePredictorNode.own_process = True
    run_node(TorquePredictorNode, args)


if __name__ == "__main__":
    main()
