"""One source per parameter: k_p, k_d, the camera pose and the frame ids live only in
config/shared.yaml (a `/**:` section), and every node that uses one reads it from there. The
nodes are started in-process with the shared file (values changed from the defaults) and their
own config files, as bringup and the launch file start them."""

from pathlib import Path

import numpy as np
import pytest
import yaml

rclpy = pytest.importorskip("rclpy")

from tmd_torque.ros.suite import SHARED_CONFIG, SUITE, node_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
#: who must read each shared parameter
CONSUMERS = {
    "k_p_nm_per_rad": {"sim_bridge", "impedance_setpoint"},
    "k_d_nms_per_rad": {"sim_bridge"},
    "camera.position_m": {"sim_bridge", "voxelizer"},
    "camera.look_at_m": {"sim_bridge"},
    "world_frame": {"sim_bridge", "voxelizer", "state_publisher"},
    "hand_frame": {"voxelizer", "state_publisher", "torque_predictor"},
    "object_frame": {"sim_bridge", "state_publisher", "torque_predictor"},
}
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


def _shared() -> dict:
    data = yaml.safe_load((CONFIG / SHARED_CONFIG).read_text())
    assert set(data) == {"/**"} and set(data["/**"]) == {"ros__parameters"}
    return _flatten(data["/**"]["ros__parameters"])


def test_shared_names_appear_in_no_node_config():
    shared = _shared()
    assert set(shared) == set(CONSUMERS)
    for exe, config in SUITE:
        own = _flatten(yaml.safe_load((CONFIG / config).read_text())[node_section(exe)]
                       ["ros__parameters"])
        assert not set(own) & set(shared), f"{config} repeats shared parameters"


def _node_classes():
    from tmd_torque.ros.impedance_node import ImpedanceSetpointNode
    from tmd_torque.ros.sim_bridge_node import SimBridgeNode
    from tmd_torque.ros.state_publisher_node import StatePublisherNode
    from tmd_torque.ros.torque_predictor_node import TorquePredictorNode
    from tmd_torque.ros.voxelizer_node import VoxelizerNode

    return {"sim_bridge": SimBridgeNode, "impedance_setpoint": ImpedanceSetpointNode,
            "torque_predictor": TorquePredictorNode, "voxelizer": VoxelizerNode,
            "state_publisher": StatePublisherNode}


def test_every_node_reads_the_shared_file(tmp_path):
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
    readers = {name: set() for name in CONSUMERS}
    try:
        classes = _node_classes()
        assert set(classes) == {exe for exe, _ in SUITE}
        for exe, cls in classes.items():
            node = cls(context=context)
            try:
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
    assert readers == CONSUMERS
