"""Command line: ``gyrocompass-sim theory|simulate|montecarlo|...`` (a thin front over the core).

Angles in degrees on the command line, SI elsewhere. Bad input exits with status 2 and one line
naming the input.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .core.params import ParameterError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="gyrocompass-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    from . import cli_core

    cli_core.add_subcommands(sub)
    try:  # bag record/play/replay/compare live in their own module
        from .bag import commands as bag_commands
    except ImportError:  # pragma: no cover - module not present
        bag_commands = None
    if bag_commands is not None:
        bag_commands.add_subcommands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gyrocompass-sim`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as error:
        print(f"gyrocompass-sim {args.command}: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
