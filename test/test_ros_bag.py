"""rosbag2 bags (directory, MCAP storage, metadata.yaml with QoS): round trip; the files checked
against rosbag2 Jazzy's format (rosbag2_storage yaml.hpp / qos.cpp, rosbag2_storage_mcap
mcap_storage.cpp, rosbag2_cpp local_message_definition_source.cpp) and read by two decoders
independent of the writer (rosbags' reader and type system, mcap with mcap_ros2's CDR decoder);
atomic writes, corrupt bags, the single-file bags of earlier versions."""

import json
import os

import numpy as np
import pytest

pytest.importorskip("rclpy")
import yaml  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap.writer import CompressionType  # noqa: E402
from mcap.writer import Writer as McapFileWriter  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.serialization import serialize_message  # noqa: E402
from rosbags.interfaces import QosDurability, QosReliability  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from tmd_torque.cli import main as tmd_torque_main  # noqa: E402
from tmd_torque.ros import bag  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques, SdfGrid  # noqa: E402

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE_1 = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
QOS = {"/joint_states": qos_profile_sensor_data, "/torques": RELIABLE_1, "/sdf_grid": LATCHED,
       "/gravity_ramp": RELIABLE_1}
# rosbag2_storage qos.cpp convert<rclcpp::QoS>::encode: the keys of one profile (version 9)
QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions"}
# rmw_qos_*_policy_to_str (rmw/qos_string_conversions.c)
RMW_STRINGS = {
    "history": {"system_default", "keep_last", "keep_all", "unknown"},
    "reliability": {"system_default", "reliable", "best_effort", "best_available", "unknown"},
    "durability": {"system_default", "transient_local", "volatile", "best_available", "unknown"},
    "liveliness": {"system_default", "automatic", "manual_by_topic", "best_available",
                   "unknown"},
}


def _messages():
    js = JointState()
    js.header.stamp.sec = 5
    js.name = ["a", "b"]
    js.position = [0.1, 0.2]
    tq = JointTorques()
    tq.joint_names = ["a"]
    tq.effort_nm = [1.5]
    tq.predictor = "baseline_scaled"
    grid = SdfGrid()
    grid.size_x = grid.size_y = grid.size_z = 4
    grid.data = np.arange(64, dtype=np.float32)
    ramp = GravityRamp()
    ramp.state = GravityRamp.STATE_RAMPING
    ramp.f_g_estimate_n = 2.5
    return [("/joint_states", js), ("/torques", tq), ("/sdf_grid", grid), ("/gravity_ramp", ramp)]


def _write_episode(path):
    with bag.BagWriter(path) as w:
        for i, (topic, msg) in enumerate(_messages()):
            w.add_topic(topic, bag.type_name_of(msg), [QOS[topic]])
            w.write(topic, msg, 1_000 + i)
        w.set_custom_data({"scenario.object_spec": "box:0.05,0.05,0.1", "scenario.seed": 3})


def test_schema_text_is_rosbag2s():
    """LocalMessageDefinitionSource::get_full_text: the .msg, then per dependency (sorted, depth
    first, once) a newline, 80 '=', 'MSG: ' and the type as written in the .msg."""
    header = bag.message_definition("std_msgs/msg/Header")
    time_text = bag._interface_file("builtin_interfaces/msg/Time", ".msg").read_text()
    assert header == (bag._interface_file("std_msgs/msg/Header", ".msg").read_text() + "\n"
                      + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" + time_text)
    text = bag.message_definition("tmd_torque_msgs/msg/SdfGrid")
    assert text.startswith(bag._interface_file("tmd_torque_msgs/msg/SdfGrid", ".msg").read_text())
    sections = [s.split("\n", 1)[0] for s in text.split("=" * 80 + "\nMSG: ")[1:]]
    # sorted (std::set), Header's own dependency right after it
    assert sections == ["geometry_msgs/Point", "std_msgs/Header", "builtin_interfaces/Time"]
    assert "\n\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text


@pytest.mark.parametrize("type_name", ["tmd_torque_msgs/msg/SdfGrid", "sensor_msgs/msg/JointState",
                                       "tmd_torque_msgs/msg/JointTorques"])
def test_schema_text_and_type_hash_agree_with_rosbags(type_name):
    """rosbags parses our schema text and computes the RIHS01 hash of what it parsed (its own
    implementation of REP 2011): the same hash rosidl installed (the bag's type hash)."""
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(bag.message_definition(type_name), type_name))
    assert store.hash_rihs01(type_name) == bag.type_description_hash(type_name)
    assert bag.type_description_hash(type_name).startswith("RIHS01_")


