"""``--help`` of the node executables: the parameters (name, default, range, meaning), then exit 0.

There is no ``ros2 param describe`` in a venv with the PyPI wheels, so each node prints its own table.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Sequence

HELP_FLAGS = ("-h", "--help")


def wants_help(argv: Sequence[str] | None) -> bool:
    """True when ``-h``/``--help`` comes before any ``--ros-args`` in ``argv`` (default: sys.argv)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if "--ros-args" in args:
        args = args[: args.index("--ros-args")]
    return any(a in HELP_FLAGS for a in args)


def help_text(node: str, summary: str, rows: Iterable[tuple[str, object, str, str]]) -> str:
    """The usage line, the summary and one line per parameter: name, default, allowed range, meaning."""
    lines = [
        f"usage: {node} [--help] [--ros-args -p NAME:=VALUE ... --params-file FILE -r FROM:=TO ...]",
        "",
        summary,
        "",
        "parameters (name, default, allowed, meaning):",
    ]
    for name, default, allowed, meaning in rows:
        lines.append(f"  {name} = {default!r}  {allowed}")
        lines.append(f"      {meaning}")
    return "\n".join(lines) + "\n"
