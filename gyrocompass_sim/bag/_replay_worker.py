"""The sensor process of a two-process replay (:func:`gyrocompass_sim.bag.replay.replay` with
``processes=2``): ``python -m gyrocompass_sim.bag._replay_worker``, pickled frames on stdin and stdout."""

from __future__ import annotations

import sys

from .replay import serve


def main() -> None:
    """Serve one replay on stdin/stdout; anything printed goes to stderr (stdout is the channel)."""
    replies = sys.stdout.buffer
    sys.stdout = sys.stderr
    serve(sys.stdin.buffer, replies)


if __name__ == "__main__":
    main()
