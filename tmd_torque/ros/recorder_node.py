"""recorder: record a grasp episode (the suite's topics) to a rosbag2 bag (MCAP storage).

    recorder --ros-args -p output:=/tmp/episode [-p topics:="[joint_states, /tf, /tf_static]"]
             [-p scenario.object_spec:=ycb:006_mustard_bottle -p scenario.grasp_file:=... ]

``output`` is the bag directory rosbag2 reads (``ros2 bag info`` / ``ros2 bag play``):
``<output>/<name>_0.mcap`` and ``<output>/metadata.yaml`` (format: ``tmd_torque.ros.bag``).
Subscribes raw (serialised CDR; only the scenario and the gravity ramp are also decoded, for the
notes below) to every topic in ``topics`` (default: all of ``tmd_torque.ros.suite.EPISODE_TOPICS``,
``/tf``, ``/tf_static`` and ``robot_description`` included, so that a viewer shows the hand moving
in the bag) with the QoS of its role, and writes each message with its receive time. Each topic
is recorded with the QoS its publishers offer, as rosbag2's recorder does: from the ROS graph
(``get_publishers_info_by_topic``, one profile per publisher, and the publishers' type hash) when
its first message arrives, else the suite's own publisher QoS
(``OFFERED_QOS``); so ``ros2 bag play`` offers ``sdf_grid`` and the scenario latched again. The
``scenario.*`` parameters are stored as the bag's ``custom_data`` (``scenario.<key>``: notes for
the reader; ``replay`` takes the scenario from the recorded ``/sim_bridge/scenario`` topic). A
parameter left empty is filled from what the suite published while recording: object, mass,
grasp file and index, seed and epoch from the last ``/sim_bridge/scenario``
(``SCENARIO_FROM_SIM``), and, at the end, the gravity ramp's last state (``scenario.f_g_*``:
``GRAVITY_RAMP_FIELDS``, the F_g estimate and its ramp) and the true weight m g.

The bag is written to ``<output>.part/`` and appears (directory rename) when the node stops.
Parameters: tmd_torque/ros/params/recorder.yaml (read at start). ``/diagnostics`` (every
second): ``recorder: episode recording``, messages written, topics seen, flush time (p50 / p99,
ms), rejections per reason.

Crash-safe: every ``flush_period_s`` (default 1 s) the chunk in progress is written and fsynced,
so after a crash (kill -9) everything up to the last flush is recovered by ``tmd-torque bag
recover <output>.part`` (writes ``<output>``). Messages larger than
``tmd_torque.bounds.MESSAGE_BYTES_MAX`` are not recorded (counted, warned). rosbag2 is not on
PyPI, so here the bags are checked with rosbags' reader and mcap_ros2's independent decoder.
"""

from __future__ import annotations

import collections
import json
import os
import time

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rclpy.topic_endpoint_info import TopicEndpointInfo

from tmd_torque import bounds
from tmd_torque.ros import diagnostics as diag
from tmd_torque.ros.bag import BagWriter, message_class, type_description_hash
from tmd_torque.ros.node_main import guarded, run_node
from tmd_torque.ros.parameters import NodeParameters
from tmd_torque.ros.suite import EPISODE_TOPICS

