"""Planning a sweep into chunks, running the chunks (in-process or on dask.distributed), and the
outputs: chunk Parquet files written as they finish, results.parquet, variance.parquet,
summary.json, plots and report.md.

A chunk is a run of consecutive grid points with all their random-torque runs (so the variance over
the runs of a point is computed inside one task). Seeds come from the SPEC's base seed, the point's
values and the run index, never from the worker or the chunking, so the same SPEC gives the same
numbers whatever the number of workers.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..core.params import CompassParameters, ParameterError
from .spec import COMPASS_AXES, METRICS, SpecError, SweepSpec, compass_for, manoeuvre_for, point_label

CHUNK_DIR = "chunks"
VARIANCE_SAMPLES = 60


def run_seed(base_seed: int, point: dict[str, float], run: int) -> int:
    """The seed of one run: a hash of the point's values with the base seed and run index."""
    text = json.dumps(sorted((k, float(v)) for k, v in point.items()))
    words = np.frombuffer(hashlib.sha256(text.encode()).digest()[:16], dtype=np.uint32).tolist()
    return int(np.random.SeedSequence([base_seed, *words, run]).generate_state(1, np.uint64)[0])


@dataclass(frozen=True)
class Chunk:
    """Grid points ``first`` .. ``last`` − 1 (with all their runs)."""

    index: int
    first: int
    last: int

    @property
    def name(self) -> str:
        """File stem of its outputs."""
        return f"{self.index:05d}"


