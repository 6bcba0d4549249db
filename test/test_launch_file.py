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
from tmd_torque.ros.suite import SHARED_CONFIG, SUITE, node_section  # noqa: E402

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
        self.namespace = namespace
        self.parameters = list(parameters or [])
        self.remappings = remappings


class OpaqueFunction:
    def __init__(self, *, function, args=None, kwargs=None):
        self.function, self.args, self.kwargs = function, list(args or []), dict(kwargs or {})


class LaunchContext:
    """What an OpaqueFunction's function gets: substitutions performed with the arguments."""

    def __init__(self, args):
        self.args = args

    def perform_substitution(self, substitution):
        return _resolve_text(substitution, self.args)


class ParameterValue:
    def __init__(self, value, *, value_type=None):
        self.value, self.value_type = value, value_type


def _stub_modules() -> dict:
    mods = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions",
        "launch_ros.parameter_descriptions")}
    mods["launch"].LaunchDescription = LaunchDescription
    mods["launch.actions"].DeclareLaunchArgument = DeclareLaunchArgument
    mods["launch.actions"].OpaqueFunction = OpaqueFunction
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
    if isinstance(value, list):  # a list of substitutions is their concatenated text
        return "".join(_resolve_text(v, args) for v in value)
    return value


def _nodes(ld, args):
    """The launch's Nodes, OpaqueFunctions executed (as launch does, with the arguments)."""
    out = []
    for e in ld.entities:
        if isinstance(e, OpaqueFunction):
            out += e.function(LaunchContext(args), *e.args, **e.kwargs)
        elif isinstance(e, Node):
            out.append(e)
    return out


def _node_parameters(node, args):
    out = {}
    for entry in node.parameters:
        if isinstance(entry, dict):
            out.update({k: _resolve(v, args) for k, v in entry.items()})
            continue
        data = yaml.safe_load(Path(entry).read_text())
        for section in ("/**", node_section(node.name)):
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


def _args(ld, **given):
    args = {name: a.default_value for name, a in _arguments(ld).items()}
    assert set(given) <= set(args)
    args.update(given)
    return args


def _resolved(ld, **given):
    args = _args(ld, **given)
    return {n.name: _node_parameters(n, args) for n in _nodes(ld, args)}


def _config(exe):
    configs = dict(SUITE)
    return yaml.safe_load((ROOT / "config" / configs[exe]).read_text())[
        node_section(exe)]["ros__parameters"]


def test_arguments_and_their_defaults(monkeypatch):
    args = _arguments(_load(monkeypatch, robot_state_publisher=False))
    assert set(args) == {"use_sim_time", "predictor", "grasp_file", "object", "namespace",
                         "frame_prefix"}
    assert args["namespace"].default_value == "" and args["frame_prefix"].default_value == ""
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
    nodes = {n.name: n for n in _nodes(ld, _args(ld))}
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


@pytest.mark.parametrize("robot_state_publisher", [False, True])
def test_namespace_and_frame_prefix(monkeypatch, robot_state_publisher):
    """Every node in the namespace; the hand's frames prefixed in every node that names them and
    in the URDF (state_publisher's frame_prefix, or robot_state_publisher's robot_description);
    the world frame shared."""
    ld = _load(monkeypatch, robot_state_publisher=robot_state_publisher)
    args = _args(ld, namespace="left", frame_prefix="left/")
    nodes = _nodes(ld, args)
    assert {_resolve_text(n.namespace, args) for n in nodes} == {"left"}
    params = {n.name: _node_parameters(n, args) for n in nodes}
    for name in (exe for exe, _ in SUITE):
        assert params[name]["hand_frame"] == "left/palm", name
        assert params[name]["object_frame"] == "left/object", name
        assert params[name].get("world_frame", "world") == "world"
    assert params["state_publisher"]["frame_prefix"] == "left/"
    if robot_state_publisher:
        assert params["robot_state_publisher"]["robot_description"] == \
            hand_urdf(frame_prefix="left/")
        assert "frame_prefix" not in params["robot_state_publisher"]  # the links carry it
    default = _resolved(ld)
    assert default["state_publisher"]["hand_frame"] == "palm"
    assert default["state_publisher"]["frame_prefix"] == ""
    with pytest.raises(ValueError, match="frame_prefix"):
        _resolved(_load(monkeypatch, robot_state_publisher=True), frame_prefix="/left")
