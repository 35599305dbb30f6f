"""The ``odolib`` command line: ``odolib eval ...`` (trajectory evaluation), ``odolib data ...``
(the simulator's named sequences), ``odolib lidar ...`` (a cached LiDAR odometry run). Each
subcommand lives next to the code it drives."""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="odolib", description="Tools of the odometry course.")
    sub = parser.add_subparsers(dest="command", required=True)
    from .evaluation import add_eval_command
    from .lidar_odometry import add_lidar_command
    from .sim.cli import add_data_command

    add_eval_command(sub)
    add_data_command(sub)
    add_lidar_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"odolib {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
