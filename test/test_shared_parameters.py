"""The parameter schemas (tmd_torque/ros/params/*.yaml) against the configuration files: every
value a config file sets is a declared parameter of that node with a value its schema allows;
the shared parameters live in config/shared.yaml only, and every node whose schema lists one
reads it from there; a node config states a default only where the launch file reads it. And
the schema loader itself: ranges from tmd_torque.bounds, no placeholder ranges, mutability
spelled out for plain nodes, malformed schemas refused with one line."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from tmd_torque import bounds
from tmd_torque.ros import parameters as P
from tmd_torque.ros.suite import SHARED_CONFIG, SUITE, node_section

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
#: the managed (lifecycle) nodes: their schema adds managed.yaml
MANAGED = {"impedance_setpoint", "torque_predictor"}
#: node-config values that may equal the schema default: the launch file reads them as its
#: arguments' defaults, or switches them where robot_state_publisher runs
STATED_FOR_LAUNCH = {("torque_predictor", "predictor"), ("sim_bridge", "object_spec"),
                     ("sim_bridge", "grasp_file"),
                     ("state_publisher", "publish_robot_description"),
                     ("state_publisher", "publish_link_transforms")}
#: values unlike every default, so that a node that reads its own default is caught
CHANGED = {"k_p_nm_per_rad": 4.25, "k_d_nms_per_rad": 0.21,
           "camera.position_m": [0.5, 0.1, 0.35], "camera.look_at_m": [0.01, 0.02, 0.06],
           "world_frame": "map", "hand_frame": "palm", "object_frame": "grasped_object"}


def _flatten(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _shared_config() -> dict:
    data = yaml.safe_load((CONFIG / SHARED_CONFIG).read_text())
    assert set(data) == {"/**"} and set(data["/**"]) == {"ros__parameters"}
    return _flatten(data["/**"]["ros__parameters"])


def _node_config(exe: str, config: str) -> dict:
    data = yaml.safe_load((CONFIG / config).read_text())
    section = node_section(exe)
    assert set(data) == {section} and set(data[section]) == {"ros__parameters"}, config
    return _flatten(data[section]["ros__parameters"] or {})


def _schema(exe: str) -> dict:
    return P.load_schema(exe, exe in MANAGED)


def _consumers() -> dict[str, set[str]]:
    """Shared parameter -> the suite's nodes whose schema lists it."""
    shared = P.load_schema(P.SHARED_SCHEMA)
    out = {name: set() for name in P._read(P.SHARED_SCHEMA, None)}
    for exe, _ in SUITE:
        for name, spec in _schema(exe).items():
            if name in out and spec.description == shared[name].description:
                out[name].add(exe)
    return out


def test_every_node_of_the_suite_and_the_recorder_has_a_schema():
    assert set(P.schema_names()) == {exe for exe, _ in SUITE} | {"recorder"}


@pytest.mark.parametrize("exe,config", SUITE)
def test_config_values_are_declared_and_allowed(exe, config):
    schema = _schema(exe)
    for name, value in _node_config(exe, config).items():
        assert name in schema, f"{config}: {name} is not a parameter of {exe}"
        schema[name].check(value)  # raises ParameterError with the reason
        if value == schema[name].default:
            assert (exe, name) in STATED_FOR_LAUNCH, \
                f"{config}: {name} repeats its schema default {value!r}"


def test_shared_values_are_allowed_and_appear_in_no_node_config():
    shared_schema = P._read(P.SHARED_SCHEMA, None)
    shared = _shared_config()
    assert set(shared) == set(shared_schema)
    for name, value in shared.items():
        shared_schema[name].check(value)
    for exe, config in SUITE:
        assert not set(_node_config(exe, config)) & set(shared), \
            f"{config} repeats shared parameters"


def test_every_shared_parameter_has_a_reader():
    consumers = _consumers()
    assert all(consumers.values()), consumers
    assert consumers["k_p_nm_per_rad"] == {"sim_bridge", "impedance_setpoint"}


