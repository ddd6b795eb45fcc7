"""Command line: ``gyrocompass-sim theory|simulate|montecarlo|...`` (a thin front over the core).

Angles in degrees on the command line, SI elsewhere. Bad input exits with status 2 and one line
naming the input.
"""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from .core.params import ParameterError

CORE_COMMANDS = ("theory", "simulate", "montecarlo", "sweep")
"""Subcommands that need neither ROS nor the bag modules (their parser skips importing those)."""

_NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)


class OneLineParser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2), and ``-1e-5``, ``-inf`` taken as numbers, not options."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE_NUMBER

    def error(self, message: str) -> NoReturn:
        """Print ``prog: error: message (see --help)`` on one line and exit with status 2."""
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser(*, bag_commands: bool = True) -> argparse.ArgumentParser:
    """The argument parser with every subcommand (``bag_commands=False``: the core ones only)."""
    parser = OneLineParser(prog="gyrocompass-sim", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    from . import cli_core

    cli_core.add_subcommands(sub)
    from .campaign import cli as campaign_cli

    campaign_cli.add_subcommands(sub)
    # Bag commands need the ROS message packages; without them the core commands still work.
    for module in ("commands", "offline_commands", "voyage_commands") if bag_commands else ():
        try:
            bag_module = importlib.import_module(f".bag.{module}", __package__)
        except ImportError:  # pragma: no cover - ROS wheels not installed
            continue
        bag_module.add_subcommands(sub)
    for subparser in sub.choices.values():  # every --help shows the defaults
        subparser.formatter_class = argparse.ArgumentDefaultsHelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``gyrocompass-sim`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    # A core subcommand does not pay for importing the bag/ROS modules (start-up time).
    parser = build_parser(bag_commands=not (argv and argv[0] in CORE_COMMANDS))
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ParameterError as error:
        print(f"gyrocompass-sim {args.command}: error: {error}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # stdout closed early (``| head``): not an error of the command
        sys.stderr.close()
        return 141
    except OSError as error:  # a write that failed after the checks (disk full, removed folder)
        where = f"{error.filename}: " if error.filename else ""
        print(f"gyrocompass-sim {args.command}: error: {where}{error.strerror or error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
