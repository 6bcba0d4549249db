"""``tmd-torque bag ...``: episode bags (rosbag2 directories, MCAP storage; ``tmd_torque.ros.bag``).

``tmd-torque bag info BAG``: what ``ros2 bag info`` shows (rosbag2 is not on PyPI): one JSON
object with the storage, duration, message count, the custom data and, per topic, its type,
message count and offered QoS (reliability, durability, depth of each profile).

``tmd-torque bag recover SRC [-o OUT]``: after a crash of the recorder (kill -9, power loss) its
``<output>.part/`` has every message up to the last flush but no MCAP footer and no
``metadata.yaml``; this copies them into a finished bag (default: ``episode.part`` ->
``episode``; the single file ``episode.mcap.part`` of earlier versions -> ``episode``; else
``<name>.recovered``) that rosbag2, rosbags and ``replay`` read. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json


def _cmd_info(args: argparse.Namespace) -> int:
    from tmd_torque.ros.bag import bag_info

    info = bag_info(args.bag)
    topics = []
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        topics.append({
            "name": meta["name"], "type": meta["type"], "messages": entry["message_count"],
            "offered_qos": [{k: q[k] for k in ("reliability", "durability", "depth")}
                            for q in meta["offered_qos_profiles"] or []]})
    print(json.dumps({
        "version": info["version"], "storage": info["storage_identifier"],
        "files": info["relative_file_paths"], "messages": info["message_count"],
        "duration_s": info["duration"]["nanoseconds"] * 1e-9,
        "custom_data": info.get("custom_data") or {}, "topics": topics}, indent=2))
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    from tmd_torque.ros.bag import recover_bag

    report = recover_bag(args.src, args.output or None)
    print(json.dumps({"output": str(report.output), "messages": report.messages,
                      "channels": report.channels, "metadata": report.metadata,
                      "truncated": report.truncated, "reason": report.reason}))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``bag info`` and ``bag recover`` on the top-level subparsers."""
    p = subparsers.add_parser("bag", help="episode bags (rosbag2): info, recover a crashed "
                                          "recording")
    sub = p.add_subparsers(dest="bag_command", required=True)
    i = sub.add_parser("info", help="topics, counts and offered QoS of a bag (JSON)")
    i.add_argument("bag", help="the bag directory")
    i.set_defaults(func=_cmd_info)
    r = sub.add_parser("recover", help="copy the complete records of a crashed recording "
                                       "into a finished bag")
    r.add_argument("src", help="the crashed recording (e.g. episode.part/)")
    r.add_argument("-o", "--output", default="", help="bag directory to write (default: see "
                                                      "above)")
    r.set_defaults(func=_cmd_recover)
    return p