def test_numeric_ranges_come_from_the_bounds_table():
    """No placeholder ranges: every number has a range, named in tmd_torque.bounds unless it
    is a documented literal (an optional 0 or the grid size)."""
    literal = {("sim_bridge", "object_mass_kg"), ("voxelizer", "grid.size")}
    for exe in P.schema_names():
        for name, spec in P.load_schema(exe, exe in MANAGED).items():
            if spec.element_type not in ("int", "double"):
                continue
            assert spec.lo is not None, f"{exe}: {name} has no range"
            assert (spec.lo, spec.hi) != (1e-6, 1e6), f"{exe}: {name} has a placeholder range"
            if (exe, name) in literal:
                continue
            bound = getattr(bounds, spec.bound)
            assert (spec.lo, spec.hi) == (bound.lo, bound.hi), (exe, name)
    assert P.load_schema("voxelizer")["grid.size"].hi == bounds.GRID_SIZE_MAX
    assert P.load_schema("sim_bridge")["object_mass_kg"].hi == bounds.OBJECT_MASS_KG.hi


def test_plain_nodes_state_every_mutability():
    for exe in P.schema_names():
        if exe in MANAGED:
            continue
        loose = [n for n, s in P.load_schema(exe).items() if s.mutability == P.CONFIGURE]
        assert not loose, f"{exe} (no lifecycle) must mark {loose} read_only or dynamic"


def test_enums_match_the_code():
    from tmd_torque.perception.completion import METHODS
    from tmd_torque.ros.recorder_node import SCENARIO_KEYS
    from tmd_torque.ros.suite import EPISODE_TOPICS
    from tmd_torque.ros.torque_predictor_node import F_G_SOURCES
    from tmd_torque.torques import available

    pred = P.load_schema("torque_predictor", True)
    assert pred["f_g_source"].choices() == F_G_SOURCES
    assert set(pred["predictor"].choices()) == set(available())
    assert P.load_schema("voxelizer")["completion.method"].choices() == METHODS
    rec = P.load_schema("recorder")
    assert rec["topics"].default == list(EPISODE_TOPICS)
    assert {n.split(".", 1)[1] for n in rec if n.startswith("scenario.")} == set(SCENARIO_KEYS)


def test_network_runtime_choices_are_the_runtimes():
    runtime = pytest.importorskip("tmd_torque.network.runtime")
    assert P.load_schema("torque_predictor", True)["network_runtime"].choices() == \
        runtime.RUNTIMES


@pytest.mark.parametrize("name,value,why", [
    ("ramp.rate_n_per_s", 0.0, "outside [0.01, 100] (RAMP_RATE_N_PER_S)"),
    ("ramp.rate_n_per_s", float("nan"), "outside"),
    ("ramp.rate_n_per_s", 2, "expected double, got 2 (write floats as 1.0, not 1)"),
    ("q_m_mode", "bogus", "'bogus' is not one of ['latched', 'latest']"),
    ("tau_max_nm", [1.0] * 11 + [50.0], "50.0 outside [-10, 10]"),
    ("joint_names", [], "must not be empty"),
])
def test_the_check_refuses_with_one_line(name, value, why):
    spec = P.load_schema("impedance_setpoint", True)[name]
    with pytest.raises(P.ParameterError) as err:
        spec.check(value)
    assert why in str(err.value) and "\n" not in str(err.value)
    spec.check(spec.default)


def test_a_malformed_schema_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(P, "SCHEMA_DIR", tmp_path)
    (tmp_path / "shared.yaml").write_text("shared: {}\n")
    cases = {
        "x: {type: float, default_value: 1.0, description: d}": "type 'float'",
        "x: {type: double, default_value: 1.0}": "needs default_value and description",
        "x: {type: double, default_value: 1.0, description: d, validation: {bounds<>: NOPE}}":
            "not a tmd_torque.bounds.Bound",
        "x: {type: double, default_value: 5000.0, description: d, validation: "
        "{bounds<>: RATE_HZ}, dynamic: true}": "the default of x: 5000.0",
        "x: {type: int, default_value: 1, description: d, read_only: true, dynamic: true}":
            "cannot be read_only and dynamic",
        "x: {shared: true}": "not a parameter of shared.yaml",
    }
    for i, (body, why) in enumerate(cases.items()):
        name = f"n{i}"
        (tmp_path / f"{name}.yaml").write_text(f"{name}:\n  {body}\n")
        P.load_schema.cache_clear()
        with pytest.raises(P.ParameterError, match=why.replace("[", r"\[")):
            P.load_schema(name)
    P.load_schema.cache_clear()
    (tmp_path / "ok.yaml").write_text("ok:\n  x: {type: double, default_value: 1.5, "
                                      "description: d, validation: {bounds<>: [1.0, 2.0]}}\n")
    assert P.load_schema("ok")["x"].hi == 2.0
    P.load_schema.cache_clear()


