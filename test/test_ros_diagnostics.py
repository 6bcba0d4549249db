"""Status dicts <-> diagnostic_msgs/DiagnosticStatus (tmd_torque.ros.diagnostics) with hand-built
messages, and sim_bridge's level rule (tmd_torque.ros.sim_bridge_node.status_level)."""

import copy
import json
import math

import numpy as np
import pytest

pytest.importorskip("diagnostic_msgs.msg")
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.qos import ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from tmd_torque.ros import diagnostics as diag  # noqa: E402
from tmd_torque.ros.sim_bridge_node import (  # noqa: E402
    HOLD_NEW_SCENARIO,
    HOLD_NO_SETPOINT_YET,
    STATUS_TYPES,
    status_level,
)


def _status(**changes) -> dict:
    """A sim_bridge status as the node builds it (keys and order of STATUS_TYPES)."""
    status = {
        "epoch": "12345678.3",  # an all-digit boot id: must stay a string
        "loading": None,
        "mode": "commanded",
        "reason": "fresh set-points",
        "sim_clock_s": 12.346,
        "scenario_time_s": 0.1 + 0.2,  # a float str() must round-trip exactly
        "real_time_factor": 1.0,
        "rejections": {"command": 3, "command_clamped": 1},
        "overruns": 0,
        "lift_force_n": 4.2,
        "object_weight_n": 5.0 * 9.81,
        "lift_height_m": 0.0125,
        "table_removed": True,
        "scenario": {"object": "box:0.05,0.05,0.1", "mass_kg": 0.4,
                     "grasp_file": "<built-in box_pinch_grasp>", "grasp_index": 0, "seed": 7},
        "ramp_state": "RAMPING",
        "command_age_s": 0.012,
        "tick_latency": {"n": 40, "p50_ms": 0.5, "p99_ms": 1.25},
    }
    status.update(changes)
    return status


def _rule(content):
    return status_level(content)


def test_status_types_cover_the_status():
    assert list(_status()) == list(STATUS_TYPES)


def test_round_trip_with_types_is_exact():
    status = _status()
    msg = diag.status_to_diagnostic("sim_bridge: simulated hand", "tmd_hand", status, _rule)
    assert msg.name == "sim_bridge: simulated hand" and msg.hardware_id == "tmd_hand"
    # the key-values are what a person reads in rqt: str() scalars, JSON for nested values
    values = {kv.key: kv.value for kv in msg.values}
    assert [kv.key for kv in msg.values] == list(status)
    assert values["loading"] == "None" and values["table_removed"] == "True"
    assert values["overruns"] == "0" and values["sim_clock_s"] == "12.346"
    assert json.loads(values["rejections"]) == {"command": 3, "command_clamped": 1}
    # through the wire (CDR) and back to the same dict, types included
    wire = deserialize_message(serialize_message(msg), DiagnosticStatus)
    back = diag.diagnostic_to_dict(wire, STATUS_TYPES)
    assert back == status
    assert {k: type(v) for k, v in back.items()} == {k: type(v) for k, v in status.items()}


def test_optional_and_non_finite_values():
    status = _status(loading="ycb:006_mustard_bottle", lift_force_n=math.nan,
                     lift_height_m=-math.inf, table_removed=False)
    back = diag.diagnostic_to_dict(
        diag.status_to_diagnostic("n: w", "h", status, _rule), STATUS_TYPES)
    assert back["loading"] == "ycb:006_mustard_bottle" and back["table_removed"] is False
    assert math.isnan(back["lift_force_n"]) and back["lift_height_m"] == -math.inf


def test_numpy_values_encode_like_python_ones():
    content = {"f": np.float64(0.25), "b": np.bool_(True), "q": np.array([0.5, 1.0]),
               "nested": {"v": np.arange(2)}}
    msg = diag.status_to_diagnostic("n: w", "h", content, lambda c: (diag.OK, ""))
    assert diag.diagnostic_to_dict(msg, {"f": float, "b": bool, "q": list, "nested": dict}) == {
        "f": 0.25, "b": True, "q": [0.5, 1.0], "nested": {"v": [0, 1]}}


