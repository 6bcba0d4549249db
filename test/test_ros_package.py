"""The installed package as `ros2 run` sees it: every console script is found through the ament
index (get_package_prefix + lib/tmd_torque/<exe>) and starts; config and launch files are in
share/tmd_torque; package.xml is what colcon/catkin_pkg accept."""

import configparser
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

ament = pytest.importorskip("ament_index_python.packages")

ROOT = Path(__file__).resolve().parents[1]


def _console_scripts():
    text = (ROOT / "setup.py").read_text()
    names = re.findall(r'^\s*"([\w-]+)": "tmd_torque\.[\w.]+:main",', text, flags=re.M)
    assert names, "no console scripts found in setup.py"
    return names


from tmd_torque.ros.suite import SHARED_CONFIG, SUITE  # noqa: E402

NODES = [exe for exe, _ in SUITE]


def _exe(name):
    return os.path.join(ament.get_package_prefix("tmd_torque"), "lib", "tmd_torque", name)


def test_every_console_script_is_where_ros2_run_looks():
    for name in _console_scripts():
        path = _exe(name)
        assert os.access(path, os.X_OK), f"{name} not executable at {path}"


def test_the_urdf_is_installed_where_ros_tools_look():
    """share/tmd_torque/urdf/tmd_hand.urdf is the generated URDF (urdf/ in the repository is
    ``tmd-torque hand export --format urdf -o urdf/tmd_hand.urdf``: regenerate it if this fails)."""
    from tmd_torque.hand.urdf import hand_urdf

    installed = Path(ament.get_package_share_directory("tmd_torque")) / "urdf" / "tmd_hand.urdf"
    assert installed.is_file()
    assert installed.read_text() == (ROOT / "urdf" / "tmd_hand.urdf").read_text() == hand_urdf()


