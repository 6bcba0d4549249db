"""launch/tmd_torque.launch.py, loaded with a minimal stand-in for the launch / launch_ros API
(neither is on PyPI; on apt ROS 2 test_ros_package loads it with the real one). The stand-in
records what the file builds, with the real constructors' keyword signatures, and resolves the
node parameters as launch_ros does (parameter files in order, `/**` and the node's own section;
a substitution's text parsed as YAML unless a ParameterValue gives its type). Checked: the
arguments and their defaults (the config files' values), one node per suite entry with the
shared and its own file, and what each argument sets."""

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

ament = pytest.importorskip("ament_index_python.packages")

from tmd_torque.hand.urdf import hand_urdf  # noqa: E402
from tmd_torque.ros.suite import SHARED_CONFIG, SUITE  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / "launch" / "tmd_torque.launch.py"


class LaunchDescription:
    def __init__(self, initial_entities=None, *, deprecated_reason=None):
        self.entities = list(initial_entities or [])


class DeclareLaunchArgument:
    def __init__(self, name, *, default_value=None, description=None, choices=None):
        self.name, self.default_value, self.description = name, default_value, description


class LaunchConfiguration:
    def __init__(self, variable_name, *, default=None):
        self.variable_name, self.default = variable_name, default


class Node:
    def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None,
                 parameters=None, remappings=None, ros_arguments=None, arguments=None,
                 output="log", **kwargs):
        self.executable, self.package, self.name = executable, package, name
        self.parameters = list(parameters or [])
        self.remappings = remappings


class ParameterValue:
    def __init__(self, value, *, value_type=None):
        self.value, self.value_type = value, value_type


def _stub_modules() -> dict:
    mods = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions",
        "launch_ros.parameter_descriptions")}
    mods["launch"].LaunchDescription = LaunchDescription
    mods["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch_ros.actions"].Node = Node
    mods["launch_ros.parameter_descriptions"].ParameterValue = ParameterValue
    return mods


