"""A rogue process for the pinning tests: publishes plausible messages on one topic over DDS.

    python rogue_publisher.py joint_states RATE_HZ DURATION_S [VALUE]
        sensor_msgs/JointState, the 12 actuated joints all at VALUE (default 0.0) rad, stamped
        now, best effort (as a sensor driver publishes)
    python rogue_publisher.py hand_epoch RATE_HZ DURATION_S [EPOCH]
        tmd_torque_msgs/HandEpoch with EPOCH (default rogue.0), latched

Prints ``rogue up`` once its publisher exists and ``rogue sent N`` at the end; exits 0.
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
    print("rogue up", flush=True)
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
