"""A rogue process for the pinning tests: publishes plausible messages on one topic over DDS.

    python rogue_publisher.py joint_states RATE_HZ DURATION_S [VALUE]
        sensor_msgs/JointState, the 12 actuated joints all at VALUE (default 0.0) rad, stamped
        now, best effort (as a sensor driver publishes)
    python rogue_publisher.py hand_epoch RATE_HZ DURATION_S [EPOCH]
        tmd_torque_msgs/HandEpoch with EPOCH (default rogue.0), latched

Prints ``rogue up`` once its publisher is matched by the graph's subscriptions (at most 10 s)
and ``rogue sent N`` at the end; exits 0.
"""

import sys
import time

import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from tmd_torque.hand import description as hand
from tmd_torque.ros.qos import LATCHED
from tmd_torque_msgs.msg import HandEpoch


def main() -> int:
    topic, rate_hz, duration_s = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    arg = sys.argv[4] if len(sys.argv) > 4 else None
    rclpy.init()
    node = rclpy.create_node("rogue_publisher")
    if topic == "joint_states":
        pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)

        def make():
            msg = JointState()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.name = list(hand.ACTUATED_JOINT_NAMES)
            msg.position = [float(arg or 0.0)] * len(msg.name)
            return msg
    elif topic == "hand_epoch":
        pub = node.create_publisher(HandEpoch, "hand_epoch", LATCHED)

        def make():
            msg = HandEpoch()
            msg.header.stamp = node.get_clock().now().to_msg()
            msg.epoch = arg or "rogue.0"
            return msg
    else:
        raise SystemExit(f"unknown topic {topic!r}")
    # Publish only once every subscription of the graph is matched (at most 10 s): on a busy
    # machine discovery can take longer than the rogue's whole run otherwise, and a node that
    # never matched it could not have reacted to it.
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        known = len(node.get_subscriptions_info_by_topic(pub.topic_name))
        if pub.get_subscription_count() >= max(1, known):
            break
    print(f"rogue up ({pub.get_subscription_count()} subscriptions matched)", flush=True)
    n, t_end = 0, time.monotonic() + duration_s
    while time.monotonic() < t_end:
        pub.publish(make())
        n += 1
        time.sleep(1.0 / rate_hz)
    print(f"rogue sent {n}", flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
