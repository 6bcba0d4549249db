"""A rogue process for the pinning tests: publishes plausible messages on one topic over DDS.

    python rogue_publisher.py joint_states RATE_HZ DURATION_S [VALUE] [options]
        sensor_msgs/JointState, the 12 actuated joints all at VALUE (default 0.0) rad, stamped
        now, best effort (as a sensor driver publishes)
    python rogue_publisher.py hand_epoch RATE_HZ DURATION_S [EPOCH] [options]
        tmd_torque_msgs/HandEpoch with EPOCH (default rogue.0), latched

    --wait-for NODE   (repeatable) before publishing, wait until a subscription of NODE on the
                      topic is in the graph and every subscription the graph lists is matched
                      (at most --wait-s); without it, until every subscription listed so far is
                      matched (at most 10 s)
    --until-stdin-closes
                      publish until standard input reaches its end (the test closes it once it
                      has seen what it waits for), DURATION_S at most

Prints ``rogue up`` once its publisher is matched (naming any --wait-for node still missing
then) and ``rogue sent N`` at the end; exits 0. SIGINT and SIGTERM stop it the same clean way
(its node destroyed, so its endpoints leave the graph at once instead of after the DDS lease).
"""

import argparse
import sys
import threading
import time

import rclpy
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState

from tmd_torque.hand import description as hand
from tmd_torque.ros.node_main import RCLError
from tmd_torque.ros.qos import LATCHED
from tmd_torque_msgs.msg import HandEpoch


def _parse(argv):
    p = argparse.ArgumentParser(prog="rogue_publisher")
    p.add_argument("topic", choices=("joint_states", "hand_epoch"))
    p.add_argument("rate_hz", type=float)
    p.add_argument("duration_s", type=float)
    p.add_argument("value", nargs="?", default=None)
    p.add_argument("--wait-for", action="append", default=[])
    p.add_argument("--wait-s", type=float, default=30.0)
    p.add_argument("--until-stdin-closes", action="store_true")
    return p.parse_args(argv)


def _matched(node, pub, wait_for) -> tuple[bool, list[str]]:
    """(every wanted subscription is matched, the --wait-for nodes not in the graph yet)."""
    infos = node.get_subscriptions_info_by_topic(pub.topic_name)
    missing = [n for n in wait_for if n not in {i.node_name for i in infos}]
    return not missing and pub.get_subscription_count() >= max(1, len(infos)), missing


def main(argv=None) -> int:
    args = _parse(sys.argv[1:] if argv is None else argv)
    stop = threading.Event()
    if args.until_stdin_closes:
        def watch_stdin():
            for _ in sys.stdin:
                pass
            stop.set()
        threading.Thread(target=watch_stdin, daemon=True).start()
    rclpy.init()
    node = rclpy.create_node("rogue_publisher")
    n = 0
    try:
        if args.topic == "joint_states":
            pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)

            def make():
                msg = JointState()
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.name = list(hand.ACTUATED_JOINT_NAMES)
                msg.position = [float(args.value or 0.0)] * len(msg.name)
                return msg
        else:
            pub = node.create_publisher(HandEpoch, "hand_epoch", LATCHED)

            def make():
                msg = HandEpoch()
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.epoch = args.value or "rogue.0"
                return msg
        # Publish only once the subscriptions are matched: on a busy machine discovery can take
        # longer than the rogue's whole run otherwise, and a node that never matched it could
        # not have reacted to it.
        deadline = time.monotonic() + (args.wait_s if args.wait_for else 10.0)
        missing = list(args.wait_for)
        while time.monotonic() < deadline and rclpy.ok() and not stop.is_set():
            rclpy.spin_once(node, timeout_sec=0.05)
            ready, missing = _matched(node, pub, args.wait_for)
            if ready:
                break
        print(f"rogue up ({pub.get_subscription_count()} subscriptions matched"
              + (f"; not in the graph: {', '.join(missing)}" if missing else "") + ")",
              flush=True)
        t_end = time.monotonic() + args.duration_s
        while time.monotonic() < t_end and rclpy.ok() and not stop.is_set():
            pub.publish(make())
            n += 1
            stop.wait(1.0 / args.rate_hz)
    except KeyboardInterrupt:
        pass  # SIGINT: the same clean stop as the end of the run
    except RuntimeError:
        # SIGTERM (rclpy's handler shuts the context down) landing in a publish: the clean
        # stop once the context is down (node_main.run_node's rule); else a real error
        if rclpy.ok():
            raise
    finally:
        print(f"rogue sent {n}", flush=True)
        node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:  # the signal's shutdown came between try_shutdown's check and call
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