def test_guessing_without_types():
    """Without the field types the values are guessed: right for these, except that the epoch
    (text) comes back as a number: why a reader gives the types."""
    back = diag.diagnostic_to_dict(diag.status_to_diagnostic("n: w", "h", _status(), _rule))
    assert back["rejections"] == {"command": 3, "command_clamped": 1}
    assert back["loading"] is None and back["table_removed"] is True
    assert back["overruns"] == 0 and isinstance(back["overruns"], int)
    assert back["sim_clock_s"] == 12.346 and back["mode"] == "commanded"
    assert back["epoch"] == 12345678.3  # misread
    assert diag.decode_value("no set-point for 0.201 s") == "no set-point for 0.201 s"
    assert diag.decode_value("[not json") == "[not json"


def test_typed_decoding_rejects_a_wrong_type():
    with pytest.raises(ValueError):
        diag.decode_value("3.5", int)
    with pytest.raises(ValueError):
        diag.decode_value("yes", bool)
    with pytest.raises(ValueError):
        diag.decode_value("[1, 2]", dict)
    with pytest.raises(ValueError):
        diag.decode_value("None", int)  # None only where the type allows it
    assert diag.decode_value("None", str | None) is None


def test_bad_content_and_bad_rules_raise():
    with pytest.raises(ValueError):
        diag.status_to_diagnostic("n: w", "h", {1: "x"}, lambda c: (diag.OK, ""))
    with pytest.raises(ValueError):
        diag.status_to_diagnostic("n: w", "h", {}, lambda c: (b"\x07", ""))


def test_array_stamp_and_lookup():
    a = diag.status_to_diagnostic("a: x", "h", {}, lambda c: (diag.OK, ""))
    b = diag.status_to_diagnostic("b: y", "h", {}, lambda c: (diag.WARN, "w"))
    stamp = diag.diagnostic_array([], None).header.stamp
    stamp.sec, stamp.nanosec = 3, 5
    arr = diag.diagnostic_array([a, b], stamp)
    assert arr.header.stamp.sec == 3 and arr.header.stamp.nanosec == 5
    assert diag.find_status(arr, "b: y") is b and diag.find_status(arr, "c: z") is None
    assert diag.level_name(arr.status[1].level) == "WARN"
    assert diag.DIAGNOSTICS_TOPIC == "/diagnostics"
    assert diag.DIAGNOSTICS_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert diag.DIAGNOSTICS_QOS.depth == 1
    assert diag.OK < diag.WARN < diag.ERROR  # max() of levels is the worst


# -- sim_bridge's level rule --------------------------------------------------------------------
def test_level_ok_when_commanded_or_in_the_expected_holds():
    previous = _status()
    assert status_level(_status(), previous) == (diag.OK, "commanded: fresh set-points")
    for reason in (HOLD_NO_SETPOINT_YET, HOLD_NEW_SCENARIO):
        level, message = status_level(_status(mode="hold", reason=reason), previous)
        assert level == diag.OK and message == f"hold: {reason}"
    level, message = status_level(_status(loading="ycb:x"), previous)
    assert level == diag.OK and message.endswith("; loading ycb:x")


def test_level_warn_on_a_hold_after_a_fault():
    reason = "no set-point for 0.204 s > 0.2 s"
    level, message = status_level(_status(mode="hold", reason=reason, lift_force_n=0.0),
                                  _status())
    assert level == diag.WARN and message == f"hold: {reason}"