QOS_BY_ROLE = {
    "sensor": qos_profile_sensor_data,
    # a deep queue so that a recorder busy writing never drops what a reliable writer delivered
    "reliable": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    "latched": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL),
}
#: What the suite's publishers offer, by the QoS role of the topic (``EPISODE_TOPICS``): the
#: nodes' constants (sensor data; ``RELIABLE_1`` / ``COMMANDS_QOS``: reliable, keep last 1;
#: ``LATCHED`` / ``GRID_QOS``: reliable, transient local, keep last 1).
PUBLISHER_QOS_BY_ROLE = {
    "sensor": qos_profile_sensor_data,
    "reliable": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
    "latched": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL),
}
#: Topics whose publisher offers other than its role's: sim_bridge's ``JOINT_STATES_QOS``
#: (reliable, depth 10, as ros2_control's joint_state_broadcaster), ``RELIABLE_1``
#: (contact_markers) and state_publisher's ``TF_QOS`` (tf2_ros's dynamic broadcaster: reliable,
#: volatile, depth 100). test_ros_recorder checks all of these against the nodes' modules.
OFFERED_QOS_OVERRIDES = {
    "joint_states": QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
    "contact_markers": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE),
    "/tf": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE),
}
#: the recorder's own subscription QoS where its role's differs: /tf_static has one latched
#: publisher per static broadcaster, each delivering its sample late (tf2_ros's listener: 100)
RECORD_QOS_OVERRIDES = {
    "/tf_static": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL),
}
#: the <what> of the node's DiagnosticStatus name ``"recorder: <what>"``
STATUS_WHAT = "episode recording"
SCENARIO_KEYS = ("object_spec", "grasp_file", "grasp_index", "seed", "note")
#: custom_data key -> key of sim_bridge's ``~/scenario`` JSON (sim_bridge_node.Scenario.describe)
SCENARIO_FROM_SIM = {"object_spec": "object_spec", "grasp_file": "grasp_file",
                     "grasp_index": "grasp_index", "seed": "seed", "mass_kg": "mass_kg",
                     "epoch": "epoch"}
#: custom_data ``scenario.<key>`` <- the last tmd_torque_msgs/GravityRamp's field
GRAVITY_RAMP_FIELDS = {"f_g_estimate_n": "f_g_estimate_n", "f_g_start_n": "f_g_start_n",
                       "f_g_max_n": "f_g_max_n", "f_g_rate_n_per_s": "rate_n_per_s",
                       "lift_height_m": "lift_height_m"}
STANDARD_GRAVITY_M_S2 = 9.80665


def suite_offered_qos(topic: str) -> QoSProfile:
    """The QoS the suite's publisher of an episode topic (a key of ``EPISODE_TOPICS``) offers."""
    if topic in OFFERED_QOS_OVERRIDES:
        return OFFERED_QOS_OVERRIDES[topic]
    return PUBLISHER_QOS_BY_ROLE[EPISODE_TOPICS[topic][1]]


def offered_qos_and_hash(topic: str, type_name: str,
                         publishers: list[TopicEndpointInfo]) -> tuple[list[QoSProfile], str]:
    """What a topic is recorded with, as rosbag2's recorder does (recorder.cpp
    ``offered_qos_profiles_for_topic`` / ``type_description_hash_for_topic``): the QoS profile
    of every publisher in the graph and their type hash; without publishers in the graph, the
    suite's publisher QoS and the installed type's hash."""
    hashes = {str(p.topic_type_hash) for p in publishers if p.topic_type_hash.version > 0}
    type_hash = hashes.pop() if len(hashes) == 1 else type_description_hash(type_name)
    if publishers:
        return [p.qos_profile for p in publishers], type_hash
    return [suite_offered_qos(topic)], type_hash


class RecorderNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        #: the parameters (tmd_torque/ros/params/recorder.yaml; topics: EPISODE_TOPICS names)
        self.params = NodeParameters(self, "recorder")
        output = self.get_parameter("output").value
        if not output:
            raise ValueError("parameter 'output' (the bag directory) is required")
        topics = list(self.get_parameter("topics").value)  # episode topics (the schema checks)
        self.rejections: collections.Counter[str] = collections.Counter()
        self.flush_latency = diag.LatencyWindow()
        self.writer = BagWriter(os.path.abspath(output))
        #: the scenario.* parameters given (they win over what the suite publishes)
        self.scenario_given = {k: str(self.get_parameter(f"scenario.{k}").value)
                               for k in SCENARIO_KEYS}
        self.scenario = dict(self.scenario_given)
        self._last_ramp: bytes | None = None
        self.writer.set_custom_data({f"scenario.{k}": v for k, v in self.scenario.items()})
        for topic in topics:
            type_name, role = EPISODE_TOPICS[topic]
            resolved = self.resolve_topic_name(topic)
            self.create_subscription(
                message_class(type_name), topic,
                lambda data, t=topic, r=resolved, ty=type_name: self._on_message(t, r, ty, data),
                RECORD_QOS_OVERRIDES.get(topic, QOS_BY_ROLE[role]), raw=True)
        self.create_timer(float(self.get_parameter("flush_period_s").value), self._on_flush)
        self.topics = topics
        self.diagnostics = diag.NodeDiagnostics(self, STATUS_WHAT, self.status)
        self.get_logger().info(f"recorder up: {len(topics)} topics -> {output} (flushed every "
                               f"{self.get_parameter('flush_period_s').value} s)")

    @guarded
    def _on_message(self, topic: str, resolved: str, type_name: str, data: bytes) -> None:
        t_ns = self.get_clock().now().nanoseconds
        if len(data) > bounds.MESSAGE_BYTES_MAX:
            self.rejections["too_large"] += 1
            self.get_logger().warning(
                f"not recording a {len(data)}-byte message on {resolved} (> "
                f"{bounds.MESSAGE_BYTES_MAX} bytes)", throttle_duration_sec=1.0)
            return
        if not self.writer.has_topic(resolved):
            publishers = self.get_publishers_info_by_topic(resolved)
            qos, type_hash = offered_qos_and_hash(topic, type_name, publishers)
            self.writer.add_topic(resolved, type_name, qos, type_hash=type_hash)
            self.get_logger().info(
                f"recording {resolved} ({type_name}) offered as "
                f"{[(q.reliability.name, q.durability.name) for q in qos]} by "
                f"{len(publishers) or 'the suite (not in the graph)'} publisher(s)")
        self.writer.write_serialized(resolved, type_name, data, t_ns)
        if topic == "sim_bridge/scenario":
            self._note_scenario(data)
        elif topic == "gravity_ramp":
            self._last_ramp = bytes(data)

    def _fill(self, values: dict) -> None:
        """Set the ``scenario.*`` custom data from the suite where no parameter gave it."""
        for key, value in values.items():
            if not self.scenario_given.get(key):
                self.scenario[key] = str(value)
        self.writer.set_custom_data({f"scenario.{k}": v for k, v in self.scenario.items()})

    def _note_scenario(self, data: bytes) -> None:
        from std_msgs.msg import String

        try:
            sc = json.loads(deserialize_message(data, String).data)
        except (ValueError, TypeError) as err:
            self.get_logger().warning(f"sim_bridge/scenario is not JSON ({err}); recorded, "
                                      f"not noted in the metadata")
            return
        values = {k: sc[src] for k, src in SCENARIO_FROM_SIM.items() if src in sc}
        if "mass_kg" in sc:
            values["weight_n"] = float(sc["mass_kg"]) * STANDARD_GRAVITY_M_S2
        self._fill(values)

    def _note_ramp(self) -> None:
        if self._last_ramp is None:
            return
        from tmd_torque_msgs.msg import GravityRamp

        ramp = deserialize_message(self._last_ramp, GravityRamp)
        self._fill({k: getattr(ramp, f) for k, f in GRAVITY_RAMP_FIELDS.items()})

    @guarded
    def _on_flush(self) -> None:
        t0 = time.perf_counter()
        self.writer.flush()
        self.flush_latency.add(time.perf_counter() - t0)

    def status(self) -> dict:
        """The node's /diagnostics content (``STATUS_WHAT``): the bag, messages written, topics
        seen of those subscribed, the flush time (p50 / p99, ms), rejections per reason."""
        seen = [t for t in self.topics if self.writer.has_topic(self.resolve_topic_name(t))]
        return {
            "state": f"recording {self.writer.count} message(s)",
            "bag": str(self.writer.path),
            "messages": self.writer.count,
            "topics_seen": len(seen),
            "topics": len(self.topics),
            "flush_latency": self.flush_latency.summary(),
            "rejections": dict(self.rejections),
        }

    def close(self) -> None:
        try:
            self._note_ramp()
        except Exception as err:  # noqa: BLE001 - the bag matters more than the note
            self.get_logger().warning(f"gravity_ramp not noted in the metadata: {err}")
        self.writer.close()
        self.get_logger().info(f"recorder wrote {self.writer.count} messages to "
                               f"{self.writer.path}")


def main(args=None) -> None:
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
