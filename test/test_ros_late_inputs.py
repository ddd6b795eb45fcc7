"""Inputs late and in bursts relative to the clock (an overloaded sim-time graph): never a silent wrong
heading. CompassPipeline driven by real ROS message objects and clock values (no DDS traffic).

The failure seen live (ship_motion_node at 100x with /clock at 1000 Hz, 2 cores): heading/deviation.x
off from (3.3) by up to 5.9e-3 rad and x1 off from a re-simulation by 1.9e-2 rad, none flagged. The old
node's own bag showed why. Its input queue (best effort, depth 50) took one message per executor spin
while /clock always jumped to the newest value, so the samples it handled fell behind the clock: receive
− stamp had a median of 0 but a 90th percentile of 4.7 s and a maximum of 4.9 s (50 samples of 10 Hz);
1666 of 18001 samples (9 %) were dropped by the full queue in 947 runs of 1 to 14; ticks came 0.1 s
apart mostly, up to 3.2 s. Two faults in the pipeline then gave wrong values without a flag: a sample
more than input_timeout_s late was taken as a stamp in another time base and the fit evaluated at the
newest stamp plus (state time − receive time), i.e. as many seconds too early as the sample was late
(all 1860 wrong outputs had such a sample, all others agreed with theory to 4e-8 rad); and the compass,
integrated meanwhile on that motion, kept the error for good (it is undamped).

:func:`deliver` reproduces that delivery deterministically: a keep-last queue of depth 50, one sample
pushed per 0.1 s clock step, three taken per step while the node keeps up and 0 or 1 (seeded) in three
60 s overload phases, ticks at every step or at the measured intervals. Expectations come from the core:
(3.3) at the true motion, and simulate() from the first state time in the same start mode.
"""

import math
import os
from collections import deque

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = "31"

import pytest  # noqa: E402

pytest.importorskip("rclpy")

import numpy as np  # noqa: E402

from gyrocompass_sim.bag.compare import FLAGGED_VARIANCE  # noqa: E402
from gyrocompass_sim.core import Circulation, MotionInput, resolve, simulate, velocity_deviation, wrap_angle  # noqa: E402
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402  # noqa: E402
    TOPIC_DEVIATION,
    TOPIC_DIAGNOSTICS,
    TOPIC_HEADING,
    fix_message,
    imu_heading,
    stamp_to_ns,
    vel_message,
)
from gyrocompass_sim.rosmsg.pipeline import CompassPipeline  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig  # noqa: E402

NS = 1_000_000_000
T0 = 1_000 * NS
LAT = math.radians(60.0)
PARAMS = resolve("roitenberg1964", LAT)
R = PARAMS.earth.radius
V, PSI0, W = 15.0, math.pi / 2, 0.01745  # the paper's circulation, turning from the first sample
SCENARIO = Circulation(V, PSI0, W, start_time=0.0)
DURATION_S = 600.0
OVERLOAD_S = ((60.0, 120.0), (240.0, 300.0), (420.0, 480.0))
TICK_GAPS = (1, 1, 2, 3, 5, 10, 32)  # steps of 0.1 s between the old node's ticks when overloaded
FIRST_STATE_S = 2.0  # the start policy at 10 Hz: tick at 4.5 s (first sample + 2 s + the 2.5 s delay)
# Unflagged outputs against the core. α*: the centred quadratic fit of a 1°/s turn is exact to
# O(v·(wT/2)^4) ~ 2e-5 m/s, i.e. 1e-7 rad; windows covered on one side only (inputs up to the delay
# late) and dropped runs of ≤ 1.4 s add less (measured 4e-8 rad): 1e-6. x1 and heading: the fit's
# centre slope under-reads the turn's acceleration by (w·0.1 s)²·Σk⁴/(6Σk²) = 1.3e-4 (41 samples),
# an inconsistent velocity of 2 mm/s, ~8e-6 rad of apparent deviation (measured 8.4e-6); 3e-5 as in
# test_ros_pipeline's start-in-a-turn test. Wrong by more than the tolerance means flagged.
TOL_ALPHA_STAR, TOL_X1, TOL_HEADING = 1e-6, 3e-5, 3e-5