@pytest.mark.parametrize("name", ["tmd-torque", "bringup", "grasp_lift_demo", "replay"])
def test_tools_start(name):
    out = subprocess.run([_exe(name), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "usage" in out.stdout.lower()


@pytest.mark.ros  # starts the node process (DDS)
@pytest.mark.parametrize("name", NODES)
def test_node_starts_with_its_config_and_stops_cleanly(name):
    config = os.path.join(ament.get_package_share_directory("tmd_torque"), "config",
                          f"{name}.yaml")
    assert os.path.isfile(config)
    shared = os.path.join(os.path.dirname(config), SHARED_CONFIG)
    proc = subprocess.Popen([_exe(name), "--ros-args", "--params-file", shared,
                             "--params-file", config],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 30.0
        lines = []
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            lines.append(line)
            if f"{name} up" in line:
                break
        assert any(f"{name} up" in line for line in lines), "".join(lines)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_setup_cfg_installs_scripts_into_lib_package():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    assert cfg["install"]["install_scripts"] == "$base/lib/tmd_torque"
    assert cfg["develop"]["script_dir"] == "$base/lib/tmd_torque"


def test_package_xml_is_valid_for_catkin_pkg():
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    for path in (ROOT / "package.xml", ROOT / "msg_defs" / "package.xml",
                 ROOT / "third_party" / "tf2_msgs" / "package.xml"):
        pkg = catkin_pkg.parse_package(str(path))
        pkg.validate()
    root = catkin_pkg.parse_package(str(ROOT / "package.xml"))
    assert root.get_build_type() == "ament_python"
    assert "tmd_torque_msgs" in {d.name for d in root.exec_depends}
    msgs = catkin_pkg.parse_package(str(ROOT / "msg_defs" / "package.xml"))
    assert msgs.get_build_type() == "ament_cmake"
    assert "rosidl_interface_packages" in {g.name for g in msgs.member_of_groups}


def test_launch_file_describes_the_suite():
    pytest.importorskip("launch_ros", reason="launch_ros is not on PyPI; checked on apt ROS only")
    import importlib.util

    share = ament.get_package_share_directory("tmd_torque")
    spec = importlib.util.spec_from_file_location(
        "launch_file", os.path.join(share, "launch", "tmd_torque.launch.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    from launch_ros.actions import Node

    entities = module.generate_launch_description().entities
    ours = [e for e in entities if isinstance(e, Node) and e.node_package == "tmd_torque"]
    assert sorted(e.node_executable for e in ours) == sorted(NODES)


@pytest.mark.ros
@pytest.mark.slow
def test_bringup_demo_lifts_the_object_through_the_suite(tmp_path):
    """The multi-process integration test: the whole suite over DDS (sim_bridge, the predictor
    with its config's default, the shipped network on the voxelizer's grid, impedance_setpoint
    with the gravity ramp) lifts a YCB object of
    unknown mass, with every torque within the limits, and records the episode."""
    bag_path = tmp_path / "episode"
    out = _run_tree([_exe("bringup"), "--demo", "--record", str(bag_path),
                     "--demo-args", f"--out {tmp_path}"], timeout_s=240)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert '"lifted": true' in out.stdout and '"torques_within_limits": true' in out.stdout
    assert (tmp_path / "grasp_lift.png").stat().st_size > 10_000
    from tmd_torque.ros import bag

    topics = {m.topic for m in bag.read_bag(bag_path)}
    assert {"/joint_states", "/torques", "/hand_position_controller/commands",
            "/gravity_ramp", "/object_pose", "/sim_bridge/scenario"} <= topics
    _check_bag_shows_the_hand_moving(bag_path)
    # replay the recorded episode against a fresh sim bridge: the same outcome
    out = _run_tree([_exe("replay"), str(bag_path), "--out", str(tmp_path / "r.json")],
                    timeout_s=180)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    import json

    result = json.loads((tmp_path / "r.json").read_text())
    assert result["recorded"]["lifted"] and result["replayed"]["lifted"]
    assert result["set_points"] > 50
    assert abs(result["difference"]["object_rise_mm"]) < 20.0


def _run_tree(cmd: list[str], timeout_s: float) -> subprocess.CompletedProcess:
    """``subprocess.run(cmd, capture_output=True, text=True)``, but on the timeout (or any
    error) the process *and every process below it* (bringup's nodes, replay's sim bridge) are
    stopped and waited for (``process_tree.stop_tree``), not only the top one killed."""
    from process_tree import stop_tree

    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout_s)
    finally:
        left = stop_tree(proc)
    assert not left, f"processes below {cmd[0]} still running: {left}"
    return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)


def _check_bag_shows_the_hand_moving(bag_path: Path) -> None:
    """What a viewer needs, read with an independent decoder (mcap + mcap_ros2, the schema text
    of the bag itself) and the URDF parsed with xml.etree: /tf, /tf_static and
    robot_description are in the bag and decode; over the run the fingers move in /tf, each
    revolute joint's child link turning by exactly the joint's change in /joint_states (the
    same stamps); the scenario metadata is filled and ros_distro is jazzy."""
    import math
    import xml.etree.ElementTree as ET

    import yaml
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (storage,) = bag_path.glob("*.mcap")
    msgs: dict[str, list] = {}
    with open(storage, "rb") as f:
        for _, channel, message, decoded in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/tf", "/tf_static", "/robot_description", "/joint_states"]):
            msgs.setdefault(channel.topic, []).append((message.log_time, decoded))
    assert {"/tf", "/tf_static", "/robot_description", "/joint_states"} <= set(msgs), set(msgs)
    urdf = ET.fromstring(msgs["/robot_description"][-1][1].data)
    links = {link.get("name") for link in urdf.iter("link")}
    joints = {j.get("name"): j for j in urdf.iter("joint")}
    static_children = {t.child_frame_id for _, m in msgs["/tf_static"] for t in m.transforms}
    fixed = {j.find("child").get("link") for j in joints.values() if j.get("type") == "fixed"}
    assert fixed and fixed <= static_children <= links
    revolute = {name: j.find("child").get("link") for name, j in joints.items()
                if j.get("type") == "revolute" and j.find("mimic") is None}
    assert len(revolute) == 12, sorted(revolute)
    # joint positions and link rotations at the same stamps
    q_by_stamp = {}
    for _, js in msgs["/joint_states"]:
        stamp = (js.header.stamp.sec, js.header.stamp.nanosec)
        q_by_stamp[stamp] = dict(zip(js.name, js.position, strict=True))
    rot: dict[str, list] = {}
    for _, m in msgs["/tf"]:
        for t in m.transforms:
            stamp = (t.header.stamp.sec, t.header.stamp.nanosec)
            if t.child_frame_id in revolute.values() and stamp in q_by_stamp:
                r = t.transform.rotation
                rot.setdefault(t.child_frame_id, []).append((stamp, (r.x, r.y, r.z, r.w)))
    moved = {}
    for joint, child in revolute.items():
        (s0, quat0), (s1, quat1) = rot[child][0], rot[child][-1]
        angle = 2.0 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(quat0, quat1,
                                                                       strict=True)))))
        dq = abs(q_by_stamp[s1][joint] - q_by_stamp[s0][joint])
        assert angle == pytest.approx(dq, abs=1e-6), (joint, angle, dq)
        moved[joint] = dq
    assert max(moved.values()) > 1e-3, f"the fingers do not move in /tf: {moved}"
    info = yaml.safe_load((bag_path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["ros_distro"] == "jazzy"
    custom = info["custom_data"]
    assert custom["scenario.object_spec"] and custom["scenario.grasp_file"], custom
    assert float(custom["scenario.f_g_estimate_n"]) > 0.0 and float(custom["scenario.weight_n"]) > 0
    qos = {e["topic_metadata"]["name"]: e["topic_metadata"]["offered_qos_profiles"]
           for e in info["topics_with_message_count"]}
    for topic in ("/tf_static", "/robot_description"):
        assert {q["durability"] for q in qos[topic]} == {"transient_local"}, (topic, qos[topic])
    assert {q["durability"] for q in qos["/tf"]} == {"volatile"}
