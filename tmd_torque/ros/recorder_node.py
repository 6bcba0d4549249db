"""recorder: record a grasp episode (the suite's topics) to an MCAP bag in the rosbag2 layout.

    recorder --ros-args -p output:=/tmp/episode.mcap [-p topics:="[joint_states, torques]"]
             [-p scenario.object_spec:=ycb:006_mustard_bottle -p scenario.grasp_file:=... ]

Subscribes raw (serialised CDR, no deserialisation) to every topic in ``topics`` (default: all of
``tmd_torque.ros.suite.EPISODE_TOPICS``) with the QoS of its role, and writes each message with its
receive time. The ``scenario.*`` parameters are stored as the bag's ``scenario`` metadata (notes
for the reader; ``replay`` takes the scenario from the recorded ``/sim_bridge/scenario`` topic).
The file appears (atomic rename) when the node stops. Crash-safe: every ``flush_period_s``
(default 1 s) the chunk in progress is written and fsynced to ``<output>.part``, so after a
crash (kill -9) everything up to the last flush is recovered by ``tmd-torque bag recover
<output>.part`` (writes ``<output>``; see ``tmd_torque.ros.bag``). Messages larger than
``tmd_torque.bounds.MESSAGE_BYTES_MAX`` are not recorded (counted, warned). It is written in the
layout rosbag2 reads
(``ros2 bag info``); that tool is not on PyPI, so here the files are checked with mcap's reader
and mcap_ros2's independent decoder instead.
"""

from __future__ import annotations

import collections
import os

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from tmd_torque import bounds
from tmd_torque.ros.bag import BagWriter, message_class
from tmd_torque.ros.node_main import guarded, run_node
from tmd_torque.ros.suite import EPISODE_TOPICS

QOS_BY_ROLE = {
    "sensor": qos_profile_sensor_data,
    # a deep queue so that a recorder busy writing never drops what a reliable writer delivered
    "reliable": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
    "latched": QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL),
}
SCENARIO_KEYS = ("object_spec", "grasp_file", "grasp_index", "seed", "note")


class RecorderNode(Node):
    def __init__(self, **kwargs) -> None:
        super().__init__("recorder", **kwargs)
        self.declare_parameter("output", "", ParameterDescriptor(
            description="path of the MCAP file to write (its folder must exist)", read_only=True))
        self.declare_parameter("topics", list(EPISODE_TOPICS), ParameterDescriptor(
            description="topics to record (names from the suite's episode topics)",
            read_only=True))
        self.declare_parameter("flush_period_s", 1.0, ParameterDescriptor(
            description="write and fsync the recording this often (s): what a crash can lose",
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)],
            read_only=True))
        for key in SCENARIO_KEYS:
            self.declare_parameter(f"scenario.{key}", "", ParameterDescriptor(
                description=f"scenario metadata stored in the bag: {key}", read_only=True))
        output = self.get_parameter("output").value
        if not output:
            raise ValueError("parameter 'output' (the MCAP path) is required")
        topics = list(self.get_parameter("topics").value)
        unknown = [t for t in topics if t not in EPISODE_TOPICS]
        if unknown:
            raise ValueError(f"unknown episode topics {unknown}; known: {list(EPISODE_TOPICS)}")
        self.rejections: collections.Counter[str] = collections.Counter()
        self.writer = BagWriter(os.path.abspath(output))
        self.writer.add_metadata("scenario", {
            k: self.get_parameter(f"scenario.{k}").value for k in SCENARIO_KEYS})
        for topic in topics:
            type_name, role = EPISODE_TOPICS[topic]
            resolved = self.resolve_topic_name(topic)
            self.create_subscription(
                message_class(type_name), topic,
                lambda data, t=resolved, ty=type_name: self._on_message(t, ty, data),
                QOS_BY_ROLE[role], raw=True)
        self.create_timer(float(self.get_parameter("flush_period_s").value), self._on_flush)
        self.get_logger().info(f"recorder up: {len(topics)} topics -> {output} (flushed every "
                               f"{self.get_parameter('flush_period_s').value} s)")

    @guarded
    def _on_message(self, topic: str, type_name: str, data: bytes) -> None:
        if len(data) > bounds.MESSAGE_BYTES_MAX:
            self.rejections["too_large"] += 1
            self.get_logger().warning(
                f"not recording a {len(data)}-byte message on {topic} (> "
                f"{bounds.MESSAGE_BYTES_MAX} bytes)", throttle_duration_sec=1.0)
            return
        self.writer.write_serialized(topic, type_name, data, self.get_clock().now().nanoseconds)

    @guarded
    def _on_flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()
        self.get_logger().info(f"recorder wrote {self.writer.count} messages to "
                               f"{self.writer.path}")


def main(args=None) -> None:
    run_node(RecorderNode, args)


if __name__ == "__main__":
    main()
