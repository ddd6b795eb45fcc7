"""Present-time outputs of the ROS-free sensor (issue 7 §1), against an independent truth.

Truth at clock time t: ψ(t) of the exact scenario plus α(t) of the core integrated offline
(:func:`gyrocompass_sim.core.simulate`, RK4 at 0.05 s) on the exact motion from the same steady start.
The sensor sees only 10 Hz samples of that motion (fix latitude, ENU velocity), integrates its state
2.5 s behind the clock on a centred fit, and predicts to the tick's time. Manoeuvres start at 120 s on
an eastward course (v_N = 0: the steady start is exactly stationary, so the sensor's start, 2 s in,
and simulate's, at 0, are the same state).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gyrocompass_sim.core import EarthConstants, resolve, simulate, wrap_angle
from gyrocompass_sim.core.motion import Scenario
from gyrocompass_sim.core.scenarios import ScenarioSpec, ShipTrack
from gyrocompass_sim.sensor.compass import CompassSensor
from gyrocompass_sim.sensor.config import PipelineConfig
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample

MANOEUVRE_S = 120.0
DURATION_S = 420.0
EXCLUDED_S = 1.0  # after a turn starts or ends, the newest sample cannot know of it yet
RMS_LIMIT_DEG = 0.02
MAX_LIMIT_DEG = 0.05

CASES = {
    "turn_1dps": ScenarioSpec(
        "course-change", 15.0, 90.0, math.radians(1.0), final_course_deg=200.0, start_time_s=MANOEUVRE_S
    ),
    "turn_3dps": ScenarioSpec(
        "course-change", 15.0, 90.0, math.radians(3.0), final_course_deg=330.0, start_time_s=MANOEUVRE_S
    ),
    "speed_change": ScenarioSpec(
        "speed-change", 15.0, 0.0, final_speed_mps=5.0, acceleration_mps2=0.1, start_time_s=MANOEUVRE_S
    ),
    "steady": ScenarioSpec("steady", 15.0, 45.0),
}


@dataclass
class Run:
    """Published heading and truth at the output stamps [s, rad], and the excluded mask."""

    t: np.ndarray
    error: np.ndarray
    stamp_minus_clock: np.ndarray
    excluded: np.ndarray
    flagged: int


def breakpoints(spec: ScenarioSpec, scenario: Scenario) -> list[float]:
    """Times a kink in the velocity happens (a turn or speed change starting or ending) [s]."""
    if spec.scenario == "steady":
        return []
    if spec.scenario == "course-change":
        turn = abs(wrap_angle(math.radians(spec.final_course_deg - spec.course_deg)))
        return [spec.start_time_s, spec.start_time_s + turn / abs(spec.turn_rate_rad_s)]
    return [
        spec.start_time_s,
        spec.start_time_s + abs(spec.final_speed_mps - spec.speed_mps) / spec.acceleration_mps2,
    ]


def run(
    spec: ScenarioSpec,
    latitude_deg: float,
    rate_hz: float = 10.0,
    noise_mps: float = 0.0,
    output_time: str = "present",
    seed: int = 1,
    samples_ahead_s: float = 0.0,
) -> Run:
    scenario = spec.build()
    latitude = math.radians(latitude_deg)
    params = resolve("roitenberg1964", math.radians(60.0))
    config = PipelineConfig(
        correction="off", output_time=output_time, start="steady", input_timeout_s=max(2.0, 2.5 / rate_hz)
    )
    sensor = CompassSensor(config)
    track = ShipTrack(scenario, latitude, 0.0, EarthConstants().radius)
    rng = np.random.default_rng(seed)
    sample_ns = int(round(NS / rate_hz))
    tick_ns = NS // 10
    stamps, published, flags = [], [], 0
    next_sample = 0
    for k in range(int(DURATION_S * 10) + 1):
        now = k * tick_ns
        while next_sample <= now + samples_ahead_s * NS:
            ts = next_sample / NS
            track.advance(ts)
            v = scenario.velocity(ts)
            ve, vn = v.v_east, v.v_north
            if noise_mps:
                ve, vn = ve + noise_mps * rng.standard_normal(), vn + noise_mps * rng.standard_normal()
            sensor.take_fix(FixSample(next_sample, track.latitude), next_sample)
            sensor.take_velocity(VelSample(next_sample, ve, vn), INPUT_VEL, next_sample)
            next_sample += sample_ns
        out = sensor.tick(now).heading
        if out is not None:
            if out.supported:
                stamps.append(out.stamp_ns)
                published.append((out.stamp_ns - now, out.heading))
            else:
                flags += 1
    t = np.array(stamps) / NS
    sim = simulate(params, scenario, latitude, DURATION_S, 0.05, start="steady", max_step=0.05)
    alpha = np.interp(t, sim.t, np.unwrap(sim.alpha))
    course = np.array([math.atan2(scenario.velocity(ti).v_east, scenario.velocity(ti).v_north) for ti in t])
    heading = np.array([h for _, h in published])
    error = np.array([wrap_angle(h - c - a) for h, c, a in zip(heading, course, alpha, strict=True)])
    excluded = np.zeros(t.shape, dtype=bool)
    for b in breakpoints(spec, scenario):
        excluded |= (t >= b) & (t < b + EXCLUDED_S)
    return Run(t, error, np.array([d for d, _ in published]) / NS, excluded, flags)


def figures(r: Run) -> tuple[float, float, float]:
    """RMS and max |error| outside the excluded seconds, max inside them [deg]."""
    inside = np.degrees(np.abs(r.error[~r.excluded]))
    out = np.degrees(np.abs(r.error[r.excluded])) if r.excluded.any() else np.zeros(1)
    return float(np.sqrt(np.mean(inside**2))), float(np.max(inside)), float(np.max(out))


@pytest.mark.parametrize("latitude_deg", [60.0, 80.0])
@pytest.mark.parametrize("case", list(CASES))
def test_present_heading_matches_truth_noise_free_10hz(case: str, latitude_deg: float) -> None:
    r = run(CASES[case], latitude_deg)
    rms, peak, at_kinks = figures(r)
    print(
        f"{case} {latitude_deg:g} deg: rms {rms:.4f} deg, max {peak:.4f} deg, first second {at_kinks:.4f} deg"
    )
    assert r.flagged == 0
    assert r.t.size > 0.98 * DURATION_S * 10
    assert np.all(r.stamp_minus_clock == 0.0)  # every heading is for, and stamped, its tick
    assert rms <= RMS_LIMIT_DEG
    assert peak <= MAX_LIMIT_DEG


@pytest.mark.parametrize("case", ["turn_3dps", "speed_change"])
def test_ticks_catching_up_behind_the_samples_are_for_their_own_time(case: str) -> None:
    """A sim-time node ticks the grid points of a coarse /clock step after the samples of the whole
    step are in (samples up to 1 s after the tick): each output is still for its own tick, as
    accurate as in step with the samples (the fit around the tick knows the motion there)."""
    r = run(CASES[case], 60.0, samples_ahead_s=1.0)
    rms, peak, _ = figures(r)
    print(f"{case}, samples 1 s ahead of the ticks: rms {rms:.4f} deg, max {peak:.4f} deg")
    assert np.all(r.stamp_minus_clock == 0.0)
    assert rms <= RMS_LIMIT_DEG
    assert peak <= MAX_LIMIT_DEG


def test_state_time_outputs_lag_the_present_in_a_turn() -> None:
    """The old behaviour (output_time: state), kept for offline study: every output stamped 2.5 s behind
    its tick. Read as a sensor on arrival (against the truth at the tick's time) it is off by the turn
    over 2.5 s: 2.5° at 1°/s (the figure of the issue, 2.54°)."""
    r = run(CASES["turn_1dps"], 60.0, output_time="state")
    assert np.allclose(r.stamp_minus_clock, -2.5)
    spec = CASES["turn_1dps"]
    start, end = breakpoints(spec, spec.build())
    at_tick = r.t + 2.5
    in_turn = (at_tick > start + 8.0) & (at_tick < end - 1.0)
    scenario = spec.build()
    course_at_tick = np.array(
        [math.atan2(scenario.velocity(t).v_east, scenario.velocity(t).v_north) for t in at_tick]
    )
    course_at_stamp = np.array(
        [math.atan2(scenario.velocity(t).v_east, scenario.velocity(t).v_north) for t in r.t]
    )
    on_arrival = r.error + np.array(
        [wrap_angle(c0 - c1) for c0, c1 in zip(course_at_stamp, course_at_tick, strict=True)]
    )
    lag_deg = np.degrees(on_arrival[in_turn])
    print(
        f"state-time output on arrival in a 1 deg/s turn: {lag_deg.mean():+.3f} deg "
        f"({lag_deg.min():+.3f} .. {lag_deg.max():+.3f})"
    )
    # turning to starboard at 1°/s: the output shows the heading of 2.5 s ago, 2.5° short
    assert np.all(np.abs(np.abs(lag_deg) - 2.5) < 0.1)
    present = run(spec, 60.0)
    assert figures(present)[1] < 0.05 * np.min(np.abs(lag_deg))
