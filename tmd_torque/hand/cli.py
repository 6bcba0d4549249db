"""``tmd-torque hand ...``: export the hand model.

``tmd-torque hand export --format urdf|mjcf -o FILE [--fixed-base] [--kp 5.0] [--kd 0.3]
[--frame-prefix left/]`` writes the URDF (Pinocchio / ROS; link names after ``--frame-prefix``)
or the standalone MJCF (MuJoCo) of ``default_hand()``, atomically (temporary file in the target
folder, then ``os.replace``).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from tmd_torque.atomic import atomic_write_text
from tmd_torque.hand.description import default_hand

LOG = logging.getLogger(__name__)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (``tmd_torque.atomic``); the folder must exist and
    ``path`` must not be a directory (ValueError)."""
    if Path(path).is_dir():
        raise ValueError(f"{path} is a directory: give a file name, e.g. {Path(path) / 'hand.xml'}")
    if not Path(path).parent.is_dir():
        raise FileNotFoundError(f"output folder {Path(path).parent} does not exist")
    atomic_write_text(path, text)


def export_model(fmt: str, *, fixed_base: bool = False, kp: float = 5.0, kd: float = 0.3,
                 frame_prefix: str = "") -> str:
    """The model text of ``default_hand()`` in format ``urdf`` (links named after
    ``frame_prefix``) or ``mjcf``."""
    hand = default_hand()
    if fmt == "urdf":
        from tmd_torque.hand.urdf import hand_urdf

        return hand_urdf(hand, frame_prefix=frame_prefix)
    if frame_prefix:
        raise ValueError("--frame-prefix applies to the URDF only")
    if fmt == "mjcf":
        from tmd_torque.hand.mjcf import hand_mjcf

        return hand_mjcf(hand, mocap_base=not fixed_base, kp=kp, kd=kd)
    raise ValueError(f"unknown format {fmt!r} (use urdf or mjcf)")


def _cmd_export(args: argparse.Namespace) -> int:
    text = export_model(args.format, fixed_base=args.fixed_base, kp=args.kp, kd=args.kd,
                        frame_prefix=args.frame_prefix)
    write_text_atomic(Path(args.output), text)
    LOG.info("wrote %s hand model to %s (%d bytes)", args.format, args.output, len(text))
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``hand`` and its subcommands on the top-level ``subparsers``."""
    hand = subparsers.add_parser("hand", help="the hand model (description, URDF, MJCF)")
    sub = hand.add_subparsers(dest="hand_command", required=True)
    exp = sub.add_parser("export", help="write the hand's URDF or MJCF")
    exp.add_argument("--format", choices=("urdf", "mjcf"), required=True)
    exp.add_argument("-o", "--output", required=True, help="output file")
    exp.add_argument("--fixed-base", action="store_true",
                     help="MJCF: palm fixed in the world instead of a mocap body")
    exp.add_argument("--kp", type=float, default=5.0, help="MJCF joint stiffness, N m/rad")
    exp.add_argument("--kd", type=float, default=0.3, help="MJCF joint damping, N m s/rad")
    exp.add_argument("--frame-prefix", default="",
                     help="URDF: put this before every link name (tf frames), e.g. left/")
    exp.set_defaults(func=_cmd_export)
    return hand
