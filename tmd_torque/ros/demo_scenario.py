"""demo_scenario: a short scripted grasp-and-lift against the running node suite.

What it does (no simulator yet; the MuJoCo sim bridge replaces the scripted parts):
1. publishes the measured joint states of a fixed grasp configuration at 100 Hz (the hand),
2. starts the gravity-estimate ramp (``impedance_setpoint/start_ramp``); the torque_predictor
   turns each estimate into torques (its configured predictor) and impedance_setpoint turns those
   into position set-points (Eq. 8),
3. stands in for the arm and the object: the arm lifts with the estimate as its lifting force, and
   the object (true weight ``--weight-n``) rises at 5 cm/s once the lifting force exceeds its
   weight; that height is published on ``lift_pose`` so the node detects the lift from motion.
It checks every set-point against Eq. (8), computed here independently from the torques seen on
the ``torques`` topic, and prints a JSON summary. Exit status 0 if the lift was detected, every
set-point matched Eq. (8) and no torque implied by a set-point exceeded the limits.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from tmd_torque.control.impedance import DEFAULT_K_P_NM_PER_RAD
from tmd_torque.hand import description as hand
from tmd_torque.ros import conversions as conv
from tmd_torque.ros.impedance_node import COMMANDS_QOS
from tmd_torque_msgs.msg import GravityRamp, JointTorques

LIFT_SPEED_M_S = 0.05


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="demo_scenario", description=__doc__.splitlines()[0])
    parser.add_argument("--weight-n", type=float, default=4.0, help="true object weight (N)")
    parser.add_argument("--timeout-s", type=float, default=30.0)
    args = parser.parse_args(argv)

    names = list(hand.ACTUATED_JOINT_NAMES)
    q_grasp = 0.5 * (hand.Q_MIN_RAD + hand.Q_MAX_RAD) * 0.6  # a half-closed hand
    rclpy.init()
    node = rclpy.create_node("tmd_demo_scenario")
    js_pub = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
    pose_pub = node.create_publisher(PoseStamped, "lift_pose", qos_profile_sensor_data)
    state = {"ramp": None, "z": 0.0, "commands": [], "sent": [], "t_last": None}

    def on_ramp(msg: GravityRamp) -> None:
        state["ramp"] = msg

    def on_cmd(msg: Float64MultiArray) -> None:
        state["commands"].append(np.asarray(msg.data))

    def on_torques(msg: JointTorques) -> None:
        state["sent"].append(conv.joint_torques_array(msg, names))
        state["predictor"] = msg.predictor

    node.create_subscription(GravityRamp, "gravity_ramp", on_ramp, COMMANDS_QOS)
    node.create_subscription(Float64MultiArray, "hand_position_controller/commands", on_cmd,
                             COMMANDS_QOS)
    node.create_subscription(JointTorques, "torques", on_torques, COMMANDS_QOS)
    start = node.create_client(Trigger, "impedance_setpoint/start_ramp")
    reset = node.create_client(Trigger, "impedance_setpoint/reset_ramp")

    def publish_joint_state() -> None:
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = names
        msg.position = q_grasp.tolist()
        js_pub.publish(msg)

    def step_world() -> None:
        now = time.monotonic()
        dt = 0.0 if state["t_last"] is None else now - state["t_last"]
        state["t_last"] = now
        ramp = state["ramp"]
        if ramp is not None and ramp.state in (GravityRamp.STATE_RAMPING, GravityRamp.STATE_LIFTED):
            if ramp.f_g_estimate_n > args.weight_n:  # the arm's lifting force exceeds the weight
                state["z"] += LIFT_SPEED_M_S * dt
        pose = PoseStamped()
        pose.header.stamp = node.get_clock().now().to_msg()
        pose.pose.position.z = state["z"]
        pose.pose.orientation.w = 1.0
        pose_pub.publish(pose)

    node.create_timer(0.01, publish_joint_state)
    node.create_timer(0.02, step_world)
    result = {"ok": False}
    try:
        for client in (reset, start):
            if not client.wait_for_service(timeout_sec=10.0):
                raise RuntimeError(f"service {client.srv_name} not available")
        for _ in range(20):  # let joint states flow before the ramp starts
            rclpy.spin_once(node, timeout_sec=0.01)
        for client in (reset, start):
            future = client.call_async(Trigger.Request())
            rclpy.spin_until_future_complete(node, future, timeout_sec=5.0)
            if future.result() is None or not future.result().success:
                raise RuntimeError(f"{client.srv_name} failed: {future.result()}")
        deadline = time.monotonic() + args.timeout_s
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.01)
            ramp = state["ramp"]
            if ramp is not None and ramp.state in (GravityRamp.STATE_LIFTED,
                                                   GravityRamp.STATE_SATURATED):
                break
        for _ in range(20):
            rclpy.spin_once(node, timeout_sec=0.01)
        ramp = state["ramp"]
        cmds = np.array(state["commands"]) if state["commands"] else np.zeros((0, len(names)))
        # Independent check of Eq. (8): every command is q_grasp + tau / k_p for one of the torque
        # vectors the predictor published, and within the limits.
        implied_tau = (cmds - q_grasp) * DEFAULT_K_P_NM_PER_RAD
        sent = np.array(state["sent"]) if state["sent"] else np.zeros((0, len(names)))
        matches = all(np.min(np.max(np.abs(sent - t), axis=1)) < 1e-9 for t in implied_tau) \
            if len(sent) else False
        within = bool(np.all(implied_tau <= hand.TAU_MAX_NM + 1e-9)
                      and np.all(implied_tau >= hand.TAU_MIN_NM - 1e-9))
        lifted = ramp is not None and ramp.state == GravityRamp.STATE_LIFTED
        result = {
            "ok": bool(lifted and matches and within and len(cmds) > 0),
            "lifted": lifted,
            "ramp_state": int(ramp.state) if ramp else None,
            "ramp_reason": ramp.reason if ramp else None,
            "f_g_estimate_n": round(ramp.f_g_estimate_n, 3) if ramp else None,
            "true_weight_n": args.weight_n,
            "predictor": state.get("predictor"),
            "torque_messages": int(len(sent)),
            "setpoints_received": int(len(cmds)),
            "setpoints_match_eq8": bool(matches),
            "torques_within_limits": within,
            "max_abs_tau_nm": round(float(np.max(np.abs(implied_tau))), 4) if len(cmds) else None,
        }
    except RuntimeError as err:
        result = {"ok": False, "error": str(err)}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result, indent=2), flush=True)
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
