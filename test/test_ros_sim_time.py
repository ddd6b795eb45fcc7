"""Both nodes as processes on sim time: ship_motion_node drives /clock at 100x through the paper's
circulation; gyrocompass_node's output must equal the core's offline simulation of the same inputs."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from local_dds import local_dds_env

DOMAIN_ID = 23
ROS_ENV = local_dds_env(DOMAIN_ID)  # before rclpy is imported

import pytest  # noqa: E402

rclpy = pytest.importorskip("rclpy")

import numpy as np  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Vector3Stamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from gyrocompass_sim.core import Circulation, resolve, simulate, wrap_angle  # noqa: E402
from gyrocompass_sim.ros.gyrocompass_node import MAX_TICKS_PER_CALLBACK  # noqa: E402
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402
    KEY_OUTPUT_AGE_MAX,
    diagnostics_values,
    imu_heading,
    is_flagged,
    stamp_to_ns,
)

BIN = Path(sys.executable).parent
NS = 1_000_000_000
ARCMIN = math.radians(1.0 / 60.0)
CLOCK_START_S = 1000.0
DURATION_S = 600.0
TURN_START_S = 30.0


def stop(process, timeout=10.0):
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)
    return process.returncode


@pytest.fixture(scope="module")
def context():
    os.environ.update(ROS_ENV)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_sim_time_circulation_matches_offline_simulation(context, tmp_path):
    """Inputs at 5 Hz of sim time; /clock advances 1 s per update (100 Hz wall x 100), and the compass
    ticks on its 10 Hz grid of sim time all the same: ten outputs per /clock step, one per 0.1 s of
    state time (it used to tick once per step, holding the motion over the whole second). Pipeline-level
    runs of this sampling agree with simulate() to 0.05' away from the kink at the start of the turn and
    to 0.5' in x1 overall (see test_ros_pipeline); DDS may in addition drop best-effort samples, which
    the quadratic fit over 20 samples absorbs. Tolerances: 0.2' away from the kink, 1.5' in x1 overall,
    against a ballistic deviation peaking at ~14'."""
    params_file = tmp_path / "compass.yaml"
    params_file.write_text(
        "gyrocompass_node:\n  ros__parameters:\n"
        "    use_sim_time: true\n    input_timeout_s: 5.0\n    rate_hz: 10.0\n    input_latency_s: 1.0\n"
        "    damping: none\n"
    )
    env = {**os.environ, **ROS_ENV}
    compass_log = open(tmp_path / "compass.log", "w")  # closed in the finally block
    ship_log = open(tmp_path / "ship.log", "w")  # closed in the finally block
    compass = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "--params-file", str(params_file)],
        env=env,
        stdout=compass_log,
        stderr=subprocess.STDOUT,
    )
    node = rclpy.create_node("sim_time_listener", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    headings, deviations = [], []
    node.create_subscription(Imu, "heading", headings.append, 1000)
    diagnostics = []
    node.create_subscription(
        DiagnosticArray, "diagnostics", lambda m: diagnostics.append(diagnostics_values(m) or {}), 100
    )
    node.create_subscription(Vector3Stamped, "heading/deviation", deviations.append, 1000)
    ship = None
    try:
        deadline = time.monotonic() + 30.0
        while node.count_publishers("heading") < 1 or node.count_publishers("heading/deviation") < 1:
            assert time.monotonic() < deadline and compass.poll() is None
            executor.spin_once(timeout_sec=0.05)
        ship = subprocess.Popen(
            [
                str(BIN / "ship_motion_node"),
                "--ros-args",
                "-p",
                "scenario:=circulation",
                "-p",
                f"start_time_s:={TURN_START_S}",
                "-p",
                f"duration_s:={DURATION_S}",
                "-p",
                "rate_hz:=5.0",
                "-p",
                "clock_speedup:=100.0",
                "-p",
                "clock_rate_hz:=100.0",
                "-p",
                f"clock_start_s:={CLOCK_START_S}",
                "-p",
                "wait_for_subscribers:=1",
            ],
            env=env,
            stdout=ship_log,
            stderr=subprocess.STDOUT,
        )
        last_s = CLOCK_START_S + DURATION_S  # present outputs: the last one is for the last clock value
        deadline = time.monotonic() + 90.0
        while not (deviations and stamp_to_ns(deviations[-1].header.stamp) >= (last_s - 0.1) * NS):
            assert time.monotonic() < deadline, "the compass did not reach the end of the scenario"
            executor.spin_once(timeout_sec=0.05)
        assert ship.wait(30) == 0, (tmp_path / "ship.log").read_text()  # exits cleanly after duration_s
    finally:
        if ship is not None:
            stop(ship)
        code = stop(compass)
        executor.shutdown()
        node.destroy_node()
        compass_log.close()
        ship_log.close()
    assert code == 0
    ship_text = (tmp_path / "ship.log").read_text()
    assert "achieved speed-up" in ship_text

    params = resolve("roitenberg1964", math.radians(60.0))
    scenario = Circulation(15.0, math.pi / 2, 0.01745, start_time=TURN_START_S)
    ref = simulate(params, scenario, math.radians(60.0), DURATION_S, 0.1, start="steady")
    by_stamp = {stamp_to_ns(d.header.stamp): d for d in deviations}
    rows = []
    flagged = 0
    for msg in headings:
        stamp = stamp_to_ns(msg.header.stamp)
        t = stamp / NS - CLOCK_START_S
        if is_flagged(msg):  # not supported by the inputs (e.g. the last samples lost when the ship exits)
            flagged += 1
            continue
        if stamp in by_stamp and 0.0 <= t <= DURATION_S:
            i = int(round(t * 10))
            rows.append(
                (t, imu_heading(msg) - ref.heading_corrected[i], by_stamp[stamp].vector.y - ref.x[0, i])
            )
    rows = np.array(rows)
    gaps = np.flatnonzero(np.diff(rows[:, 0]) > 0.15)
    last = diagnostics[-1] if diagnostics else {}
    print(
        f"{len(headings)} headings, {len(deviations)} deviations; gaps after t = {rows[gaps, 0][:10]}; node: "
        f"ticks {last.get('ticks')}, skipped {last.get('skipped_ticks')}, late {last.get('late_ticks')}"
    )
    # Flagged: inputs that arrived later than the output delay while the node caught up (load-dependent,
    # measured 0 on a quiet machine, up to 2 % with other work on both cores); every other output is
    # checked below.
    print(f"{flagged} outputs flagged")
    assert len(rows) + flagged > 0.99 * DURATION_S * 10, (len(rows), flagged)
    assert len(rows) > 0.9 * DURATION_S * 10, len(rows)  # one output per 0.1 s of sim time
    # Every heading is for its grid point, published when the clock passes it: one /clock step (1 s, ten
    # grid points) late at most while the node keeps up, up to MAX_TICKS_PER_CALLBACK periods (100 s)
    # while it catches up after a stall of the machine; never skipped here.
    age = float(diagnostics[-1][KEY_OUTPUT_AGE_MAX])
    print(f"node output_age_max_s {age:.3f} s")
    assert 0.0 <= age <= MAX_TICKS_PER_CALLBACK * 0.1 + 1e-9
    every = np.array(
        [
            stamp_to_ns(m.header.stamp) / NS - CLOCK_START_S
            for m in headings
            if stamp_to_ns(m.header.stamp) in by_stamp
        ]
    )
    assert np.all(np.diff(every) == pytest.approx(0.1, abs=1e-6))  # consecutive, none skipped
    t, d_heading, d_x1 = rows[:, 0], np.array([wrap_angle(v) for v in rows[:, 1]]), rows[:, 2]
    away = np.abs(t - TURN_START_S) > 4.0
    report = (
        f"max |d heading| away from the kink {np.abs(d_heading[away]).max() / ARCMIN:.3f}', "
        f"max |d x1| away {np.abs(d_x1[away]).max() / ARCMIN:.3f}', "
        f"overall {np.abs(d_x1).max() / ARCMIN:.3f}'; "
        f"{len(rows)} outputs\n{(tmp_path / 'compass.log').read_text()[-2000:]}"
    )
    rms_deg = float(np.degrees(np.sqrt(np.mean(d_heading[away] ** 2))))
    print(
        f"present heading vs truth at 100x: RMS {rms_deg:.4f} deg away from the kink; "
        + report.split("\n")[0]
    )
    assert np.abs(ref.x[0]).max() > 10 * ARCMIN
    # present-time outputs: the floors of issue 7 (0.02° RMS, 0.05° max away from the kink); the state-time
    # outputs of the previous release were held to 0.2′, which the prediction to the present (its chord, and
    # which samples had arrived at a tick under load) does not promise
    assert rms_deg <= 0.02, report
    assert np.degrees(np.abs(d_heading[away]).max()) <= 0.05, report
    assert np.degrees(np.abs(d_x1[away]).max()) <= 0.05, report
    assert np.abs(d_x1).max() < 1.5 * ARCMIN, report
