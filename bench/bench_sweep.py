"""Scaling of ``gyrocompass-sim sweep`` on a LocalCluster (issue 10): the same sweep on 1 and 2
workers, the overhead per task against the work per task, and the chunk size that follows.

- overhead per task: the median round trip of a no-op task on a 1-worker LocalCluster, and the
  difference in wall time of the same sweep cut into many small chunks and into few large ones;
- work per task: the wall time of one chunk (run_chunk in this process) against its trajectories;
- 1 vs 2 workers: the sweep with the chosen chunk size, compute phase only (cluster started before).

Writes bench/results_sweep.json. Medians over ``--repeats``; the machine may be shared, so compare
the figures of one run with each other.

    .venv/bin/python bench/bench_sweep.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from gyrocompass_sim.campaign.run import make_tasks, plan_chunks, run_chunk
from gyrocompass_sim.campaign.spec import validate

SPEC = {
    "compass": "roitenberg1964",
    "manoeuvre": "circulation",
    "duration_s": 1800,
    "step_s": 1.0,
    "axes": {
        "latitude_deg": {"start": 50, "stop": 80, "num": 16},
        "speed_mps": {"start": 5, "stop": 25, "num": 5},
        "torque_psd": [0.0, 1e-6],
    },
    "runs": 25,
    "metrics": ["max_abs_x1", "rms_x1", "max_abs_alpha_star", "final_var_x1"],
}


def median(values: list[float]) -> float:
    return statistics.median(values)


def sweep_wall(client, spec, chunk_trajectories: int, repeats: int) -> tuple[float, int]:
    """Compute phase of a sweep on an existing client: submit every chunk, wait for all results."""
    from dask.distributed import wait

    chunks = plan_chunks(spec.n_points, spec.runs, chunk_trajectories)
    tasks = make_tasks(spec, chunks)
    times = []
    for k in range(repeats):
        start = time.perf_counter()
        futures = [
            client.submit(run_chunk, t, pure=False, key=f"bench-{chunk_trajectories}-{k}-{i}")
            for i, t in enumerate(tasks)
        ]
        wait(futures)
        for f in futures:
            f.result()
        times.append(time.perf_counter() - start)
        del futures
    return median(times), len(tasks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--output", default=str(Path(__file__).with_name("results_sweep.json")))
    args = parser.parse_args()
    from dask.distributed import Client, LocalCluster

    spec = validate(SPEC)
    trajectories = spec.n_points * spec.runs
    steps = round(spec.duration_s / spec.step_s)
    report: dict = {"points": spec.n_points, "runs": spec.runs, "trajectories": trajectories, "steps": steps}

    # Work per task, in this process (one core): run_chunk for a range of chunk sizes.
    import numba

    numba.set_num_threads(1)
    work = {}
    for size in (25, 200, 1000):
        task = make_tasks(
            replace(spec, chunk_trajectories=size), plan_chunks(spec.n_points, spec.runs, size)[:1]
        )[0]
        run_chunk(task)  # warm up
        seconds = median([_timed(run_chunk, task) for _ in range(args.repeats)])
        n = (task.chunk.last - task.chunk.first) * spec.runs
        work[size] = {"seconds": seconds, "trajectory_steps_per_s": n * steps / seconds}
    report["work_per_task"] = work

    results = {}
    for n_workers in (1, 2):
        with (
            LocalCluster(
                n_workers=n_workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            ) as cluster,
            Client(cluster) as client,
        ):
            client.run(lambda: __import__("gyrocompass_sim.core._batch_kernel"))
            noop = []
            for _ in range(3):
                start = time.perf_counter()
                client.gather([client.submit(_noop, i, pure=False) for i in range(200)])
                noop.append((time.perf_counter() - start) / 200)
            entry = {"noop_task_s": median(noop)}
            for size in (25, 200, 1000):
                wall, n_tasks = sweep_wall(client, spec, size, args.repeats)
                entry[f"chunk_{size}"] = {
                    "wall_s": wall,
                    "tasks": n_tasks,
                    "trajectory_steps_per_s": trajectories * steps / wall,
                }
            results[n_workers] = entry
    report["local_cluster"] = results
    one = results[1]
    # Overhead per task from the sweep itself: the 1-worker wall time less the work of its chunks
    # measured in-process, per task.
    per_trajectory = work[1000]["seconds"] / 1000
    report["work_per_trajectory_s"] = per_trajectory
    report["overhead_per_task_s"] = {
        size: (one[f"chunk_{size}"]["wall_s"] - trajectories * per_trajectory) / one[f"chunk_{size}"]["tasks"]
        for size in (25, 200, 1000)
    }
    report["speedup_2_workers_over_1"] = {
        size: results[1][f"chunk_{size}"]["wall_s"] / results[2][f"chunk_{size}"]["wall_s"]
        for size in (25, 200, 1000)
    }
    overhead = max(one["noop_task_s"], report["overhead_per_task_s"][25])
    # Overhead below 1 % of the work of a task: trajectories per task >= 100 · overhead / work per trajectory.
    report["chunk_trajectories_for_1pct_overhead"] = 100 * overhead / per_trajectory
    print(json.dumps(report, indent=2))
    Path(args.output).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


def _noop(i: int) -> int:
    return i


def _timed(func, *a) -> float:
    start = time.perf_counter()
    func(*a)
    return time.perf_counter() - start


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
