"""``drpose-prepare <command>``: each preparation module registers one sub-command."""

from __future__ import annotations

import argparse
import importlib

from drpose.cli.user_errors import OneLineArgumentParser, reports_user_errors

# Each module exposes ``add_parser(subparsers)`` that registers its sub-command with ``func=``.
COMMANDS = ("drpose.prepare.h36m", "drpose.prepare.mpi3dhp", "drpose.prepare.check", "drpose.prepare.mocap_import")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineArgumentParser(prog="drpose-prepare", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(name).add_parser(sub)
    return parser


@reports_user_errors
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
