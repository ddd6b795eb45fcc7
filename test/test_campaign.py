"""gyrocompass-sim sweep: the same rows whatever runs them (synchronous, LocalCluster, a real dask
scheduler with workers, one of them killed), resume, bad SPECs, and the Monte Carlo against (6.9)."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")
pytest.importorskip("distributed")

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_NUM_THREADS": "1"}
SMALL = {
    "compass": "roitenberg1964",
    "manoeuvre": "circulation",
    "start": "zero",
    "duration_s": 120,
    "step_s": 1.0,
    "axes": {"latitude_deg": [60, 70, 80], "speed_mps": [10, 15], "initial_course_deg": 90},
    "runs": 2,
    "torque_psd": 1.0e-6,
    "metrics": ["max_abs_x1", "rms_x1", "max_abs_alpha_star", "time_above_threshold", "final_var_x1"],
    "chunk_trajectories": 4,
}


def sweep(*args, timeout=600):
    return subprocess.run(
        [sys.executable, "-m", "gyrocompass_sim.cli", "sweep", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
    )


def write_spec(path, document):
    path.write_text(yaml.safe_dump(document), encoding="utf-8")
    return path


def results(folder):
    return pd.read_parquet(folder / "results.parquet")


def test_the_issue_spec_runs_as_written_and_matches_the_scalar_path(tmp_path):
    from gyrocompass_sim.core import Circulation, roitenberg1964, simulate

    out = tmp_path / "out"
    done = sweep(ROOT / "config" / "sweeps" / "example.yaml", "--output", out, "--scheduler", "synchronous")
    assert done.returncode == 0, done.stderr
    frame = results(out)
    for column in (
        "latitude_deg",
        "speed_mps",
        "turn_rate_rad_s",
        "initial_course_deg",
        "run",
        "max_abs_x1_rad",
        "rms_x1_rad",
        "max_abs_alpha_star_rad",
        "final_var_x1_rad2",
    ):
        assert column in frame.columns
    assert len(frame) == 6 and not frame["failed"].any()
    assert (frame["final_var_x1_rad2"] == 0.0).all()  # one deterministic run per point
    row = frame[(frame["latitude_deg"] == 80) & (frame["speed_mps"] == 15)].iloc[0]
    lat = math.radians(80)
    ref = simulate(
        roitenberg1964(lat), Circulation(15.0, math.pi / 2, 0.01745), lat, 1800.0, 1.0, max_step=1.0
    )
    assert row["max_abs_x1_rad"] == pytest.approx(np.max(np.abs(ref.x[0])), abs=1e-12)
    assert row["rms_x1_rad"] == pytest.approx(np.sqrt(np.mean(ref.x[0] ** 2)), abs=1e-12)
    assert row["max_abs_alpha_star_rad"] == pytest.approx(np.max(np.abs(ref.alpha_star)), abs=1e-12)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rows"] == 6 and summary["worst_max_abs_x1"]["latitude_deg"] == 80
    assert (out / "report.md").read_text().startswith("# Sweep report")
    assert (out / "plots" / "max_abs_x1.png").stat().st_size > 10_000


def test_local_cluster_gives_the_rows_of_the_synchronous_scheduler(tmp_path):
    spec = write_spec(tmp_path / "small.yaml", SMALL)
    sync = sweep(spec, "--output", tmp_path / "sync", "--scheduler", "synchronous")
    assert sync.returncode == 0, sync.stderr
    # two worker processes and another chunking: the seeds come from the points, not the tasks
    local = sweep(spec, "--output", tmp_path / "local", "--workers", "2", "--chunk-trajectories", "6")
    assert local.returncode == 0, local.stderr
    assert local.stderr == ""  # no progress bar and no log noise when not on a terminal
    a, b = results(tmp_path / "sync"), results(tmp_path / "local")
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert len(a) == 12 and a["seed"].nunique() == 12
    assert json.loads((tmp_path / "local" / "summary.json").read_text())["workers"] == 2


def test_resume_recomputes_only_the_missing_chunk(tmp_path):
    spec = write_spec(tmp_path / "small.yaml", SMALL)
    out = tmp_path / "out"
    assert sweep(spec, "--output", out, "--scheduler", "synchronous").returncode == 0
    before = results(out)
    chunks = sorted((out / "chunks").glob("rows-*.parquet"))
    assert len(chunks) == 3
    kept = {p: p.stat().st_mtime_ns for p in chunks if p.name != "rows-00001.parquet"}
    (out / "chunks" / "rows-00001.parquet").unlink()
    again = sweep(spec, "--output", out, "--resume", "--scheduler", "synchronous")
    assert again.returncode == 0, again.stderr
    assert json.loads((out / "summary.json").read_text())["computed_chunks"] == [1]
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    pd.testing.assert_frame_equal(results(out), before, check_exact=True)
    # a resume of another SPEC, or a second run without --resume, is refused before any work
    other = write_spec(tmp_path / "other.yaml", {**SMALL, "duration_s": 60})
    refused = sweep(other, "--output", out, "--resume")
    assert refused.returncode == 2 and "another SPEC" in refused.stderr
    refused = sweep(spec, "--output", out)
    assert refused.returncode == 2 and "not empty" in refused.stderr


@pytest.mark.parametrize(
    ("change", "names"),
    [
        ({"colour": "red"}, "'colour'"),
        ({"axes": {"latitude_deg": []}}, "axes.latitude_deg is empty"),
        ({"axes": {"latitude_deg": [60, 86]}}, "axes.latitude_deg = 86"),
        ({"axes": {"latitude_deg": 60, "wind_mps": 3}}, "'wind_mps'"),
        ({"compass": "space", "axes": {"latitude_deg": 60, "speed_mps": [10, 100]}}, "speed_mps=100"),
        ({"metrics": ["max_abs_x1", "max_abs_x5"]}, "'max_abs_x5'"),
        ({"duration_s": 100.5}, "duration_s"),
        ({"manoeuvre": "zigzag"}, "manoeuvre"),
        ({"runs": 0}, "runs"),
        ({"manoeuvre": "legs"}, "'legs'"),
        ({"manoeuvre": "legs", "legs": [{"course_deg": 10, "speed_mps": 5, "yaw": 1}]}, "'yaw'"),
        ({"damping": {"k_ns": 1.2}}, "damping.k_ns"),
        ({"valve": "half"}, "valve"),
        ({"metrics": ["settle_time"], "step_s": 7.0, "duration_s": 70}, "settle_time"),
    ],
)
def test_a_bad_spec_exits_2_with_one_line_before_any_work(tmp_path, change, names):
    spec = write_spec(tmp_path / "bad.yaml", {**SMALL, **change})
    out = tmp_path / "out"
    done = sweep(spec, "--output", out, timeout=120)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0], done.stderr
    assert not out.exists()


def test_an_unreachable_scheduler_exits_2_before_any_work(tmp_path):
    spec = write_spec(tmp_path / "small.yaml", SMALL)
    done = sweep(
        spec, "--output", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{free_port()}", timeout=120
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0], done.stderr
    assert not (tmp_path / "out").exists()


def test_a_point_failing_at_run_time_is_recorded_and_the_rest_completes(tmp_path):
    # steaming north at 20 m/s from 84.99°: the 85° latitude limit is crossed after ~56 s
    document = {**SMALL, "manoeuvre": "steady", "runs": 1, "torque_psd": 0.0}
    document["axes"] = {"latitude_deg": [60, 84.99], "speed_mps": 20, "initial_course_deg": 0}
    out = tmp_path / "out"
    done = sweep(write_spec(tmp_path / "s.yaml", document), "--output", out, "--scheduler", "synchronous")
    assert done.returncode == 0, done.stderr
    frame = results(out)
    assert frame["failed"].tolist() == [False, True]
    assert "latitude" in frame["failure"].iloc[1]
    assert np.isfinite(frame["max_abs_x1_rad"].iloc[0])
    assert json.loads((out / "summary.json").read_text())["failed_rows"] == 1


def test_monte_carlo_variance_of_a_sweep_point_agrees_with_6_9(tmp_path):
    from gyrocompass_sim.core import fixed_foundation, roitenberg1964

    psd, runs, duration = 1e-6, 400, 1800.0
    document = {
        "compass": "roitenberg1964",
        "manoeuvre": "steady",
        "duration_s": duration,
        "step_s": 1.0,
        "axes": {"latitude_deg": 60, "speed_mps": 0},
        "runs": runs,
        "torque_psd": psd,
        "metrics": ["final_var_x1", "final_var_x2", "final_var_x3", "final_var_x4"],
    }
    out = tmp_path / "out"
    done = sweep(write_spec(tmp_path / "mc.yaml", document), "--output", out, "--scheduler", "synchronous")
    assert done.returncode == 0, done.stderr
    row = results(out).iloc[0]
    lat = math.radians(60)
    params = roitenberg1964(lat)
    theory = fixed_foundation(lat, params).variance(np.array([duration]), psd, params)[:, 0]
    for j in range(4):
        measured = row[f"final_var_x{j + 1}_rad2"]
        standard_error = theory[j] * math.sqrt(2.0 / (runs - 1))
        assert abs(measured - theory[j]) < 3 * standard_error, (j, measured, theory[j])
    growth = pd.read_parquet(out / "variance.parquet")
    assert growth["t_s"].max() == duration and (out / "plots" / "variance_growth.png").is_file()


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start(*args):
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # its own process group: the nanny and its worker are killed together
    )


def stop(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)


def test_scale_out_on_a_dask_scheduler_survives_a_killed_worker(tmp_path):
    from distributed import Client

    axes = {**SMALL["axes"], "latitude_deg": list(range(50, 81, 2))}
    document = {**SMALL, "duration_s": 7200, "axes": axes, "runs": 50, "chunk_trajectories": 100}
    spec = write_spec(tmp_path / "grid.yaml", document)  # 32 points, 2 points per chunk: 16 chunks
    reference = sweep(spec, "--output", tmp_path / "sync", "--scheduler", "synchronous")
    assert reference.returncode == 0, reference.stderr
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    processes = [start("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        for _ in range(2):
            processes.append(
                start(
                    "worker",
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--no-dashboard",
                )
            )
        deadline = time.monotonic() + 120
        while True:
            try:
                with Client(address, timeout=5) as client:
                    client.wait_for_workers(2, timeout=10)
                break
            except (OSError, TimeoutError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        out = tmp_path / "dist"
        run = subprocess.Popen(
            [sys.executable, "-m", "gyrocompass_sim.cli", "sweep", str(spec), "--output", str(out)]
            + ["--scheduler", address],
            env=ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            deadline = time.monotonic() + 300
            while not list((out / "chunks").glob("rows-*.parquet")):
                assert run.poll() is None and time.monotonic() < deadline, run.communicate()
                time.sleep(0.05)
            stop(processes[1])  # one worker dies mid-sweep; its tasks rerun on the other
            assert len(list((out / "chunks").glob("rows-*.parquet"))) < 16
            stdout, stderr = run.communicate(timeout=600)
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
        assert run.returncode == 0, stderr
        summary = json.loads((out / "summary.json").read_text())
        assert summary["chunks"] == 16 and len(summary["computed_chunks"]) == 16
        assert summary["scheduler"] == address
        pd.testing.assert_frame_equal(results(out), results(tmp_path / "sync"), check_exact=True)
    finally:
        for process in reversed(processes):
            stop(process)


def test_a_legs_sweep_with_damping_matches_the_scalar_path_and_reports_settle_time(tmp_path):
    """manoeuvre: legs and damping with an axis in a SPEC: every row against simulate() of the same
    point (the damped scalar path, the auto valve), and the settle time against the ISO rule on it."""
    from gyrocompass_sim.core import Damping, Leg, LegSequence, Valve, iso_settling, roitenberg1964, simulate

    legs = [
        {"course_deg": 90, "speed_mps": 12, "hold_s": 600, "turn_rate_rad_s": 0.01},
        {"course_deg": 200, "speed_mps": 6, "acceleration_mps2": 0.05},
    ]
    document = {
        "compass": "roitenberg1964",
        "manoeuvre": "legs",
        "legs": legs,
        "duration_s": 4 * 3600,
        "step_s": 1.0,
        "axes": {
            "latitude_deg": [50, 65],
            "speed_mps": 10,
            "initial_course_deg": 0,
            "damping_k_ns": [0.5, 0.7],
        },
        "damping": "oil",
        "valve": "auto",
        "metrics": ["max_abs_x1", "rms_x1", "final_x1", "settle_time"],
    }
    out = tmp_path / "out"
    done = sweep(write_spec(tmp_path / "legs.yaml", document), "--output", out, "--scheduler", "synchronous")
    assert done.returncode == 0, done.stderr
    frame = results(out)
    assert len(frame) == 4 and not frame["failed"].any()
    scenario = LegSequence(
        10.0,
        0.0,
        (
            Leg(math.radians(90), 12.0, hold=600.0, turn_rate=0.01),
            Leg(math.radians(200), 6.0, acceleration=0.05),
        ),
    )
    settled = 0
    for _, row in frame.iterrows():
        lat = math.radians(row["latitude_deg"])
        params = roitenberg1964(lat).with_damping(Damping(k_ns=row["damping_k_ns"]))
        ref = simulate(params, scenario, lat, 4 * 3600.0, 1.0, valve=Valve("auto"))
        assert row["max_abs_x1_rad"] == pytest.approx(np.max(np.abs(ref.x[0])), abs=1e-12)
        assert row["rms_x1_rad"] == pytest.approx(np.sqrt(np.mean(ref.x[0] ** 2)), abs=1e-12)
        assert row["final_x1_rad"] == pytest.approx(ref.x[0, -1], abs=1e-12)
        expected = iso_settling(ref.t, ref.x[0]).settle_time
        if expected is None:
            assert np.isnan(row["settle_time_s"])
        else:
            assert row["settle_time_s"] == expected
            settled += 1
    assert settled >= 1
