"""An invalid transition on the raw ``change_state`` service (activate while active, an unknown
id or label) answers success=false and the node lives on (rclpy#1209 worked around in
tmd_torque.ros.lifecycle): the installed impedance_setpoint as its own process, and in-process
(where the RCLError would leave the executor's spin)."""

import time

import pytest

pytest.importorskip("rclpy")
import rclpy  # noqa: E402
from lifecycle_msgs.msg import Transition  # noqa: E402
from lifecycle_msgs.srv import ChangeState, GetState  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from suite_helpers import SuiteProcesses  # noqa: E402

from tmd_torque.ros.impedance_node import ImpedanceSetpointNode  # noqa: E402
from tmd_torque.ros.lifecycle import LifecycleClient  # noqa: E402

INVALID = {"activate while active": Transition(id=Transition.TRANSITION_ACTIVATE),
           "configure while active": Transition(id=Transition.TRANSITION_CONFIGURE),
           "unknown id 77": Transition(id=77),
           "unknown label": Transition(label="no_such_transition")}


def _call(node, executor, srv_type, name, request, timeout_s=30.0):
    client = node.create_client(srv_type, name)
    try:
        assert client.wait_for_service(timeout_sec=timeout_s), name
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        assert future.done(), f"{name} did not answer"
        return future.result()
    finally:
        node.destroy_client(client)


def test_invalid_transitions_in_process_answer_false_and_the_node_serves_on(ros):
    node = ImpedanceSetpointNode()
    tester = ros.create_node("lifecycle_invalid_tester")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(tester)
    try:
        for what, transition in INVALID.items():
            res = _call(tester, executor, ChangeState, "/impedance_setpoint/change_state",
                        ChangeState.Request(transition=transition))
            assert res.success is False, what
        assert node.invalid_transitions == len(INVALID)
        assert node.lifecycle_state == "active"
        res = _call(tester, executor, ChangeState, "/impedance_setpoint/change_state",
                    ChangeState.Request(transition=Transition(label="deactivate")))
        assert res.success and node.lifecycle_state == "inactive"
    finally:
        executor.shutdown()
        node.destroy_node()
        tester.destroy_node()


@pytest.mark.slow
def test_invalid_transitions_over_dds_leave_the_node_process_alive():
    rclpy.init()
    procs = SuiteProcesses(nodes=(("impedance_setpoint", "impedance_setpoint.yaml"),))
    node = rclpy.create_node("lifecycle_invalid_client")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        # the node up and active (idempotent: asked again until it answers)
        lc = LifecycleClient(node, lambda future, timeout_s: executor.spin_until_future_complete(
            future, timeout_sec=timeout_s))
        assert lc.get_state("impedance_setpoint", 60.0) == "active", procs.tail()
        for what, transition in INVALID.items():
            res = _call(node, executor, ChangeState, "/impedance_setpoint/change_state",
                        ChangeState.Request(transition=transition))
            assert res.success is False, what
            assert procs.alive("impedance_setpoint"), f"died on {what}:\n{procs.tail()}"
        time.sleep(0.3)
        assert procs.alive("impedance_setpoint"), procs.tail()
        state = _call(node, executor, GetState, "/impedance_setpoint/get_state",
                      GetState.Request())
        assert state.current_state.label == "active"
        assert "refused" in "".join(procs.output["impedance_setpoint"])
    finally:
        executor.shutdown()
        node.destroy_node()
        procs.stop()
        rclpy.try_shutdown()