def _load(monkeypatch, *, robot_state_publisher: bool) -> LaunchDescription:
    for name, module in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    real_prefix = ament.get_package_prefix

    def prefix(name):
        if name == "robot_state_publisher":
            if robot_state_publisher:
                return "/opt/ros/jazzy"
            raise ament.PackageNotFoundError(name)
        return real_prefix(name)

    monkeypatch.setattr(ament, "get_package_prefix", prefix)
    spec = importlib.util.spec_from_file_location("tmd_torque_launch", LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.generate_launch_description()


def _arguments(ld):
    return {e.name: e for e in ld.entities if isinstance(e, DeclareLaunchArgument)}


def _resolve(value, args):
    if isinstance(value, ParameterValue):
        inner = _resolve_text(value.value, args)
        return value.value_type(inner) if value.value_type else yaml.safe_load(inner)
    if isinstance(value, LaunchConfiguration):
        return yaml.safe_load(_resolve_text(value, args))
    return value


def _resolve_text(value, args):
    if isinstance(value, LaunchConfiguration):
        assert value.variable_name in args, f"undeclared launch argument {value.variable_name}"
        return args[value.variable_name]
    return value


def _node_parameters(node, args):
    out = {}
    for entry in node.parameters:
        if isinstance(entry, dict):
            out.update({k: _resolve(v, args) for k, v in entry.items()})
            continue
        data = yaml.safe_load(Path(entry).read_text())
        for section in ("/**", node.name):
            out.update(_flatten(data.get(section, {}).get("ros__parameters", {})))
    return out


def _flatten(tree, prefix=""):
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _resolved(ld, **given):
    args = {name: a.default_value for name, a in _arguments(ld).items()}
    assert set(given) <= set(args)
    args.update(given)
    return {n.name: _node_parameters(n, args) for n in ld.entities if isinstance(n, Node)}


def _config(exe):
    configs = dict(SUITE)
    return yaml.safe_load((ROOT / "config" / configs[exe]).read_text())[exe]["ros__parameters"]


def test_arguments_and_their_defaults(monkeypatch):
    args = _arguments(_load(monkeypatch, robot_state_publisher=False))
    assert set(args) == {"use_sim_time", "predictor", "grasp_file", "object"}
    assert args["use_sim_time"].default_value == "false"
    assert args["predictor"].default_value == _config("torque_predictor")["predictor"]
    assert args["grasp_file"].default_value == _config("sim_bridge")["grasp_file"]
    assert args["object"].default_value == _config("sim_bridge")["object_spec"]
    assert all(a.description for a in args.values())


def test_one_node_per_suite_entry_with_the_shared_and_its_own_file(monkeypatch):
    ld = _load(monkeypatch, robot_state_publisher=False)
    nodes = [e for e in ld.entities if isinstance(e, Node)]
    assert [(n.package, n.executable, n.name) for n in nodes] == [
        ("tmd_torque", exe, exe) for exe, _ in SUITE]
    share = Path(ament.get_package_share_directory("tmd_torque")) / "config"
    for node, (_, config) in zip(nodes, SUITE, strict=True):
        files = [p for p in node.parameters if not isinstance(p, dict)]
        assert files == [str(share / SHARED_CONFIG), str(share / config)]
        assert all(Path(f).is_file() for f in files)


def test_defaults_give_the_config_files_values(monkeypatch):
    params = _resolved(_load(monkeypatch, robot_state_publisher=False))
    assert params["sim_bridge"]["publish_clock"] is False
    assert params["sim_bridge"]["grasp_file"] == "" and params["sim_bridge"]["object_spec"] == ""
    assert params["torque_predictor"]["predictor"] == _config("torque_predictor")["predictor"]
    assert "use_sim_time" not in params["sim_bridge"]
    assert all(p["use_sim_time"] is False for name, p in params.items() if name != "sim_bridge")
    shared = _flatten(yaml.safe_load((ROOT / "config" / SHARED_CONFIG).read_text())["/**"]
                      ["ros__parameters"])
    assert params["impedance_setpoint"]["k_p_nm_per_rad"] == shared["k_p_nm_per_rad"]
    assert params["voxelizer"]["camera.position_m"] == shared["camera.position_m"]
    assert params["state_publisher"]["publish_link_transforms"] is True


def test_arguments_reach_their_nodes(monkeypatch):
    params = _resolved(_load(monkeypatch, robot_state_publisher=False), use_sim_time="true",
                       predictor="optimizer", grasp_file="/data/grasps.json",
                       object="ycb:006_mustard_bottle")
    assert params["sim_bridge"]["publish_clock"] is True
    assert all(p["use_sim_time"] is True for name, p in params.items() if name != "sim_bridge")
    assert params["torque_predictor"]["predictor"] == "optimizer"
    assert params["sim_bridge"]["grasp_file"] == "/data/grasps.json"
    assert params["sim_bridge"]["object_spec"] == "ycb:006_mustard_bottle"
    # a string argument that YAML would read as a number stays a string
    assert _resolved(_load(monkeypatch, robot_state_publisher=False),
                     object="1e3")["sim_bridge"]["object_spec"] == "1e3"


def test_robot_state_publisher_takes_over_where_installed(monkeypatch):
    ld = _load(monkeypatch, robot_state_publisher=True)
    nodes = {n.name: n for n in ld.entities if isinstance(n, Node)}
    rsp = nodes["robot_state_publisher"]
    assert (rsp.package, rsp.executable) == ("robot_state_publisher", "robot_state_publisher")
    params = _resolved(ld, use_sim_time="true")
    assert params["robot_state_publisher"]["robot_description"] == hand_urdf()
    assert params["robot_state_publisher"]["use_sim_time"] is True
    assert params["state_publisher"]["publish_robot_description"] is False
    assert params["state_publisher"]["publish_link_transforms"] is False
    without = _resolved(_load(monkeypatch, robot_state_publisher=False))
    assert "robot_state_publisher" not in without
    assert without["state_publisher"]["publish_robot_description"] is True