def test_round_trip_and_rosbag2_metadata(tmp_path):
    path = tmp_path / "episode"
    _write_episode(path)
    assert sorted(p.name for p in path.iterdir()) == ["episode_0.mcap", "metadata.yaml"]
    assert not (tmp_path / "episode.part").exists()

    back = list(bag.read_bag(path))
    assert [m.topic for m in back] == [t for t, _ in _messages()]
    assert [m.t_ns for m in back] == [1000, 1001, 1002, 1003]
    assert back[0].msg.name == ["a", "b"] and list(back[0].msg.position) == [0.1, 0.2]
    assert back[1].msg.predictor == "baseline_scaled"
    np.testing.assert_array_equal(np.asarray(back[2].msg.data), np.arange(64))
    assert [m.topic for m in bag.read_bag(path, topics=["/torques"])] == ["/torques"]
    assert list(bag.read_bag(path, topics=["/nope"])) == []
    assert bag.read_custom_data(path) == {"scenario.object_spec": "box:0.05,0.05,0.1",
                                          "scenario.seed": "3"}

    # metadata.yaml as rosbag2_storage's convert<BagMetadata> (metadata_io.cpp, yaml.hpp)
    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert set(info) == {"version", "storage_identifier", "duration", "starting_time",
                         "message_count", "topics_with_message_count", "compression_format",
                         "compression_mode", "relative_file_paths", "files", "custom_data",
                         "ros_distro"}
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["episode_0.mcap"]
    assert info["message_count"] == 4
    assert info["starting_time"] == {"nanoseconds_since_epoch": 1000}
    assert info["duration"] == {"nanoseconds": 3}
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["files"] == [{"path": "episode_0.mcap", "message_count": 4,
                              "starting_time": {"nanoseconds_since_epoch": 1000},
                              "duration": {"nanoseconds": 3}}]
    assert info["ros_distro"] == bag.ROS_DISTRO == (os.environ.get("ROS_DISTRO") or "jazzy")
    topics = {}
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert set(meta) == {"name", "type", "serialization_format", "offered_qos_profiles",
                             "type_description_hash"}
        assert entry["message_count"] == 1 and meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"] == bag.type_description_hash(meta["type"])
        assert isinstance(meta["offered_qos_profiles"], list)  # version 9: a list, not a string
        for q in meta["offered_qos_profiles"]:
            assert set(q) == QOS_KEYS
            assert all(q[k] in RMW_STRINGS[k] for k in RMW_STRINGS)
            assert set(q["deadline"]) == {"sec", "nsec"}
        topics[meta["name"]] = meta
    assert topics["/sdf_grid"]["type"] == "tmd_torque_msgs/msg/SdfGrid"
    (grid_qos,) = topics["/sdf_grid"]["offered_qos_profiles"]
    assert (grid_qos["reliability"], grid_qos["durability"], grid_qos["history"],
            grid_qos["depth"]) == ("reliable", "transient_local", "keep_last", 1)
    (js_qos,) = topics["/joint_states"]["offered_qos_profiles"]
    assert (js_qos["reliability"], js_qos["durability"]) == ("best_effort", "volatile")
    assert topics["/torques"]["offered_qos_profiles"][0]["reliability"] == "reliable"

    # rosbags' reader (metadata.yaml + storage): connections with QoS, hashes and schema text
    with Reader(path) as reader:
        assert reader.message_count == 4
        conns = {c.topic: c for c in reader.connections}
        (q,) = conns["/sdf_grid"].ext.offered_qos_profiles
        assert q.durability == QosDurability.TRANSIENT_LOCAL
        assert q.reliability == QosReliability.RELIABLE and q.depth == 1
        assert conns["/joint_states"].ext.offered_qos_profiles[0].reliability == \
            QosReliability.BEST_EFFORT
        assert conns["/torques"].digest == bag.type_description_hash(
            "tmd_torque_msgs/msg/JointTorques")
        assert conns["/torques"].msgdef.data == bag.message_definition(
            "tmd_torque_msgs/msg/JointTorques")
        assert [c.topic for c, _, _ in reader.messages()] == [t for t, _ in _messages()]