def plan_chunks(n_points: int, runs: int, chunk_trajectories: int) -> list[Chunk]:
    """Consecutive point ranges of about ``chunk_trajectories`` trajectories (at least one point)."""
    per_chunk = max(1, chunk_trajectories // runs)
    return [
        Chunk(k, first, min(first + per_chunk, n_points))
        for k, first in enumerate(range(0, n_points, per_chunk))
    ]


@dataclass(frozen=True)
class ChunkTask:
    """What a worker needs: no file access, everything pickled (points, compasses, settings)."""

    chunk: Chunk
    points: tuple[dict[str, float], ...]
    compasses: tuple[CompassParameters, ...]
    settings: dict[str, Any]


def make_tasks(spec: SweepSpec, chunks: Sequence[Chunk]) -> list[ChunkTask]:
    """Tasks for the chunks, with the compass of each point resolved here (on the client)."""
    points = spec.points()
    cache: dict[tuple, CompassParameters] = {}
    compass_keys = [k for k in COMPASS_AXES if k in spec.axes]
    settings = {
        "axes": list(spec.axes),
        "source": spec.source,
        "runs": spec.runs,
        "seed": spec.seed,
        "metrics": list(spec.metrics),
        "threshold_rad": math.radians(spec.threshold_arcmin / 60.0),
        "duration_s": spec.duration_s,
        "step_s": spec.step_s,
        "start": spec.start,
        "fixed_latitude": spec.fixed_latitude,
        "engine": spec.engine,
    }
    tasks = []
    for chunk in chunks:
        chunk_points = tuple(points[chunk.first : chunk.last])
        compasses = []
        for point in chunk_points:
            key = (point["latitude_deg"], *(point[k] for k in compass_keys))
            if key not in cache:
                cache[key] = compass_for(spec, point)
            compasses.append(cache[key])
        tasks.append(ChunkTask(chunk, chunk_points, tuple(compasses), settings))
    return tasks


def run_chunk(task: ChunkTask) -> dict[str, Any]:
    """Integrate every run of every point of a chunk in one batch call; returns the result rows and
    the variance growth of the noisy points, as pandas DataFrames (``rows``, ``variance``)."""
    import pandas as pd

    from ..core.batch import _initial_states, integrate_batch, numba_available
    from ..core.damping import Valve
    from .spec import validate

    if numba_available():
        import numba

        numba.set_num_threads(1)  # one process per core: no threads inside a task
    s = task.settings
    spec = validate({**s["source"], "chunk_trajectories": 1}, check=False)
    runs = s["runs"]
    rows: list[dict[str, Any]] = []
    traj_point: list[int] = []
    params_l, lats, mans, psds, seeds, starts = [], [], [], [], [], []
    point_failure: dict[int, str] = {}
    rows_state = 7 if any(p.damping is not None for p in task.compasses) else 5  # with the oil (D.2)
    for k, (point, params) in enumerate(zip(task.points, task.compasses, strict=True)):
        try:
            manoeuvre = manoeuvre_for(spec, point)
            lat = math.radians(point["latitude_deg"])
            # §6 (with damping: the oil at rest, or the damped settled state (D.6)), as simulate does
            start = _initial_states([params], [lat], [manoeuvre], [s["start"]], rows_state)[:, 0]
        except (ParameterError, ArithmeticError, ValueError) as error:
            point_failure[k] = f"{type(error).__name__}: {error}"
            continue
        psd = spec.value(point, "torque_psd")
        for run in range(runs):
            traj_point.append(k)
            params_l.append(params)
            lats.append(lat)
            mans.append(manoeuvre)
            psds.append((0.0, 0.0, psd, 0.0))
            seeds.append(run_seed(s["seed"], point, run))
            starts.append(start)
    result = None
    wanted_metrics = s["metrics"]
    if traj_point:
        noisy = any(p[2] > 0 for p in psds) and runs >= 2
        n_steps = round(s["duration_s"] / s["step_s"])
        record_every = max(1, n_steps // VARIANCE_SAMPLES)
        result = integrate_batch(
            params_l,
            lats,
            mans,
            s["duration_s"],
            s["step_s"],
            torque_psd=psds,
            seed=seeds,
            fixed_latitude=s["fixed_latitude"],
            threshold=s["threshold_rad"],
            record_interval=record_every * s["step_s"] if noisy else None,
            initial_state=np.array(starts).T,
            valve=Valve(spec.valve),
            settle="settle_time" in wanted_metrics,
            engine=s["engine"],
        )
    traj_of_point: dict[int, list[int]] = {}
    for j, k in enumerate(traj_point):
        traj_of_point.setdefault(k, []).append(j)
    wanted = s["metrics"]
    variance_frames = []
    recorded = None
    for k, point in enumerate(task.points):
        point_id = task.chunk.first + k
        base = {name: point[name] for name in s["axes"]}
        js = traj_of_point.get(k, [])
        final_var = {}
        if js:
            ok = [j for j in js if not result.failed[j]]
            for comp in range(4):
                values = result.x_final[comp, ok]
                if len(values) >= 2:
                    final_var[comp] = float(np.var(values, ddof=1))
                elif len(values) == 1 and spec.value(point, "torque_psd") == 0.0:
                    final_var[comp] = 0.0  # one deterministic run: no spread
                else:
                    final_var[comp] = math.nan
            if result.record_state is not None and spec.value(point, "torque_psd") > 0 and len(ok) >= 2:
                if recorded is None:
                    recorded = result.record_x()  # x at the recording times, every trajectory, once
                rec = recorded[:, :, ok]
                var = np.var(rec, axis=2, ddof=1)
                variance_frames.append(
                    pd.DataFrame(
                        {
                            "point": point_id,
                            "t_s": result.record_t,
                            **{f"var_x{c + 1}_rad2": var[:, c] for c in range(4)},
                            "runs": len(ok),
                        }
                    )
                )
        for run in range(runs):
            row: dict[str, Any] = {
                **base,
                "point": point_id,
                "run": run,
                "seed": seeds[js[run]] if js else run_seed(s["seed"], point, run),
            }
            if k in point_failure:
                values = dict.fromkeys((METRICS[m] for m in wanted), math.nan)
                row.update(values, failed=True, failure=point_failure[k])
            else:
                j = js[run]
                values = {
                    "max_abs_x1": result.max_abs_x1[j],
                    "rms_x1": result.rms_x1[j],
                    "max_abs_alpha_star": result.max_abs_alpha_star[j],
                    "time_above_threshold": result.time_above[j],
                    **{f"final_var_x{c + 1}": final_var[c] for c in range(4)},
                    **{f"final_x{c + 1}": result.x_final[c, j] for c in range(4)},
                    "settle_time": result.settle_time[j] if result.settle_time is not None else math.nan,
                }
                row.update({METRICS[m]: float(values[m]) for m in wanted})
                row.update(failed=bool(result.failed[j]), failure=result.failure[j] or "")
            rows.append(row)
    frame = pd.DataFrame(rows)
    frame["point"] = frame["point"].astype("int64")
    frame["run"] = frame["run"].astype("int64")
    frame["seed"] = frame["seed"].astype("uint64")
    variance = (
        pd.concat(variance_frames, ignore_index=True)
        if variance_frames
        else pd.DataFrame({"point": pd.Series(dtype="int64"), "t_s": pd.Series(dtype=float)})
    )
    return {"rows": frame, "variance": variance}


def _write_parquet(frame: Any, path: Path, metadata: dict[str, str] | None = None) -> None:
    """Write atomically (temporary file, then rename), with optional key/value metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame, preserve_index=False)
    if metadata:
        table = table.replace_schema_metadata({**(table.schema.metadata or {}), **metadata})
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


class OutputError(ParameterError):
    """The output directory cannot be used (exists and is not empty, or belongs to another SPEC)."""


def prepare_output(output: Path, spec: SweepSpec, resume: bool, overwrite: bool) -> None:
    """Check the output directory before any work: refuse an existing non-empty one unless
    ``resume`` (same SPEC) or ``overwrite``."""
    import shutil

    if output.exists() and not output.is_dir():
        raise OutputError(f"--output {output} exists and is not a directory")
    plan = output / "plan.json"
    nonempty = output.is_dir() and any(output.iterdir())
    if resume:
        if not plan.is_file():
            raise OutputError(f"--resume: {output} holds no sweep (no plan.json)")
        previous = json.loads(plan.read_text(encoding="utf-8"))
        if previous.get("digest") != spec.digest:
            raise OutputError(
                f"--resume: {output} was made by another SPEC (digest {previous.get('digest')})"
            )
        return
    if nonempty:
        if not overwrite:
            raise OutputError(f"--output {output} exists and is not empty (use --resume or --overwrite)")
        shutil.rmtree(output)
    (output / CHUNK_DIR).mkdir(parents=True, exist_ok=True)


def check_scheduler(address: str, timeout: float = 5.0) -> None:
    """Fail before any work (exit 2) if the dask scheduler at ``address`` cannot be reached."""
    import logging

    from dask.distributed import Client

    logging.getLogger("distributed").setLevel(logging.CRITICAL)
    try:
        with Client(address, timeout=timeout):
            pass
    except (OSError, TimeoutError, ValueError, TypeError) as error:
        raise OutputError(f"--scheduler {address}: cannot connect ({type(error).__name__})") from None


@dataclass
class SweepOutcome:
    """What :func:`execute` did: chunk counts, computed chunk indices, wall time [s], workers."""

    chunks: int
    computed: list[int]
    failed_tasks: dict[int, str]
    wall_s: float
    workers: int
    scheduler: str


def execute(
    spec: SweepSpec,
    output: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: Callable[[float], None] | None = None,
) -> SweepOutcome:
    """Run the missing chunks of a sweep and write every output. ``scheduler``: None (a LocalCluster
    with ``workers`` processes, one per core by default), ``synchronous`` (in this process) or the
    address of a dask scheduler (``tcp://host:port``)."""
    started = time.perf_counter()
    chunks = plan_chunks(spec.n_points, spec.runs, spec.chunk_trajectories)
    plan_path = output / "plan.json"
    if not resume:
        plan = {
            "digest": spec.digest,
            "spec": spec.source,
            "points": spec.n_points,
            "runs": spec.runs,
            "chunk_trajectories": spec.chunk_trajectories,
            "chunks": [[c.first, c.last] for c in chunks],
        }
        plan_path.write_text(json.dumps(plan, indent=2) + "\n", encoding="utf-8")
    else:
        saved = json.loads(plan_path.read_text(encoding="utf-8"))
        chunks = [Chunk(k, a, b) for k, (a, b) in enumerate(saved["chunks"])]
    chunk_dir = output / CHUNK_DIR
    chunk_dir.mkdir(exist_ok=True)
    missing = [c for c in chunks if not (chunk_dir / f"rows-{c.name}.parquet").is_file()]
    tasks = make_tasks(spec, missing)
    failed_tasks: dict[int, str] = {}
    done = len(chunks) - len(missing)
    if progress:
        progress(done / len(chunks))

    def finished(task: ChunkTask, result: dict[str, Any]) -> None:
        nonlocal done
        _write_parquet(result["variance"], chunk_dir / f"variance-{task.chunk.name}.parquet")
        _write_parquet(result["rows"], chunk_dir / f"rows-{task.chunk.name}.parquet")
        done += 1
        if progress:
            progress(done / len(chunks))

    n_workers = 1
    label = scheduler or "local"
    if scheduler == "synchronous":
        for task in tasks:
            finished(task, run_chunk(task))
    elif tasks:
        import logging

        from dask.distributed import Client, LocalCluster, as_completed

        cluster = None
        if scheduler is None:
            n = workers or os.cpu_count() or 1
            cluster = LocalCluster(
                n_workers=n,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout=30)
        try:
            n_workers = max(1, len(client.scheduler_info().get("workers", {})))
            futures = {
                client.submit(
                    run_chunk, task, key=f"sweep-{spec.digest}-chunk-{task.chunk.name}", pure=False
                ): task
                for task in tasks
            }
            for future in as_completed(futures):
                task = futures[future]
                try:
                    finished(task, future.result())
                except Exception as error:  # noqa: BLE001 - a task failure is recorded, the rest completes
                    failed_tasks[task.chunk.index] = f"{type(error).__name__}: {error}"
                    done += 1
                    if progress:
                        progress(done / len(chunks))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    outcome = SweepOutcome(
        chunks=len(chunks),
        computed=[t.chunk.index for t in tasks if t.chunk.index not in failed_tasks],
        failed_tasks=failed_tasks,
        wall_s=time.perf_counter() - started,
        workers=n_workers if scheduler != "synchronous" else 1,
        scheduler=label,
    )
    from .report import write_outputs

    write_outputs(spec, output, chunks, outcome)
    return outcome


def failed_rows(spec: SweepSpec, chunk: Chunk, reason: str) -> list[dict[str, Any]]:
    """Rows of a chunk whose task failed as a whole: every run of every point, failed with the reason."""
    points = spec.points()[chunk.first : chunk.last]
    rows = []
    for k, point in enumerate(points):
        for run in range(spec.runs):
            rows.append(
                {
                    **{name: point[name] for name in spec.axes},
                    "point": chunk.first + k,
                    "run": run,
                    "seed": run_seed(spec.seed, point, run),
                    **{METRICS[m]: math.nan for m in spec.metrics},
                    "failed": True,
                    "failure": f"task failed: {reason}",
                }
            )
    return rows


__all__ = [
    "Chunk",
    "ChunkTask",
    "OutputError",
    "SpecError",
    "SweepOutcome",
    "execute",
    "failed_rows",
    "make_tasks",
    "plan_chunks",
    "point_label",
    "prepare_output",
    "run_chunk",
    "run_seed",
]
