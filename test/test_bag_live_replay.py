"""Live node against offline replay (issue 4): the same recorded inputs give the same compass.

``ship_motion_node`` drives ``/clock`` (50× real time, 0.5 s steps) through 5 minutes of the paper's
circulation at 60°; ``gyrocompass_node`` (sim time, 2 Hz) records its inputs and outputs with
``bag_path``. ``replay`` then runs the recorded inputs through the model offline. Both tick on the grid
k/rate_hz of sim time, but the live grid starts where the node's clock started and the replay's at the
bag clock's grid, so state times can differ by a fraction of a tick: the ballistic deviations are
compared at the live stamps after interpolating the replay linearly (error ≈ x1''·h²/8 ≈ 1e-8 rad for
h = 0.5 s), and the different RK4 step partitions add ~1e-9 rad. Tolerance 1e-6 rad (0.2″), against an
x1 of arcminutes.
"""

import os
import signal
import subprocess
import sys
from pathlib import Path

from local_dds import local_dds_env

DOMAIN_ID = 81
local_dds_env(DOMAIN_ID)

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("rclpy")

from gyrocompass_sim.bag.compare import load  # noqa: E402
from gyrocompass_sim.bag.replay import replay  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402

BIN = Path(sys.executable).parent
# output_time: state compares the authoritative integrated state, which depends only on the samples'
# stamps and values; a present-time output also depends on which samples had arrived at each tick
# (transport latency), which a replay cannot know (test_sensor_present covers the present outputs).
NODE_PARAMS = {
    "start": "zero",
    "design_latitude_deg": 60.0,
    "rate_hz": 2.0,
    "publish_true_heading": False,
    "output_time": "state",
}


def test_live_node_and_offline_replay_agree(tmp_path):
    live = tmp_path / "live"
    env = dict(os.environ)
    log = open(tmp_path / "nodes.log", "w")  # noqa: SIM115 - closed in finally
    args = [f"{k}:={str(v).lower() if isinstance(v, bool) else v}" for k, v in NODE_PARAMS.items()]
    node = subprocess.Popen(
        [str(BIN / "gyrocompass_node"), "--ros-args", "-p", "use_sim_time:=true", "-p", f"bag_path:={live}"]
        + [x for a in args for x in ("-p", a)],
        env=env, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    ship = subprocess.Popen(
        [
            str(BIN / "ship_motion_node"), "--ros-args", "-p", "latitude_deg:=60.0",
            "-p", "duration_s:=300.0", "-p", "clock_speedup:=50.0", "-p", "clock_rate_hz:=100.0",
            "-p", "wait_for_subscribers:=1",
        ],
        env=env, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        assert ship.wait(120) == 0
    finally:
        for process in (ship, node):
            if process.poll() is None:
                process.send_signal(signal.SIGINT)
                try:
                    process.wait(20)
                except subprocess.TimeoutExpired:
                    process.kill()
        log.close()
    assert node.returncode == 0, (tmp_path / "nodes.log").read_text()

    replayed = tmp_path / "replayed"
    replay(live, replayed, PipelineConfig.from_mapping(NODE_PARAMS))
    a, b = load(live), load(replayed)
    assert a.dev_t.size > 400  # 5 min at 2 Hz, less the start
    inside = (a.dev_t >= b.dev_t[0]) & (a.dev_t <= b.dev_t[-1])
    assert inside.sum() > 0.95 * a.dev_t.size
    x1_replay = np.interp(a.dev_t[inside], b.dev_t, b.ballistic)
    alpha_star_replay = np.interp(a.dev_t[inside], b.dev_t, b.alpha_star)
    assert np.max(np.abs(a.ballistic)) > 1e-3
    print(f"max |x1 live - replay| = {np.max(np.abs(a.ballistic[inside] - x1_replay)):.2e} rad")
    assert np.max(np.abs(a.ballistic[inside] - x1_replay)) < 1e-6
    assert np.max(np.abs(a.alpha_star[inside] - alpha_star_replay)) < 1e-6
