"""MCAP bags in the rosbag2 layout: round trip, schemas checked by an independent CDR decoder
(mcap_ros2's own, which parses our schema text), atomic writes and corrupt files."""

import numpy as np
import pytest

pytest.importorskip("rclpy")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from tmd_torque.ros import bag  # noqa: E402
from tmd_torque_msgs.msg import GravityRamp, JointTorques, SdfGrid  # noqa: E402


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


def test_schema_text_has_the_rosbag2_layout():
    text = bag.message_definition("tmd_torque_msgs/msg/JointTorques")
    assert text.startswith("# Joint torques")
    assert "=" * 80 + "\nMSG: std_msgs/msg/Header\n" in text
    assert "MSG: builtin_interfaces/msg/Time" in text  # Header's own dependency
    assert text.count("MSG: std_msgs/msg/Header") == 1


def test_round_trip_and_independent_decoder(tmp_path):
    path = tmp_path / "episode.mcap"
    with bag.BagWriter(path) as w:
        for i, (topic, msg) in enumerate(_messages()):
            w.write(topic, msg, 1_000 + i)
        w.add_metadata("scenario", {"object_spec": "box:0.05,0.05,0.1", "seed": 3})
    back = list(bag.read_bag(path))
    assert [m.topic for m in back] == [t for t, _ in _messages()]
    assert back[0].msg.name == ["a", "b"] and list(back[0].msg.position) == [0.1, 0.2]
    assert back[1].msg.predictor == "baseline_scaled"
    np.testing.assert_array_equal(np.asarray(back[2].msg.data), np.arange(64))
    assert bag.read_metadata(path)["scenario"] == {"object_spec": "box:0.05,0.05,0.1",
                                                   "seed": "3"}
    # an independent decoder parses our schema text and decodes the rclpy CDR bytes
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = {ch.topic: m for _, ch, _, m in reader.iter_decoded_messages()}
    assert decoded["/torques"].effort_nm == [1.5]
    assert decoded["/gravity_ramp"].f_g_estimate_n == 2.5
    assert decoded["/joint_states"].name == ["a", "b"]
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == 4
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}


def test_failed_write_leaves_no_bag(tmp_path):
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError):
        with bag.BagWriter(path) as w:
            w.write("/torques", JointTorques(), 1)
            raise RuntimeError("crash mid-episode")
    assert not path.exists() and not (tmp_path / "crash.mcap.part").exists()


def test_topic_type_is_fixed(tmp_path):
    with bag.BagWriter(tmp_path / "t.mcap") as w:
        w.write("/x", JointTorques(), 1)
        with pytest.raises(bag.BagError):
            w.write("/x", JointState(), 2)


def test_missing_and_corrupt_bags(tmp_path):
    with pytest.raises(FileNotFoundError):
        list(bag.read_bag(tmp_path / "nope.mcap"))
    with pytest.raises(FileNotFoundError):
        bag.BagWriter(tmp_path / "no_dir" / "x.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 100)
    with pytest.raises(bag.BagError):
        list(bag.read_bag(junk))
    good = tmp_path / "good.mcap"
    with bag.BagWriter(good) as w:
        w.write("/torques", JointTorques(), 1)
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(good.read_bytes()[:-40])
    with pytest.raises(bag.BagError):
        list(bag.read_bag(truncated))


def test_type_names():
    assert bag.type_name_of(JointState()) == "sensor_msgs/msg/JointState"
    assert bag.message_class("tmd_torque_msgs/msg/SdfGrid") is SdfGrid
    with pytest.raises(bag.BagError):
        bag.message_class("tmd_torque_msgs/srv/PredictTorques")
    with pytest.raises(bag.BagError):
        bag.message_class("nope_msgs/msg/Nope")


def test_replay_refuses_bags_without_an_episode(tmp_path):
    from tmd_torque.ros.replay import load_episode

    path = tmp_path / "no_cmds.mcap"
    with bag.BagWriter(path) as w:
        w.write("/torques", JointTorques(), 1)
    with pytest.raises(bag.BagError, match="nothing to replay"):
        load_episode(str(path))
    from std_msgs.msg import Float64MultiArray

    path = tmp_path / "no_scenario.mcap"
    with bag.BagWriter(path) as w:
        w.write("/hand_position_controller/commands", Float64MultiArray(data=[0.0] * 12), 1)
    with pytest.raises(bag.BagError, match="scenario is unknown"):
        load_episode(str(path))
