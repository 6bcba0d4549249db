"""``tmd-torque bag ...``: episode bags (MCAP, rosbag2 layout; ``tmd_torque.ros.bag``).

``tmd-torque bag recover FILE [-o OUT]``: after a crash of the recorder (kill -9, power loss) its
``<output>.part`` has every message up to the last flush but no footer; this copies them into a
finished MCAP file (default: ``episode.mcap.part`` -> ``episode.mcap``, else
``<name>.recovered.mcap``) that mcap's readers and ``replay`` accept. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json


def _cmd_recover(args: argparse.Namespace) -> int:
    from tmd_torque.ros.bag import recover_bag

    report = recover_bag(args.file, args.output or None)
    print(json.dumps({"output": str(report.output), "messages": report.messages,
                      "channels": report.channels, "metadata": report.metadata,
                      "truncated": report.truncated, "reason": report.reason}))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``bag recover`` on the top-level subparsers."""
    p = subparsers.add_parser("bag", help="episode bags: recover a crashed recording")
    sub = p.add_subparsers(dest="bag_command", required=True)
    r = sub.add_parser("recover", help="copy the complete records of a crashed recording "
                                       "into a finished MCAP file")
    r.add_argument("file", help="the crashed recording (e.g. episode.mcap.part)")
    r.add_argument("-o", "--output", default="", help="file to write (default: see above)")
    r.set_defaults(func=_cmd_recover)
    return p
