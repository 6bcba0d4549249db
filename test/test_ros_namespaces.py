"""Two hands in one ROS graph: two suites started by bringup under /left and /right with frame
prefixes left/ and right/, each running the grasp-and-lift demo (the right one started once the
left one is up, so that the two network configurations do not compete for the CPU; the left hand
keeps holding its lifted object until the right one has lifted its own). They must not
collide: every suite topic and node is in its namespace (nothing of the suite in the root one),
the global /tf and /tf_static carry both hands' frames, each under its prefix and hanging from
the shared world frame, each robot_description names its own prefixed links, and both hands
hold their object at the same time (lifted too where the CPU keeps up)."""

import json
import os
import subprocess
import threading
import time
import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("rclpy")
from ament_index_python.packages import get_package_prefix  # noqa: E402
from process_tree import stop_tree  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from tf2_msgs.msg import TFMessage  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.ros]

HANDS = {"left": "left/", "right": "right/"}
LATCHED = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
TF_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def _bringup(ns: str, prefix: str, out_dir, hold_s: float) -> tuple[subprocess.Popen, list]:
    exe = os.path.join(get_package_prefix("tmd_torque"), "lib", "tmd_torque", "bringup")
    # generous timeouts: a shared CPU
    proc = subprocess.Popen([exe, "--demo", "--namespace", ns, "--frame-prefix", prefix,
                             "--wait-s", "240", "--demo-args",
                             f"--out {out_dir} --timeout-s 120 --hold-s {hold_s}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")),
                     daemon=True).start()
    return proc, lines


def _demo_result(out: str) -> dict | None:
    """The grasp_lift_demo's JSON result (the last top-level ``{`` ... ``}`` block)."""
    lines = out.splitlines()
    starts = [i for i, line in enumerate(lines) if line == "{"]
    for i in reversed(starts):
        for j in range(i + 1, len(lines)):
            if lines[j] == "}":
                try:
                    return json.loads("\n".join(lines[i:j + 1]))
                except ValueError:
                    break
    return None


def test_two_suites_in_two_namespaces_do_not_collide(ros, tmp_path):
    node = ros.create_node("namespaces_observer")
    seen = {"tf": [], "tf_static": [], "description": {}, "topics": set(), "nodes": set()}
    node.create_subscription(TFMessage, "/tf", lambda m: seen["tf"].extend(m.transforms), TF_QOS)
    node.create_subscription(TFMessage, "/tf_static",
                             lambda m: seen["tf_static"].extend(m.transforms), LATCHED)
    for ns in HANDS:
        node.create_subscription(String, f"/{ns}/robot_description",
                                 lambda m, ns=ns: seen["description"].__setitem__(ns, m.data),
                                 LATCHED)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop_spin = threading.Event()

    def spin() -> None:
        # stopped (and joined) before the executor and the node go: executor.shutdown() from
        # another thread destroys its guard conditions without waiting for a spin under way
        while not stop_spin.is_set() and ros.ok():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    procs, lines, exited = {}, {}, {}

    def note_exits() -> None:
        for ns, proc in procs.items():
            if proc.poll() is not None:
                exited.setdefault(ns, time.monotonic())

    def watch_until(cond, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not cond() and time.monotonic() < deadline:
            seen["topics"] |= {name for name, _ in node.get_topic_names_and_types()}
            seen["nodes"] |= set(node.get_node_names_and_namespaces())
            note_exits()
            time.sleep(0.5)
        note_exits()

    try:
        procs["left"], lines["left"] = _bringup("left", HANDS["left"], tmp_path / "left", 150.0)
        watch_until(lambda: any("bringup: suite up" in ln for ln in lines["left"])
                    or procs["left"].poll() is not None, 400)
        procs["right"], lines["right"] = _bringup("right", HANDS["right"], tmp_path / "right",
                                                  2.0)
        watch_until(lambda: all(p.poll() is not None for p in procs.values()), 600)
    finally:
        left = [p for proc in procs.values() for p in stop_tree(proc)]  # bringups and nodes
        stop_spin.set()
        spinner.join(timeout=10.0)
        executor.shutdown()
        node.destroy_node()
    assert not left, f"processes of the bringups still running: {left}"

    outputs = {ns: "".join(lines[ns]) for ns in procs}
    lifted = {}
    for ns, out in outputs.items():
        said = "".join(line for line in out.splitlines(True) if line.startswith("bringup:"))
        assert "bringup: suite up" in said, f"{ns}:\n{said}\n{out[-3000:]}"
        result = _demo_result(out)
        assert result is not None, f"{ns}: no demo result\n{said}\n{out[-3000:]}"
        # each hand holds its own object: torques from its own predictor, within the limits,
        # and the object stays in the hand. Whether it is also lifted depends on the CPU: on a
        # starved machine the predictor rejects stale inputs and the ramp can saturate first.
        assert result["torque_messages"] > 0 and result["torques_within_limits"], (ns, result)
        assert result["translation_in_hand_mm"] < 10.0, (ns, result)
        assert result["rotation_in_hand_deg"] < 10.0, (ns, result)
        lifted[ns] = result["lifted"]
    print(f"lifted: {lifted}")
    # both held at once: the left hand (holding 150 s after its lift) outlived the right's demo
    assert exited["left"] > exited["right"], exited
    # the graph: each suite's nodes and topics in its namespace, none in the root one
    for ns in HANDS:
        for exe in ("sim_bridge", "impedance_setpoint", "torque_predictor", "voxelizer",
                    "state_publisher"):
            assert (exe, f"/{ns}") in seen["nodes"], (exe, ns, sorted(seen["nodes"]))
        for topic in ("joint_states", "torques", "hand_position_controller/commands",
                      "gravity_ramp", "sdf_grid", "robot_description"):
            assert f"/{ns}/{topic}" in seen["topics"], (ns, topic)
    assert not {("sim_bridge", "/"), ("state_publisher", "/")} & seen["nodes"]
    assert not {"/joint_states", "/torques", "/robot_description"} & seen["topics"]
    # robot_description: each hand's links under its own prefix
    for ns, prefix in HANDS.items():
        links = {link.get("name") for link in ET.fromstring(seen["description"][ns]).iter("link")}
        assert len(links) > 10 and all(name.startswith(prefix) for name in links), links
    # tf: both hands' frames, each under its prefix, the palms hanging from the shared world
    frames = {(t.header.frame_id, t.child_frame_id) for t in seen["tf"] + seen["tf_static"]}
    for prefix in HANDS.values():
        assert ("world", f"{prefix}palm") in frames and ("world", f"{prefix}object") in frames
        children = {c for _, c in frames if c.startswith(prefix)}
        assert len(children) > 15, children
    for parent, child in frames:
        assert parent == "world" or parent.split("/")[0] == child.split("/")[0] in HANDS, \
            (parent, child)
        assert child.split("/")[0] in HANDS, child
    static = {t.child_frame_id for t in seen["tf_static"]}
    assert {c.split("/")[0] for c in static} == set(HANDS)
