"""sim_bridge over real DDS against physically absurd input (issue 12): huge set-points never
reach MuJoCo, load_scenario bounds (mass, size, mesh faces, nested grasp files), loading off the
simulation loop, the hand's epoch, handlers that fail."""

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("rclpy")
import trimesh  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_ros_sim_bridge import GRASPS_BOX, Harness  # noqa: E402

from tmd_torque import bounds  # noqa: E402
from tmd_torque.ros.qos import LATCHED  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, HandEpoch  # noqa: E402
from tmd_torque_msgs.srv import LoadScenario  # noqa: E402


@pytest.fixture
def harness(ros):
    h = Harness(ros)
    yield h
    h.close()


def _epochs(harness):
    """The hand_epoch messages the tester received (subscribed at the first call; latched)."""
    if not hasattr(harness, "epochs"):
        harness.epochs = []
        harness.tester.create_subscription(HandEpoch, "hand_epoch",
                                           lambda m: harness.epochs.append(m.epoch), LATCHED)
    return harness.epochs


@pytest.mark.parametrize("q_bad", [1e11, -1e11, 100.0])
def test_huge_setpoint_never_reaches_mujoco(harness, q_bad):
    b = harness.node.bridge
    before = b.q_setpoint_rad
    q = b.q_hold_rad.copy()
    q[5] = q_bad
    harness.command(q)
    assert harness.node.rejections["command"] == 1
    np.testing.assert_array_equal(b.q_setpoint_rad, before)
    harness.spin_for(0.2)
    assert np.all(np.abs(b.data.ctrl) < 10.0)
    assert b.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number == 0
    assert harness.spin_until(lambda: harness.status
                              and harness.status[-1]["rejections"].get("command") == 1)


def test_absurd_lifting_force_is_rejected(harness):
    msg = GravityRamp(state=GravityRamp.STATE_RAMPING, f_g_estimate_n=1e9)
    msg.header.stamp = harness.tester.get_clock().now().to_msg()
    harness.ramp_pub.publish(msg)
    assert harness.spin_until(lambda: harness.node.rejections["gravity_ramp"] == 1)
    assert harness.node.bridge.lift_force_n == 0.0


def _nested_grasp_file(tmp_path, depth=50_000):
    doc = json.loads(GRASPS_BOX.read_text())
    doc["grasps"][0]["meta"] = {"x": "@@"}
    path = tmp_path / "nested.json"
    path.write_text(json.dumps(doc).replace('"@@"', "[" * depth + "]" * depth))
    return path


def test_load_scenario_rejects_what_is_out_of_bounds(harness, tmp_path):
    big_mesh = tmp_path / "sphere327k.stl"
    trimesh.creation.icosphere(subdivisions=7, radius=0.04).export(big_mesh)  # 327 680 faces
    node = harness.node
    scenario, bridge, epoch = node.scenario, node.bridge, node.epoch
    requests = {
        "mass 1e300": LoadScenario.Request(grasp_file=str(GRASPS_BOX), object_mass_kg=1e300),
        "mass 25 kg": LoadScenario.Request(grasp_file=str(GRASPS_BOX), object_mass_kg=25.0),
        "327k faces": LoadScenario.Request(object_spec=str(big_mesh)),
        "nested meta": LoadScenario.Request(grasp_file=str(_nested_grasp_file(tmp_path))),
        "a directory": LoadScenario.Request(grasp_file=str(tmp_path)),
    }
    for name, req in requests.items():
        res = harness.call(LoadScenario, "load_scenario", req)
        assert not res.success and "scenario not loaded" in res.message, (name, res.message)
        assert node.scenario is scenario and node.bridge is bridge and node.epoch == epoch
    assert "faces" in harness.call(LoadScenario, "load_scenario", requests["327k faces"]).message
    assert harness.call(Trigger, "remove_table", Trigger.Request()).success  # still serving


def test_loading_runs_off_the_simulation_loop(harness):
    """While a scenario loads (the protocol's approach and closing), joint states keep coming
    and sim time advances; on the loop, none would arrive until the answer."""
    client = harness.tester.create_client(LoadScenario, "sim_bridge/load_scenario")
    assert client.wait_for_service(timeout_sec=5.0)
    n_js, periods = len(harness.js), harness.node.n_periods
    future = client.call_async(LoadScenario.Request(grasp_file=str(GRASPS_BOX), grasp_index=1))
    assert harness.spin_until(lambda: harness.node._loading is not None, 5.0)
    during = []
    while not future.done():
        harness.executor.spin_once(timeout_sec=0.005)
        if harness.node._loading is not None:
            during.append(len(harness.js))
    assert future.result().success, future.result().message
    assert during and during[-1] - n_js >= 5, "no joint states while loading"
    assert harness.node.n_periods > periods


def test_a_load_requested_while_loading_answers_busy_at_once(harness):
    client = harness.tester.create_client(LoadScenario, "sim_bridge/load_scenario")
    assert client.wait_for_service(timeout_sec=5.0)
    epoch = harness.node.epoch
    first = client.call_async(LoadScenario.Request(grasp_file=str(GRASPS_BOX), seed=2))
    assert harness.spin_until(lambda: harness.node._loading is not None, 5.0)
    second = client.call_async(LoadScenario.Request(grasp_file=str(GRASPS_BOX), seed=3))
    assert harness.spin_until(second.done, 30.0)
    assert not second.result().success and "busy" in second.result().message
    assert harness.node._loading is not None or first.done()  # answered during the first
    assert harness.spin_until(first.done, 30.0) and first.result().success
    assert harness.node.scenario.seed == 2  # the busy one changed nothing
    assert harness.node.n_loads == int(epoch.split(".")[1]) + 1


def test_epoch_in_status_scenario_and_hand_epoch(harness):
    node = harness.node
    epoch0 = node.epoch
    assert harness.spin_until(lambda: _epochs(harness) and _epochs(harness)[-1] == epoch0)
    assert harness.latest_js().header.frame_id == ""  # joint states name no tf frame
    assert harness.spin_until(lambda: harness.status and harness.status[-1]["epoch"] == epoch0)
    assert harness.call(Trigger, "reset", Trigger.Request()).success
    epoch1 = node.epoch
    assert epoch1 != epoch0 and epoch1.split(".")[0] == epoch0.split(".")[0]
    assert harness.spin_until(lambda: _epochs(harness)[-1] == epoch1)
    assert harness.spin_until(lambda: harness.status[-1]["epoch"] == epoch1)
    res = harness.call(LoadScenario, "load_scenario",
                       LoadScenario.Request(grasp_file=str(GRASPS_BOX), object_mass_kg=1e300))
    assert not res.success and node.epoch == epoch1  # a failed load is no new epoch


def test_a_failing_service_handler_answers_and_the_node_keeps_serving(harness):
    bridge = harness.node.bridge

    def broken():
        raise RuntimeError("simulated fault")

    bridge.remove_table = broken
    res = harness.call(Trigger, "remove_table", Trigger.Request())
    assert not res.success and "RuntimeError: simulated fault" in res.message
    del bridge.remove_table
    assert harness.call(Trigger, "remove_table", Trigger.Request()).success
    assert harness.node.rejections["internal_error"] == 1


def test_bounds_of_the_built_in_scenario_hold():
    """The default scenario itself is within the table (what every start loads)."""
    from tmd_torque.ros.sim_bridge_node import make_scenario

    sc = make_scenario("", "", 0, 0.0, 0)
    bounds.check_object(sc.obj.mass_kg, sc.obj.extents_m, len(sc.obj.mesh.faces))
    assert Path(GRASPS_BOX).is_file()
