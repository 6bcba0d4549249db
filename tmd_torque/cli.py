"""The ``tmd-torque`` command line: one entry point, one subcommand family per subsystem.

Each subsystem's ``cli`` module registers its subcommands with ``add_parser(subparsers)`` and sets
``func(args) -> int`` as the handler.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

#: Subsystem command modules, in the order they appear in ``--help``.
SUBSYSTEMS = (
    "tmd_torque.hand.cli",
    "tmd_torque.grasps.cli",
    "tmd_torque.optimizer.cli",
    "tmd_torque.sim.cli",
    "tmd_torque.data.cli",
    "tmd_torque.network.cli",
    "tmd_torque.ros.bag_cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tmd-torque", description="tmd_torque: grasp torque optimisation, simulation, tools")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    for module_name in SUBSYSTEMS:
        importlib.import_module(module_name).add_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"tmd-torque: error: {err}", file=sys.stderr)
        return 2
    except Exception as err:  # any other failure: one line, non-zero exit (-v: the traceback)
        if args.verbose:
            raise
        print(f"tmd-torque: error: {type(err).__name__}: {err}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