def latitude(t):
    """φ(t) of the circulation from LAT: the integral of v_N/R (exact)."""
    return LAT + V / (R * W) * (math.sin(PSI0) - math.sin(PSI0 - W * t))


def overloaded(t):
    return any(a <= t < b for a, b in OVERLOAD_S)


def deliver(pipe, seed=1, late=True):
    """Run the pipeline over the scenario with the measured delivery (``late``) or on time (every
    sample taken at its stamp, a tick every step). Returns outputs (stamp s, heading, α*, x1,
    variance), the largest receive − stamp [s], the samples dropped and the largest tick interval [s]."""
    rng = np.random.default_rng(seed)
    queue = deque(maxlen=50)  # keep-last: a full queue drops its oldest sample
    rows, lateness, dropped, next_tick, last_tick, widest = [], 0.0, 0, 0, None, 0.0
    for k in range(int(DURATION_S * 10) + 1):
        now = T0 + k * NS // 10
        busy = late and overloaded(k / 10)
        dropped += len(queue) == queue.maxlen
        queue.append(k)
        for _ in range(min(len(queue), int(rng.integers(0, 2)) if busy else 3)):
            j = queue.popleft()
            stamp, v = T0 + j * NS // 10, SCENARIO.velocity(j / 10)
            pipe.on_fix(fix_message(stamp, latitude(j / 10)), now)
            pipe.on_vel(vel_message(stamp, v.v_east, v.v_north), now)
            lateness = max(lateness, (now - stamp) / NS)
        if k < next_tick:
            continue
        next_tick = k + (int(rng.choice(TICK_GAPS)) if busy else 1)
        widest = max(widest, 0.0 if last_tick is None else (k - last_tick) / 10)
        last_tick = k
        out = dict((topic, m) for topic, m in pipe.tick(now) if topic != TOPIC_DIAGNOSTICS)
        if TOPIC_HEADING in out:
            imu, dev = out[TOPIC_HEADING], out[TOPIC_DEVIATION]
            rows.append(
                (
                    (stamp_to_ns(imu.header.stamp) - T0) / NS,
                    imu_heading(imu),
                    dev.vector.x,
                    dev.vector.y,
                    imu.orientation_covariance[8],
                )
            )
    return np.array(rows), lateness, dropped, widest


def peak(values):
    return float(np.max(values)) if len(values) else 0.0


def errors(rows):
    """|output − core| of heading, α*, x1 at each output's stamp."""
    t = rows[:, 0]
    lat_first = latitude(FIRST_STATE_S)
    shifted = Circulation(V, PSI0 - W * FIRST_STATE_S, W, start_time=0.0)
    ref = simulate(PARAMS, shifted, lat_first, DURATION_S, 0.1, start="zero")
    i = np.rint((t - FIRST_STATE_S) * 10).astype(int)
    np.testing.assert_allclose(ref.t[i], t - FIRST_STATE_S, atol=1e-9)
    alpha_star = []
    for ts in t:
        v = SCENARIO.velocity(ts)
        alpha_star.append(velocity_deviation(MotionInput(latitude(ts), v.v_east, v.v_north), PARAMS))
    d_heading = np.abs([wrap_angle(x) for x in rows[:, 1] - ref.heading_corrected[i]])
    return d_heading, np.abs(rows[:, 2] - np.array(alpha_star)), np.abs(rows[:, 3] - ref.x[0, i]), ref


