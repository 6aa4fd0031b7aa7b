"""The ``snakeocp`` command line.

Each sub-command lives in its own module in this package and exposes
``register(subparsers)``; :data:`COMMANDS` lists them. Conventions: ``--json``
prints exactly one JSON object on stdout in SI units (keys ending in ``_deg``
are degrees); human-readable output and progress go to stderr. Bad input exits
with status 2 and a message naming the parameter.
"""

from __future__ import annotations

import argparse
import importlib
import sys

__all__ = ["main", "COMMANDS"]

#: sub-command modules, in the order ``--help`` lists them
COMMANDS = ["simulate", "reproduce"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="snakeocp",
        description="Modelling, analysis and optimal control of underwater snake robots.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"snakeocp.cli.{name.replace('-', '_')}").register(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as err:
        print(f"snakeocp {args.command}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"snakeocp {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