def test_level_ok_on_the_idle_hold():
    """No set-points while the gravity ramp is IDLE and no lifting force: the normal state
    between episodes, OK; with a lifting force on it is still an ERROR, and without any
    gravity_ramp (none) a hold after commands stays a fault."""
    reason = "no set-point for 0.204 s > 0.2 s"
    level, message = status_level(_status(mode="hold", reason=reason, lift_force_n=0.0,
                                          ramp_state="IDLE", command_age_s=None), _status())
    assert level == diag.OK and message == f"hold: {reason} (idle: no gravity ramp running)"
    assert status_level(_status(mode="hold", reason=reason, lift_force_n=0.0,
                                ramp_state="none"), _status())[0] == diag.WARN
    assert status_level(_status(mode="hold", reason=reason, lift_force_n=3.0,
                                ramp_state="IDLE"), _status())[0] == diag.ERROR


def test_level_error_on_a_hold_after_a_fault_while_lifting():
    level, message = status_level(
        _status(mode="hold", reason="no set-point for 0.2 s > 0.2 s", lift_force_n=4.2),
        _status())
    assert level == diag.ERROR and "lifting force 4.2 N on an uncommanded hand" in message


def test_level_warn_while_rejections_or_overruns_grow():
    previous = _status()
    grown = copy.deepcopy(previous)
    grown["rejections"]["command"] += 2
    grown["rejections"]["gravity_ramp"] = 1
    level, message = status_level(grown, previous)
    assert level == diag.WARN
    assert "rejected since the last report: command +2, gravity_ramp +1" in message
    # the next report without new rejections is OK again; the counts stay in the values
    assert status_level(copy.deepcopy(grown), grown)[0] == diag.OK
    # the first report compares with zero counts
    assert status_level(_status())[0] == diag.WARN
    assert status_level(_status(rejections={}))[0] == diag.OK
    level, message = status_level(_status(overruns=2), previous)
    assert level == diag.WARN and "2 sim time backlog(s) dropped" in message


def test_level_error_on_a_non_finite_state():
    level, message = status_level(_status(lift_height_m=math.nan), _status())
    assert level == diag.ERROR and "non-finite lift_height_m" in message


def test_the_published_status_carries_the_rule():
    """status_to_diagnostic with the node's rule: level and message from it, values the same."""
    status = _status(mode="hold", reason="no set-point for 0.3 s > 0.2 s", lift_force_n=0.0)
    msg = diag.status_to_diagnostic("sim_bridge: simulated hand", "tmd_hand", status,
                                    lambda c: status_level(c, _status()))
    assert msg.level == DiagnosticStatus.WARN
    assert msg.message == "hold: no set-point for 0.3 s > 0.2 s"
    assert KeyValue(key="mode", value="hold") in msg.values


# -- the status every node publishes (diagnostics.NodeDiagnostics) ------------------------------
def test_latency_window_percentiles_against_numpy():
    w = diag.LatencyWindow(maxlen=100)
    assert w.summary() == {"n": 0, "p50_ms": None, "p99_ms": None}
    values = [0.001 * (i % 17) + 0.0005 for i in range(150)]
    for v in values:
        w.add(v)
    kept = np.array(values[-100:])
    s = w.summary()
    assert s["n"] == 150
    assert s["p50_ms"] == pytest.approx(np.median(kept) * 1e3, abs=1e-4)
    assert s["p99_ms"] == pytest.approx(np.percentile(kept, 99) * 1e3, abs=1e-4)


def test_node_level_ok_idle_warn_on_new_rejections_and_problems():
    assert diag.node_level({"state": "inactive"}) == (diag.OK, "inactive")
    assert diag.node_level({"state": "a", "rejections": {}})[0] == diag.OK
    now = {"state": "active", "rejections": {"torques": 3, "joint_state": 1}}
    level, message = diag.node_level(now, {"rejections": {"torques": 1, "joint_state": 1}})
    assert level == diag.WARN and message == "active; rejected since the last report: torques +2"
    assert diag.node_level(now, now)[0] == diag.OK
    level, message = diag.node_level({"state": "s"}, None, [(diag.ERROR, "broken")])
    assert (level, message) == (diag.ERROR, "s; broken")
    assert diag.age_s(10.5, 10.25) == 0.25 and diag.age_s(1.0, None) is None