def _node_classes():
    from tmd_torque.ros.impedance_node import ImpedanceSetpointNode
    from tmd_torque.ros.sim_bridge_node import SimBridgeNode
    from tmd_torque.ros.state_publisher_node import StatePublisherNode
    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode
    from tmd_torque.ros.voxelizer_node import VoxelizerNode

    return {"sim_bridge": SimBridgeNode, "impedance_setpoint": ImpedanceSetpointNode,
            "torque_predictor": TorquePredictorNode, "voxelizer": VoxelizerNode,
            "state_publisher": StatePublisherNode}


@pytest.mark.ros  # starts the node executables (DDS in their own processes)
def test_every_node_reads_the_shared_file_and_declares_its_schema(tmp_path):
    """The nodes started in-process with the shared file (values changed from the defaults)
    and their own config files, as bringup and the launch file start them: each declares
    exactly its schema, with the descriptors' ranges and read_only, and uses the shared
    values."""
    rclpy = pytest.importorskip("rclpy")
    pytest.importorskip("tmd_torque_msgs.msg")
    pytest.importorskip("tf2_msgs.msg")
    data = yaml.safe_load((CONFIG / SHARED_CONFIG).read_text())
    params = data["/**"]["ros__parameters"]
    params["k_p_nm_per_rad"] = CHANGED["k_p_nm_per_rad"]
    params["k_d_nms_per_rad"] = CHANGED["k_d_nms_per_rad"]
    params["camera"] = {"position_m": CHANGED["camera.position_m"],
                        "look_at_m": CHANGED["camera.look_at_m"]}
    for name in ("world_frame", "hand_frame", "object_frame"):
        params[name] = CHANGED[name]
    shared = tmp_path / SHARED_CONFIG
    shared.write_text(yaml.safe_dump(data))
    args = ["--ros-args", "--params-file", str(shared)]
    for _, config in SUITE:
        args += ["--params-file", str(CONFIG / config)]
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    consumers = _consumers()
    readers = {name: set() for name in consumers}
    try:
        classes = _node_classes()
        assert set(classes) == {exe for exe, _ in SUITE}
        for exe, cls in classes.items():
            node = cls(context=context)
            try:
                schema = _schema(exe)
                declared = set(node._parameters) - {"use_sim_time",
                                                    "start_type_description_service"}
                assert declared == set(schema), (exe, declared ^ set(schema))
                for name, spec in schema.items():
                    d = node.describe_parameter(name)
                    assert d.read_only == (spec.mutability == P.READ_ONLY
                                           or (spec.mutability == P.CONFIGURE
                                               and exe not in MANAGED)), (exe, name)
                    if spec.type == "double" and spec.lo is not None:
                        r = d.floating_point_range[0]
                        assert (r.from_value, r.to_value) == (spec.lo, spec.hi), (exe, name)
                for name, value in CHANGED.items():
                    if node.has_parameter(name):
                        readers[name].add(exe)
                        got = node.get_parameter(name).value
                        assert list(got) == value if isinstance(value, list) else got == value, \
                            (exe, name, got)
                # and the nodes use what they read
                if exe == "sim_bridge":
                    assert node.settings.k_p_nm_per_rad == CHANGED["k_p_nm_per_rad"]
                    assert node.settings.k_d_nms_per_rad == CHANGED["k_d_nms_per_rad"]
                    np.testing.assert_array_equal(node.camera_pos_m, CHANGED["camera.position_m"])
                    assert node.object_frame == CHANGED["object_frame"]  # hand_pose's frame_id
                    assert node.camera_include_table is True  # config/sim_bridge.yaml
                if exe == "impedance_setpoint":
                    np.testing.assert_array_equal(node.k_p, [CHANGED["k_p_nm_per_rad"]] * 12)
                if exe == "torque_predictor":  # the frames it checks its inputs against
                    assert node.object_frame == CHANGED["object_frame"]
                    assert node.hand_frame == CHANGED["hand_frame"]
                if exe == "voxelizer":
                    np.testing.assert_array_equal(node.camera_pos, CHANGED["camera.position_m"])
            finally:
                node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert readers == {n: c for n, c in consumers.items() if n in CHANGED}
