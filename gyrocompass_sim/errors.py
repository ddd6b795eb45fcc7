"""One-line error messages for the command line, the nodes and the bag tools (no dependencies)."""

from __future__ import annotations

MAX_LENGTH = 500
"""Longer messages are cut (with an ellipsis): one line stays readable."""


def one_line(error: BaseException) -> str:
    """An exception as one line: its message with newlines folded, the exception's name in front where the
    message alone says little (KeyError, TypeError, AttributeError, IndexError), or the name alone."""
    text = " ".join(str(error).split())
    if isinstance(error, (KeyError, TypeError, AttributeError, IndexError)):
        text = f"{type(error).__name__}: {text}"  # a bare 'version' says little
    text = text or type(error).__name__
    return text if len(text) <= MAX_LENGTH else text[: MAX_LENGTH - 3] + "..."
