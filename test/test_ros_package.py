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


@pytest.mark.parametrize("name", ["tmd-torque", "bringup", "grasp_lift_demo", "replay"])
def test_tools_start(name):
    out = subprocess.run([_exe(name), "--help"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "usage" in out.stdout.lower()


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


def test_bringup_demo_lifts_the_object_through_the_suite(tmp_path):
    """The multi-process integration test: the whole suite over DDS (sim_bridge, the predictor
    with its config's default, the shipped network on the voxelizer's grid, impedance_setpoint
    with the gravity ramp) lifts a YCB object of
    unknown mass, with every torque within the limits, and records the episode."""
    bag_path = tmp_path / "episode"
    out = subprocess.run([_exe("bringup"), "--demo", "--record", str(bag_path),
                          "--demo-args", f"--out {tmp_path}"],
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert '"lifted": true' in out.stdout and '"torques_within_limits": true' in out.stdout
    assert (tmp_path / "grasp_lift.png").stat().st_size > 10_000
    from tmd_torque.ros import bag

    topics = {m.topic for m in bag.read_bag(bag_path)}
    assert {"/joint_states", "/torques", "/hand_position_controller/commands",
            "/gravity_ramp", "/object_pose", "/sim_bridge/scenario"} <= topics
    # replay the recorded episode against a fresh sim bridge: the same outcome
    out = subprocess.run([_exe("replay"), str(bag_path), "--out", str(tmp_path / "r.json")],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    import json

    result = json.loads((tmp_path / "r.json").read_text())
    assert result["recorded"]["lifted"] and result["replayed"]["lifted"]
    assert result["set_points"] > 50
    assert abs(result["difference"]["object_rise_mm"]) < 20.0
