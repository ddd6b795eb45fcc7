"""The damped compass in the sensor (issue 8, node side), ROS-free: against the core's damped
simulate() on the same motion, the valve in a turn, and a run-time switch of the damping."""

from __future__ import annotations

import math

import numpy as np

from gyrocompass_sim.core import EarthConstants, simulate, wrap_angle
from gyrocompass_sim.core.damping import Valve
from gyrocompass_sim.core.scenarios import ScenarioSpec, ShipTrack
from gyrocompass_sim.sensor.compass import CompassSensor
from gyrocompass_sim.sensor.config import PipelineConfig
from gyrocompass_sim.sensor.samples import INPUT_VEL, NS, FixSample, VelSample

LAT = math.radians(60.0)
TURN = ScenarioSpec(
    "course-change", 15.0, 90.0, math.radians(1.0), final_course_deg=180.0, start_time_s=120.0
)


def drive(sensor: CompassSensor, spec: ScenarioSpec, seconds: float, on_tick=None) -> list:
    scenario = spec.build()
    track = ShipTrack(scenario, LAT, 0.0, EarthConstants().radius)
    outputs = []
    for k in range(int(seconds * 10) + 1):
        t = k * NS // 10
        track.advance(t / NS)
        v = scenario.velocity(t / NS)
        sensor.take_fix(FixSample(t, track.latitude), t)
        sensor.take_velocity(VelSample(t, v.v_east, v.v_north), INPUT_VEL, t)
        result = sensor.tick(t)
        if result.heading is not None:
            outputs.append(result.heading)
        if on_tick is not None:
            on_tick(k, sensor)
    return outputs


def test_default_node_compass_is_the_damped_oil_vessel_with_the_auto_valve():
    config = PipelineConfig()
    assert (config.damping, config.valve) == ("oil", "auto")
    params = config.compass_parameters()
    assert params.damping is not None and params.state_size == 6
    assert PipelineConfig(damping="none").compass_parameters().damping is None


def test_damped_sensor_follows_the_core_and_the_valve_closes_in_the_turn():
    """State-time outputs of the damped sensor (valve auto) against simulate() with the same damping
    and valve on the exact motion, from the same steady start; the valve closes in the turn and opens
    again the hold time after it."""
    sensor = CompassSensor(
        PipelineConfig(output_time="state", correction="off", start="steady", valve="auto")
    )
    outputs = drive(sensor, TURN, 1200.0)
    params = sensor.params
    sim = simulate(params, TURN.build(), LAT, 1200.0, 0.1, start="steady", max_step=0.1, valve=Valve("auto"))
    t = np.array([o.stamp_ns / NS for o in outputs])
    x1 = np.array([o.x1 for o in outputs])
    ref = np.interp(t, sim.t, sim.x[0])
    peak = float(np.max(np.abs(ref)))
    assert peak > 1e-3  # a real ballistic deviation
    # away from the kinks (the centred fit rounds them over its window: a transient of ~2e-4 rad in α*,
    # the same undamped) the damped state follows the core to 1 % of the peak
    away = (np.abs(t - 120.0) > 4.0) & (np.abs(t - 210.0) > 4.0)
    assert float(np.max(np.abs(x1 - ref)[away])) < 0.01 * peak + 2e-5
    valve = np.array([o.valve_open for o in outputs])
    turn_end = 120.0 + 90.0
    assert valve[t < 120.0 - 2.1].all()  # open before the turn (the centred fit sees it half a window early)
    closed = t[~valve]
    assert closed.min() < 125.0 and closed.max() > turn_end  # closed through the turn
    # reopens the hold time (300 s) after the manoeuvre ended (the fit rounds the kink over its window)
    assert abs(closed.max() - (turn_end + 300.0)) < 5.0
    assert valve[t > turn_end + 310.0].all()
    b = np.array([[o.b_ns, o.b_ew] for o in outputs])
    assert np.all(np.isfinite(b)) and np.max(np.abs(b)) > 0.0


def test_switching_damping_off_and_on_at_run_time_keeps_integrating():
    # state-time outputs: the integrated state itself is continuous (the present prediction uses the new
    # rates at once: without the oil the damped settled tilt makes the gyro precess)
    sensor = CompassSensor(PipelineConfig(correction="off", start="steady", output_time="state"))
    steady = ScenarioSpec("steady", 10.0, 30.0)
    seen = []

    def switch(k: int, s: CompassSensor) -> None:
        if k == 200:
            s.configure(s.config.replace(damping="none"))
        elif k == 400:
            s.configure(s.config.replace(damping="oil"))
        if s.latest is not None:
            seen.append((k, s.params.state_size, s.latest.alpha))

    outputs = drive(sensor, steady, 60.0, switch)
    sizes = {k: n for k, n, _ in seen}
    assert sizes[150] == 6 and sizes[300] == 4 and sizes[500] == 6
    stamps = [o.stamp_ns for o in outputs]
    assert all(b - a == NS // 10 for a, b in zip(stamps, stamps[1:], strict=False))  # no restart gap
    ks = [k for k, _, _ in seen]
    d = np.abs(np.diff(np.array([a for _, _, a in seen])))
    for switch_k in (200, 400):  # no jump: the step over the switch is like its neighbours
        j = ks.index(switch_k) - 1
        assert d[j] <= 2.0 * max(d[j - 1], d[j + 1]) + 1e-12, (switch_k, d[j - 1 : j + 2])
    assert wrap_angle(outputs[-1].heading - outputs[-1].true_heading) == outputs[-1].total_deviation
