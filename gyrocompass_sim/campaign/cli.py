"""``gyrocompass-sim sweep SPEC.yaml --output DIR [--scheduler ADDRESS] [--workers N] [--resume]``.

Nothing heavy is imported here: dask, pandas and pyarrow load only when a sweep runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..progress import Progress


def cmd_sweep(args: argparse.Namespace) -> int:
    """Validate the SPEC and the output directory (exit 2 before any work), then run the sweep."""
    from .run import check_scheduler, execute, prepare_output
    from .spec import SpecError, load_spec

    spec = load_spec(args.spec)
    if args.chunk_trajectories is not None:
        if args.chunk_trajectories < 1:
            raise SpecError(f"--chunk-trajectories = {args.chunk_trajectories} is not a positive integer")
        from dataclasses import replace

        spec = replace(spec, chunk_trajectories=args.chunk_trajectories)
    if args.workers is not None and args.workers < 1:
        raise SpecError(f"--workers = {args.workers} is not a positive integer")
    if args.resume and args.overwrite:
        raise SpecError("--resume and --overwrite exclude each other")
    if args.scheduler not in (None, "synchronous"):
        check_scheduler(args.scheduler)
    output = Path(args.output)
    prepare_output(output, spec, args.resume, args.overwrite)
    with Progress("sweep", sys.stderr) as progress:
        outcome = execute(
            spec,
            output,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            progress=progress.update,
        )
    if outcome.failed_tasks:
        print(
            f"gyrocompass-sim sweep: {len(outcome.failed_tasks)} chunk(s) failed; rerun with --resume",
            file=sys.stderr,
        )
        return 1
    return 0


def add_subcommands(sub: argparse._SubParsersAction) -> None:
    """Register ``sweep``."""
    p = sub.add_parser("sweep", help="run a sweep / Monte Carlo campaign from a YAML SPEC (dask)")
    p.add_argument("spec", help="SPEC file (YAML), see config/sweeps/")
    p.add_argument("--output", required=True, help="output directory (results.parquet, summary.json, ...)")
    p.add_argument(
        "--scheduler",
        default=None,
        help="dask scheduler tcp://host:port (default: a LocalCluster); 'synchronous': in-process",
    )
    p.add_argument(
        "--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)"
    )
    p.add_argument("--resume", action="store_true", help="recompute only the chunks missing in --output")
    p.add_argument("--overwrite", action="store_true", help="replace an existing non-empty --output")
    p.add_argument(
        "--chunk-trajectories",
        type=int,
        default=None,
        help="trajectories per task (default: the SPEC's or 4096)",
    )
    p.set_defaults(func=cmd_sweep)
