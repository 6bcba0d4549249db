"""Crash-safe recording (issue 12): the recorder is killed for real (kill -9) in the middle of an
episode; what it flushed is recovered (``tmd-torque bag recover``) into a rosbag2 bag that rosbags'
reader, mcap's standard reader with mcap_ros2's decoder, and ``replay`` read, with the recorded
QoS (the latched scenario stays latched) and the scenario notes."""

import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped  # noqa: E402
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags import rosbag2  # noqa: E402
from rosbags.interfaces import QosDurability  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from tmd_torque.cli import main as tmd_torque_main  # noqa: E402
from tmd_torque.grasps.format import load_grasps  # noqa: E402
from tmd_torque.ros import bag, replay  # noqa: E402
from tmd_torque.ros import conversions as conv  # noqa: E402
from tmd_torque.ros.bringup import executable_path  # noqa: E402
from tmd_torque.ros.recorder_node import QOS_BY_ROLE  # noqa: E402
from tmd_torque_msgs.msg import JointTorques  # noqa: E402

GRASPS_BOX = Path(__file__).parent / "data" / "grasps_box.json"
TOPICS = "[torques, hand_position_controller/commands, sim_bridge/scenario, object_pose, " \
         "hand_pose_world]"
N = 30


def _wait(cond, timeout_s=30.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not cond():
        time.sleep(0.05)
    return cond()


def _record_and_kill(ros, out):
    proc = subprocess.Popen([executable_path("recorder"), "--ros-args", "-p", f"output:={out}",
                             "-p", f"topics:={TOPICS}", "-p", "flush_period_s:=0.5",
                             "-p", "scenario.note:=killed on purpose"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = ros.create_node("crash_feeder")
    try:
        pubs = {
            "tau": node.create_publisher(JointTorques, "torques", QOS_BY_ROLE["reliable"]),
            "cmd": node.create_publisher(Float64MultiArray, "hand_position_controller/commands",
                                         QOS_BY_ROLE["reliable"]),
            "sc": node.create_publisher(String, "sim_bridge/scenario", QOS_BY_ROLE["latched"]),
            "obj": node.create_publisher(PoseStamped, "object_pose", QOS_BY_ROLE["sensor"]),
            "hand": node.create_publisher(PoseStamped, "hand_pose_world", QOS_BY_ROLE["sensor"]),
        }
        assert _wait(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())), \
            "recorder did not subscribe"
        time.sleep(1.0)  # let the recorder's side finish discovery (see test_ros_recorder)
        grasp = load_grasps(GRASPS_BOX)[0]
        pubs["sc"].publish(String(data=json.dumps({
            "object": grasp.object_spec, "object_spec": grasp.object_spec, "mass_kg": 0.0,
            "seed": 0, "grasp": grasp.to_dict()})))
        time.sleep(0.1)
        for i in range(N):
            stamp = node.get_clock().now().to_msg()
            tau = JointTorques(joint_names=["f1_j1"], effort_nm=[float(i)])
            tau.header.stamp = stamp
            pubs["tau"].publish(tau)
            pubs["cmd"].publish(Float64MultiArray(data=[float(v) for v in grasp.q_rad]))
            for key, z in (("obj", 0.05), ("hand", 0.1)):
                pubs[key].publish(conv.make_pose_stamped([0.0, 0.0, z], [0, 0, 0, 1.0],
                                                         frame_id="world", stamp=stamp))
            time.sleep(0.02)
        time.sleep(2.0)  # four flush periods: everything above is on disk
        assert proc.poll() is None, proc.stdout.read()
        proc.kill()  # kill -9: no close(), no footer, no rename
        proc.wait(10)
    finally:
        node.destroy_node()
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_killed_recorder_is_recovered_and_replayed(ros, tmp_path, capsys):
    out = tmp_path / "episode"
    part = tmp_path / "episode.part"
    _record_and_kill(ros, out)
    assert not out.exists() and part.is_dir()
    assert not (part / "metadata.yaml").exists()  # it does not look complete
    assert (part / "episode_0.mcap").stat().st_size > 1000
    with pytest.raises(bag.BagError, match="bag recover"):  # says what to do
        list(bag.read_bag(part))

    assert tmd_torque_main(["bag", "recover", str(part)]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["output"] == str(out) and (out / "metadata.yaml").is_file()
    assert part.is_dir()  # kept
    assert bag.read_custom_data(out)["scenario.note"] == "killed on purpose"
    topics = {e["topic_metadata"]["name"]: e
              for e in bag.bag_info(out)["topics_with_message_count"]}
    (sc_qos,) = topics["/sim_bridge/scenario"]["topic_metadata"]["offered_qos_profiles"]
    assert sc_qos["durability"] == "transient_local"
    assert topics["/torques"]["message_count"] == N

    # rosbags' reader (metadata.yaml, storage indexes)
    with rosbag2.Reader(out) as reader:
        assert reader.message_count == report["messages"]
        assert {c.topic for c in reader.connections} == set(topics)

    # mcap's standard (seeking) reader with mcap_ros2's independent decoder
    counts: dict[str, int] = {}
    with open(out / "episode_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/torques":
                assert decoded.effort_nm[0] == counts["/torques"] - 1  # in order
    assert counts["/torques"] == N and counts["/hand_position_controller/commands"] == N
    assert counts["/sim_bridge/scenario"] == 1
    assert report["messages"] == sum(counts.values())

    episode = replay.load_episode(str(out))
    assert sum(1 for e in episode.events if e[1] == replay.CMD_TOPIC) == N
    proc = subprocess.run([executable_path("replay"), str(out), "--out",
                           str(tmp_path / "replayed.json")], capture_output=True, text=True,
                          timeout=300)
    # it ran: 0 or 1 is the comparison's verdict (lifted or not), 2 a rejected bag
    assert proc.returncode in (0, 1), proc.stdout + proc.stderr
    result = json.loads((tmp_path / "replayed.json").read_text())
    assert result["set_points"] == N


def test_recover_every_truncation_of_a_flushed_bag(tmp_path):
    """Cut a recording at many offsets: recovery never fails, never invents a message, and
    keeps everything that was flushed before the cut."""
    w = bag.BagWriter(tmp_path / "ep")
    storage = w.part / w.storage_file
    flushed_sizes = []
    for i in range(40):
        w.write("/torques", JointTorques(joint_names=["f1_j1"], effort_nm=[float(i)]), i + 1)
        if i % 10 == 9:
            w.flush()
            flushed_sizes.append((os.path.getsize(storage), i + 1))
    full = storage.read_bytes()
    _crash(w)
    src = tmp_path / "cut.part"
    src.mkdir()
    previous = 0
    for cut in range(0, len(full) + 1, max(1, len(full) // 60)):
        (src / "cut_0.mcap").write_bytes(full[:cut])
        dst = tmp_path / f"r{cut}"
        if cut < 8:
            with pytest.raises(bag.BagError):
                bag.recover_bag(src, dst)
            assert not dst.exists()
            continue
        rep = bag.recover_bag(src, dst)
        msgs = [m.msg.effort_nm[0] for m in bag.read_bag(dst)]
        assert msgs == [float(i) for i in range(len(msgs))] and rep.messages == len(msgs)
        must = max([n for size, n in flushed_sizes if size <= cut], default=0)
        assert len(msgs) >= must and len(msgs) >= previous
        previous = len(msgs)
    assert previous == 40 and np.isfinite(previous)


def test_recovered_bag_reads_with_rosbags(tmp_path):
    """rosbags (a rosbag2 reader independent of mcap's) reads the recovered bag; the QoS and the
    custom data set before the crash survive it, an unflushed message does not."""
    w = bag.BagWriter(tmp_path / "ep")
    w.add_topic("/torques", "tmd_torque_msgs/msg/JointTorques", [QOS_BY_ROLE["latched"]])
    w.set_custom_data({"scenario.seed": "7"})
    for i in range(7):
        w.write("/torques", JointTorques(joint_names=["f1_j1"], effort_nm=[float(i)]), i + 1)
    w.flush()
    w.write("/torques", JointTorques(joint_names=["f1_j1"], effort_nm=[99.0]), 100)  # unflushed
    _crash(w)
    with pytest.raises(bag.BagError, match="bag recover"):
        bag.BagWriter(tmp_path / "ep")  # the crashed recording is not overwritten
    rep = bag.recover_bag(tmp_path / "ep.part")
    assert rep.output == tmp_path / "ep" and rep.messages == 7 and rep.truncated
    with rosbag2.Reader(rep.output) as reader:
        (conn,) = reader.connections
        assert conn.topic == "/torques" and reader.message_count == 7
        assert conn.ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
        assert conn.digest == bag.type_description_hash("tmd_torque_msgs/msg/JointTorques")
        stamps = [t for _, t, _ in reader.messages()]
    assert stamps == list(range(1, 8))
    assert bag.read_custom_data(rep.output) == {"scenario.seed": "7"}
    with pytest.raises(bag.BagError, match="exists"):
        bag.recover_bag(tmp_path / "ep.part")  # never over a bag


def _crash(w: bag.BagWriter) -> None:
    """What kill -9 leaves: the storage file closed as it is (no summary, footer, metadata.yaml,
    rename)."""
    w._writer.storage.bio.close()
