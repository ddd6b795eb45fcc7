"""Output paths of the command line: checked before any work, never overwritten unless ``--overwrite``.

One rule for every subcommand that writes (CSV, plots, reports, bags): the folder that will hold the
output must exist and be writable (probed by creating and removing a file in it, so a read-only
mount is found even when running as root); a file output must not be a folder; an existing output
is refused unless ``overwrite`` is given. Each failure raises :class:`OutputError` (a
:class:`~gyrocompass_sim.core.params.ParameterError`: exit status 2 and one line naming the flag and
the path).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterable
from pathlib import Path

from .core.params import ParameterError

STDOUT = "-"
"""The path that means standard output (CSV outputs)."""


class OutputError(ParameterError):
    """An output path that cannot or may not be written; one line naming the flag and the path."""


def _probe_folder(flag: str, path: str, folder: Path) -> None:
    """Raise :class:`OutputError` unless ``folder`` exists, is a folder and accepts a new file."""
    if not folder.exists():
        raise OutputError(f"{flag} {path}: the folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise OutputError(f"{flag} {path}: {str(folder)!r} is not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".gyrocompass_probe_"):
            pass
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise OutputError(f"{flag} {path}: cannot write in {str(folder)!r} ({reason})") from None


def check_file(flag: str, path: str | os.PathLike[str] | None, overwrite: bool) -> Path | None:
    """The file output of ``flag``, checked (None for no output or ``-``, standard output)."""
    if path is None or str(path) == STDOUT:
        return None
    text = str(path)
    if not text.strip():
        raise OutputError(f"{flag} {text!r}: empty path")
    target = Path(text)
    if target.is_dir():
        raise OutputError(f"{flag} {text}: is a folder, expected a file")
    _probe_folder(flag, text, target.parent)
    if os.path.lexists(target) and not overwrite:
        raise OutputError(f"{flag} {text}: exists already (pass --overwrite to replace it)")
    return target


def check_folder(flag: str, path: str | os.PathLike[str], overwrite: bool) -> Path:
    """A folder output (a report) that will be created or, with ``overwrite``, written into."""
    text = str(path)
    if not text.strip():
        raise OutputError(f"{flag} {text!r}: empty path")
    target = Path(text)
    if os.path.lexists(target) and not target.is_dir():
        raise OutputError(f"{flag} {text}: is a file, expected a folder")
    if target.is_dir():
        if not overwrite:
            raise OutputError(f"{flag} {text}: exists already (pass --overwrite to write into it)")
        _probe_folder(flag, text, target)
        return target
    _probe_folder(flag, text, target.parent)
    return target


BAG_FILES = ("metadata.yaml",)


def check_bag(flag: str, path: str | os.PathLike[str], overwrite: bool) -> Path:
    """A bag folder output: created new; with ``overwrite`` an existing *bag* is removed first.

    Only a folder holding nothing but ``metadata.yaml`` and ``.mcap`` files is removed; anything else at
    the path is refused even with ``overwrite`` (it is not a bag this tool would replace).
    """
    text = str(path)
    if not text.strip():
        raise OutputError(f"{flag} {text!r}: empty path")
    target = Path(text)
    if os.path.lexists(target):
        if not overwrite:
            raise OutputError(f"{flag} {text}: exists already (pass --overwrite to replace the bag)")
        if target.is_symlink() or not target.is_dir() or not _is_bag_folder(target.iterdir()):
            raise OutputError(
                f"{flag} {text}: exists and is not a bag folder (only metadata.yaml and .mcap files); "
                "not removing it, even with --overwrite"
            )
        _probe_folder(flag, text, target.parent)
        return target
    _probe_folder(flag, text, target.parent)
    return target


def _is_bag_folder(entries: Iterable[Path]) -> bool:
    return all(e.is_file() and (e.name in BAG_FILES or e.suffix == ".mcap") for e in entries)


def remove_bag(path: Path) -> None:
    """Remove a bag folder accepted by :func:`check_bag` with ``overwrite`` (no-op if absent)."""
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)


def check_distinct(*outputs: tuple[str, Path | None]) -> None:
    """Refuse two flags that name the same output file."""
    seen: dict[Path, str] = {}
    for flag, path in outputs:
        if path is None:
            continue
        key = path.resolve()
        if key in seen:
            raise OutputError(f"{flag} {path}: the same file as {seen[key]}")
        seen[key] = flag