def test_mcap_storage_independent_decoder(tmp_path):
    """The storage file as rosbag2_storage_mcap writes it, read by mcap + mcap_ros2 (they know
    nothing of rosbags): profile ros2, ros2msg schemas, CDR channels with the metadata
    ``offered_qos_profiles`` (the YAML of metadata.yaml's list) and ``topic_type_hash``, the
    ``rosbag2`` metadata record that MCAPStorage::read_metadata reads."""
    path = tmp_path / "episode"
    _write_episode(path)
    info = bag.bag_info(path)
    by_topic = {e["topic_metadata"]["name"]: e["topic_metadata"]
                for e in info["topics_with_message_count"]}
    with open(path / "episode_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 4
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            meta = by_topic[channel.topic]
            assert channel.message_encoding == "cdr" and schema.name == meta["type"]
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert yaml.safe_load(channel.metadata["offered_qos_profiles"]) == \
                meta["offered_qos_profiles"]
            assert channel.metadata["topic_type_hash"] == meta["type_description_hash"]
            assert schema.data.decode() == bag.message_definition(meta["type"])
        # an independent decoder parses our schema text and decodes the rclpy CDR bytes
        decoded = {ch.topic: m for _, ch, _, m in reader.iter_decoded_messages()}
        (record,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert decoded["/torques"].effort_nm == [1.5]
    assert decoded["/gravity_ramp"].f_g_estimate_n == 2.5
    assert decoded["/joint_states"].name == ["a", "b"]
    assert list(decoded["/sdf_grid"].data) == list(range(64))
    serialized = yaml.safe_load(record.metadata["serialized_metadata"])
    assert serialized == info


def test_bag_info_command(tmp_path, capsys):
    path = tmp_path / "episode"
    _write_episode(path)
    assert tmd_torque_main(["bag", "info", str(path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["version"] == 9 and out["messages"] == 4
    grid = next(t for t in out["topics"] if t["name"] == "/sdf_grid")
    assert grid["offered_qos"] == [{"reliability": "reliable", "durability": "transient_local",
                                    "depth": 1}]


def test_failed_write_leaves_no_bag(tmp_path):
    path = tmp_path / "crash"
    with pytest.raises(RuntimeError):
        with bag.BagWriter(path) as w:
            w.write("/torques", JointTorques(), 1)
            assert (tmp_path / "crash.part").is_dir() and not path.exists()
            raise RuntimeError("crash mid-episode")
    assert not path.exists() and not (tmp_path / "crash.part").exists()


def test_topic_type_is_fixed(tmp_path):
    with bag.BagWriter(tmp_path / "t") as w:
        w.write("/x", JointTorques(), 1)
        with pytest.raises(bag.BagError):
            w.write("/x", JointState(), 2)
        with pytest.raises(bag.BagError):
            w.add_topic("/x", "tmd_torque_msgs/msg/JointTorques")


def test_refuses_to_overwrite(tmp_path):
    _write_episode(tmp_path / "episode")
    with pytest.raises(bag.BagError, match="exists"):
        bag.BagWriter(tmp_path / "episode")
    (tmp_path / "crashed.part").mkdir()  # an interrupted recording is not thrown away
    with pytest.raises(bag.BagError, match="bag recover"):
        bag.BagWriter(tmp_path / "crashed")
    with pytest.raises(bag.BagError, match="directory"):
        bag.BagWriter(tmp_path / "episode2.mcap")
    with pytest.raises(FileNotFoundError):
        bag.BagWriter(tmp_path / "no_dir" / "x")


def test_missing_and_corrupt_bags(tmp_path):
    with pytest.raises(FileNotFoundError):
        list(bag.read_bag(tmp_path / "nope"))
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    with pytest.raises(bag.BagError):
        list(bag.read_bag(junk))
    good = tmp_path / "good"
    _write_episode(good)
    # a recording in progress or crashed: no metadata.yaml
    w = bag.BagWriter(tmp_path / "running")
    w.write("/torques", JointTorques(), 1)
    w.flush()
    with pytest.raises(bag.BagError, match="bag recover"):
        list(bag.read_bag(w.part))
    w.close()
    # a storage file cut short under a complete metadata.yaml
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "metadata.yaml").write_text((good / "metadata.yaml").read_text())
    (cut / "good_0.mcap").write_bytes((good / "good_0.mcap").read_bytes()[:-40])
    with pytest.raises(bag.BagError):
        list(bag.read_bag(cut))
    bad_meta = tmp_path / "bad_meta"
    bad_meta.mkdir()
    (bad_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(bag.BagError):
        list(bag.read_bag(bad_meta))
    with pytest.raises(bag.BagError):
        bag.bag_info(bad_meta)


def _legacy_single_file(path, messages, finish=True):
    """A bag as earlier versions of tmd_torque wrote it: one MCAP file (profile ros2, ros2msg
    schemas, channels without QoS metadata, zstd chunks, a ``scenario`` metadata record)."""
    f = open(path, "wb")
    w = McapFileWriter(f, compression=CompressionType.ZSTD)
    w.start(profile="ros2", library="tmd_torque")
    schemas, channels = {}, {}
    for t, (topic, msg) in enumerate(messages):
        type_name = bag.type_name_of(msg)
        if type_name not in schemas:
            schemas[type_name] = w.register_schema(
                type_name, "ros2msg", bag.message_definition(type_name).encode())
        if topic not in channels:
            channels[topic] = w.register_channel(topic, "cdr", schemas[type_name])
        w.add_message(channels[topic], log_time=10 + t, data=serialize_message(msg),
                      publish_time=10 + t, sequence=t + 1)
    w.add_metadata("scenario", {"object_spec": "box:0.05,0.05,0.1"})
    if finish:
        w.finish()
    else:
        w.flush()
    f.close()


def test_reads_and_recovers_the_single_file_bags_of_earlier_versions(tmp_path):
    msgs = [("/hand_position_controller/commands", Float64MultiArray(data=[0.5] * 12)),
            ("/torques", JointTorques(effort_nm=[2.0]))]
    old = tmp_path / "old.mcap"
    _legacy_single_file(old, msgs)
    back = list(bag.read_bag(old))
    assert [m.topic for m in back] == [t for t, _ in msgs]
    assert list(back[0].msg.data) == [0.5] * 12
    crashed = tmp_path / "old2.mcap.part"
    _legacy_single_file(crashed, msgs, finish=False)
    with pytest.raises(bag.BagError, match="bag recover"):
        list(bag.read_bag(crashed))
    rep = bag.recover_bag(crashed)
    assert rep.output == tmp_path / "old2" and rep.messages == 2 and rep.metadata == 1
    assert [m.msg.effort_nm[0] for m in bag.read_bag(rep.output, topics=["/torques"])] == [2.0]
    assert bag.read_custom_data(rep.output) == {"scenario.object_spec": "box:0.05,0.05,0.1"}


def test_type_names():
    assert bag.type_name_of(JointState()) == "sensor_msgs/msg/JointState"
    assert bag.message_class("tmd_torque_msgs/msg/SdfGrid") is SdfGrid
    with pytest.raises(bag.BagError):
        bag.message_class("tmd_torque_msgs/srv/PredictTorques")
    with pytest.raises(bag.BagError):
        bag.message_class("nope_msgs/msg/Nope")
    with pytest.raises(bag.BagError):
        bag.message_definition("nope_msgs/msg/Nope")


def test_replay_refuses_bags_without_an_episode(tmp_path):
    from tmd_torque.ros.replay import load_episode

    path = tmp_path / "no_cmds"
    with bag.BagWriter(path) as w:
        w.write("/torques", JointTorques(), 1)
    with pytest.raises(bag.BagError, match="nothing to replay"):
        load_episode(str(path))
    path = tmp_path / "no_scenario"
    with bag.BagWriter(path) as w:
        w.write("/hand_position_controller/commands", Float64MultiArray(data=[0.0] * 12), 1)
    with pytest.raises(bag.BagError, match="scenario is unknown"):
        load_episode(str(path))