def test_late_and_dropped_inputs_give_outputs_right_or_flagged():
    pipe = CompassPipeline(PipelineConfig(output_time="state", start="zero", publish_true_heading=False))
    rows, lateness, dropped, widest = deliver(pipe)
    # The measured conditions are there: samples up to 4.9 s late (beyond input_timeout_s = 2 s, the
    # old trigger, and beyond the 2.5 s delay), dropped by the full queue, ticks up to 3.2 s apart.
    assert lateness >= 4.5 and dropped > 300 and widest >= 3.0
    t = rows[:, 0]
    assert t[0] == pytest.approx(FIRST_STATE_S, abs=1e-9)
    assert np.all(np.diff(t) > 0.05)  # no duplicate or backward stamps (grid 0.1 s)
    d_heading, d_alpha_star, d_x1, ref = errors(rows)
    assert np.abs(ref.x[0]).max() > 3e-3  # a ballistic deviation of ~15' to get right
    flagged = rows[:, 4] >= FLAGGED_VARIANCE
    ok = ~flagged
    report = (
        f"{flagged.sum()} of {len(rows)} flagged; unflagged max |d heading| {peak(d_heading[ok]):.2e}, "
        f"|d alpha*| {peak(d_alpha_star[ok]):.2e}, |d x1| {peak(d_x1[ok]):.2e}; flagged max "
        f"|d alpha*| {peak(d_alpha_star[flagged]):.2e}, |d x1| {peak(d_x1[flagged]):.2e}"
    )
    print(report)
    # Every output is within tolerance of the core or flagged ...
    assert d_alpha_star[ok].max() < TOL_ALPHA_STAR, report
    assert d_x1[ok].max() < TOL_X1, report
    assert d_heading[ok].max() < TOL_HEADING, report
    # ... and the flags were needed: flagged outputs are off by far more (extrapolated motion).
    assert peak(d_alpha_star[flagged]) > 100 * TOL_ALPHA_STAR and peak(d_x1[flagged]) > TOL_X1, report
    # Only overload phases are flagged (their ticks lag by up to 2.5 s), and after each the state was
    # re-integrated on the late samples: later outputs are right, not just flagged for good.
    in_overload = np.array([overloaded(s + 2.5) or overloaded(s) for s in t])
    assert not np.any(flagged & ~in_overload)
    assert np.all(ok[t > OVERLOAD_S[-1][1]])
    diag = {kv.key: kv.value for kv in pipe.diagnostics(T0 + int(DURATION_S * NS)).status[0].values}
    assert diag["reintegrations"] == str(len(OVERLOAD_S)) and diag["reintegrations_abandoned"] == "0"
    assert int(diag["unsupported_outputs"]) == flagged.sum()


def test_on_time_delivery_of_the_same_scenario_is_all_right_and_unflagged():
    """The same run without the overload: nothing flagged, the same tolerances hold (the baseline)."""
    rows, lateness, dropped, _ = deliver(
        CompassPipeline(PipelineConfig(output_time="state", start="zero")), late=False
    )
    assert lateness == 0.0 and dropped == 0
    d_heading, d_alpha_star, d_x1, _ = errors(rows)
    assert np.all(rows[:, 4] < FLAGGED_VARIANCE)
    assert len(rows) == int(DURATION_S * 10) + 1 - 45  # every tick from the first output on
    assert d_alpha_star.max() < TOL_ALPHA_STAR and d_x1.max() < TOL_X1 and d_heading.max() < TOL_HEADING


def test_stamps_in_another_time_base_are_mapped_not_mistaken_for_late():
    """A driver stamping in GPS time (18 s ahead of the node's UTC clock): every sample 'arrives' 18 s
    before its stamp. The time base is the best agreement of stamp and receive time (−18 s here), so the
    compass is exactly the on-time one: same stamps (node clock), same values, nothing flagged."""

    def run(stamp_offset_ns):
        pipe, rows = CompassPipeline(PipelineConfig(output_time="state")), []
        for k in range(601):
            now = T0 + k * NS // 10
            v = SCENARIO.velocity(k / 10)
            pipe.on_fix(fix_message(now + stamp_offset_ns, latitude(k / 10)), now)
            pipe.on_vel(vel_message(now + stamp_offset_ns, v.v_east, v.v_north), now)
            out = dict((topic, m) for topic, m in pipe.tick(now) if topic != TOPIC_DIAGNOSTICS)
            if TOPIC_HEADING in out:
                imu, dev = out[TOPIC_HEADING], out[TOPIC_DEVIATION]
                stamp, variance = stamp_to_ns(imu.header.stamp), imu.orientation_covariance[8]
                rows.append((stamp, imu_heading(imu), dev.vector.x, dev.vector.y, variance))
        return rows, pipe

    on_time, _ = run(0)
    gps, pipe = run(18 * NS)
    assert len(on_time) == 601 - 45
    assert gps == on_time
    assert all(row[4] < FLAGGED_VARIANCE for row in gps)
    diag = {kv.key: kv.value for kv in pipe.diagnostics(T0 + 60 * NS).status[0].values}
    assert diag["vel_stamp_offset_s"] == diag["fix_stamp_offset_s"] == "-18.000"
