"""The batch integrator against the scalar RK4 path of simulate(), trajectory by trajectory."""

import math

import numpy as np
import pytest

from gyrocompass_sim.core import (
    Circulation,
    Damping,
    Leg,
    LegSequence,
    ParameterError,
    SteadyCourse,
    Valve,
    course_change,
    roitenberg1964,
    simulate,
    space,
    speed_change,
)
from gyrocompass_sim.core.batch import Manoeuvre, integrate_batch, numba_available

ENGINES = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(), reason="no numba"))]
SCENARIOS = {
    "steady": SteadyCourse(12.0, math.radians(30)),
    "circulation": Circulation(15.0, math.pi / 2, 0.01745, start_time=25.0),
    # the ramp starts between grid points (30.5 s) and ends at 90.5 s: those steps are split
    "speed-change": speed_change(math.radians(10), 2.0, 14.0, 0.2, 30.5),
    "course-change": course_change(10.0, math.radians(350), math.radians(80), math.radians(2), 15.0),
}
PSD = 1e-6  # N²·m²·s on M_z


def mixed_cases():
    cases = []
    for params in (roitenberg1964(math.radians(60)), space()):
        for name, scenario in SCENARIOS.items():
            for lat_deg in (60.0, 80.0):
                # noise with the off-grid breakpoints would split a held draw (see batch docstring)
                psd = 0.0 if name == "speed-change" else PSD
                cases.append((params, math.radians(lat_deg), scenario, psd))
    return cases


@pytest.mark.parametrize("engine", ENGINES)
def test_batch_equals_the_scalar_rk4_path_on_mixed_cases(engine):
    cases = mixed_cases()
    duration, step = 300.0, 1.0
    result = integrate_batch(
        [c[0] for c in cases],
        [c[1] for c in cases],
        [c[2] for c in cases],
        duration,
        step,
        torque_psd=[(0.0, 0.0, c[3], 0.0) for c in cases],
        seed=list(range(len(cases))),
        threshold=math.radians(0.5 / 60),
        record_interval=10.0,
        engine=engine,
    )
    assert not result.failed.any()
    recorded = result.record_x()
    for i, (params, lat, scenario, psd) in enumerate(cases):
        ref = simulate(
            params, scenario, lat, duration, step, max_step=step, torque_psd=(0, 0, psd, 0), seed=i
        )
        np.testing.assert_allclose(recorded[:, :, i].T, ref.x[:, ::10], rtol=0, atol=1e-12)
        final = np.array([ref.alpha[-1], ref.beta[-1], ref.gamma[-1], ref.delta[-1], ref.latitude[-1]])
        np.testing.assert_allclose(result.state[:, i], final, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.x_final[:, i], ref.x[:, -1], rtol=0, atol=1e-12)
        x1 = ref.x[0]
        assert result.max_abs_x1[i] == pytest.approx(np.max(np.abs(x1)), abs=1e-12)
        assert result.rms_x1[i] == pytest.approx(np.sqrt(np.mean(x1**2)), abs=1e-12)
        assert result.max_abs_alpha_star[i] == pytest.approx(np.max(np.abs(ref.alpha_star)), abs=1e-12)
        above = np.count_nonzero(np.abs(x1[1:]) > result.threshold) * step
        assert result.time_above[i] == pytest.approx(above, abs=step)  # a sample at the threshold may flip


def test_manoeuvre_reproduces_the_scenarios():
    for scenario in SCENARIOS.values():
        manoeuvre = Manoeuvre.from_scenario(scenario)
        assert manoeuvre.breakpoints(400.0) == pytest.approx(scenario.breakpoints(400.0))
        for t in np.linspace(0.0, 400.0, 161):
            a, b = manoeuvre.velocity(float(t)), scenario.velocity(float(t))
            assert (a.v_east, a.v_north, a.a_east, a.a_north) == pytest.approx(
                (b.v_east, b.v_north, b.a_east, b.a_north), abs=1e-12
            )


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_kernel_trigonometry_is_accurate_to_rounding():
    from gyrocompass_sim.core import _batch_kernel as kernel

    for x in np.concatenate([np.linspace(-40.0, 40.0, 4001), [0.0, 1e-300, math.pi / 4, 1e4 + 0.3]]):
        s, c = kernel.sincos(float(x))
        assert abs(s - math.sin(x)) <= 4e-16 * max(1.0, abs(x) / 100) and abs(c - math.cos(x)) <= 4e-16
    rng = np.random.default_rng(0)
    for y, x in rng.normal(scale=[[3.0, 3.0]], size=(2000, 2)).tolist() + [
        [0.0, 1.0],
        [1.0, 0.0],
        [-1.0, -1e-9],
    ]:
        assert abs(kernel.atan2(y, x) - math.atan2(y, x)) <= 5e-16


@pytest.mark.parametrize("engine", ENGINES)
def test_a_failing_trajectory_is_recorded_and_the_rest_completes(engine):
    params = roitenberg1964(math.radians(60))
    # steaming north at 20 m/s from 84.99°: the latitude limit of 85° is crossed after ~56 s
    result = integrate_batch(
        params,
        [math.radians(84.99), math.radians(60)],
        Manoeuvre.steady(20.0, 0.0),
        120.0,
        1.0,
        engine=engine,
    )
    assert result.failed.tolist() == [True, False]
    assert "latitude" in result.failure[0] and result.failure[1] is None
    t_fail = float(result.failure[0].split("t = ")[1].split(" s")[0])
    assert t_fail == pytest.approx(math.radians(0.01) * params.earth.radius / 20.0, abs=1.5)


def test_bad_batch_input_names_the_input():
    params = roitenberg1964(math.radians(60))
    with pytest.raises(ParameterError, match="duration"):
        integrate_batch(params, 1.0, Manoeuvre(), 10.5, 1.0)
    with pytest.raises(ParameterError, match="latitude"):
        integrate_batch(params, math.radians(86), Manoeuvre(), 10.0, 1.0)
    with pytest.raises(ParameterError, match="manoeuvre has 2 entries"):
        integrate_batch(params, [0.1, 0.2, 0.3], [Manoeuvre(), Manoeuvre()], 10.0, 1.0)


@pytest.mark.skipif(not numba_available(), reason="no numba")
@pytest.mark.parametrize("name", list(SCENARIOS))
def test_compiled_simulate_equals_simulate(name):
    from gyrocompass_sim.core.batch import simulate_compiled

    params = roitenberg1964(math.radians(70))
    lat = math.radians(70)
    for options in ({}, {"max_step": 0.7, "start": "steady"}, {"fixed_latitude": True}):
        ref = simulate(params, SCENARIOS[name], lat, 1200.0, 10.0, **options)
        fast = simulate_compiled(params, SCENARIOS[name], lat, 1200.0, 10.0, **options)
        np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.alpha, ref.alpha, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.latitude, ref.latitude, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fast.delta_star, ref.delta_star, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(fast.t, ref.t)
    # where it does not apply it declines, and the caller uses simulate()
    assert simulate_compiled(params, SCENARIOS[name], lat, 100.0, 10.0, model="linear") is None
    assert simulate_compiled(params, SCENARIOS[name], lat, 100.0, 10.0, torque_psd=(0, 0, 1e-6, 0)) is None
    assert simulate_compiled(params, SCENARIOS[name], lat, 100.0, 10.0, damping=1.0) is None


def test_theory_does_not_import_scipy_or_the_bag_modules():
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}

    code = (
        "import sys; from gyrocompass_sim.cli import main; main(['theory', '--latitude-deg', '60']); "
        "heavy = ('scipy', 'gyrocompass_sim.bag', 'rclpy', 'numba'); "
        "print(sorted(m for m in sys.modules if m.startswith(heavy)))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("engine", ENGINES)
def test_a_trajectory_does_not_depend_on_its_place_in_the_batch(engine):
    """Bitwise: alone (the compiled loop's scalar remainder) or inside a batch (its vector body)."""
    kinds = [Manoeuvre.from_scenario(s) for s in SCENARIOS.values()]
    n = 13
    params = [roitenberg1964(math.radians(60)) if i % 3 else space() for i in range(n)]
    lats = list(np.radians(np.linspace(50, 80, n)))
    mans = [kinds[i % 4] for i in range(n)]
    psd = [(0.0, 0.0, PSD if i % 2 else 0.0, 0.0) for i in range(n)]
    full = integrate_batch(params, lats, mans, 120.0, 1.0, torque_psd=psd, seed=list(range(n)), engine=engine)
    for i in range(n):
        one = integrate_batch(
            params[i], lats[i], mans[i], 120.0, 1.0, torque_psd=psd[i], seed=i, engine=engine
        )
        assert np.array_equal(one.state[:, 0], full.state[:, i])
        assert np.array_equal(one.x_final[:, 0], full.x_final[:, i])
        assert (one.max_abs_x1[0], one.rms_x1[0]) == (full.max_abs_x1[i], full.rms_x1[i])


LEGS = LegSequence(
    8.0,
    math.radians(20),
    (
        Leg(math.radians(20), 8.0, hold=40.0),
        # course and speed change together; the turn ends off the grid (55° at 1.3°/s: 42.3 s)
        Leg(math.radians(75), 14.0, hold=30.0, turn_rate=math.radians(1.3), acceleration=0.25),
        Leg(math.radians(300), 6.0, turn_rate=math.radians(2.0), acceleration=0.15),
    ),
)


def damped_cases():
    """Both presets with the oil vessel (and one with tilt damping and the geometric driver), every
    manoeuvre and the legs, valve open, auto and closed."""
    oil = Damping()
    tilt = Damping(k_ns=0.5, k_ew=0.3, tau=600.0, k_t=0.2, driver="geometric")
    cases = []
    for params in (roitenberg1964(math.radians(60)).with_damping(oil), space().with_damping(tilt)):
        for name, scenario in {**SCENARIOS, "legs": LEGS}.items():
            for valve in ("open", "auto", "closed"):
                psd = PSD if name in ("steady", "circulation") else 0.0
                cases.append((params, math.radians(70), scenario, Valve(valve), psd))
    return cases


@pytest.mark.parametrize("engine", ENGINES)
def test_damped_batch_equals_the_scalar_damped_path(engine):
    cases = damped_cases()
    duration, step = 600.0, 1.0
    result = integrate_batch(
        [c[0] for c in cases],
        [c[1] for c in cases],
        [c[2] for c in cases],
        duration,
        step,
        valve=[c[3] for c in cases],
        torque_psd=[(0.0, 0.0, c[4], 0.0) for c in cases],
        seed=list(range(len(cases))),
        record_interval=20.0,
        engine=engine,
    )
    assert result.state.shape == (7, len(cases)) and not result.failed.any()
    recorded = result.record_x()
    for i, (params, lat, scenario, valve, psd) in enumerate(cases):
        ref = simulate(
            params,
            scenario,
            lat,
            duration,
            step,
            max_step=step,
            valve=valve,
            torque_psd=(0, 0, psd, 0),
            seed=i,
        )
        np.testing.assert_allclose(recorded[:, :, i].T, ref.x[:, ::20], rtol=0, atol=1e-12)
        final = [ref.alpha[-1], ref.beta[-1], ref.gamma[-1], ref.delta[-1], ref.b_ns[-1], ref.b_ew[-1]]
        np.testing.assert_allclose(result.state[:6, i], final, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.state[6, i], ref.latitude[-1], rtol=0, atol=1e-14)
        assert result.max_abs_x1[i] == pytest.approx(np.max(np.abs(ref.x[0])), abs=1e-12)
        flowed = abs(result.state[4, i] - ref.b_ns[0])
        if valve.mode == "closed":  # the oil is frozen (D.2)
            assert flowed == 0.0
        elif (
            valve.mode == "open"
            and params.damping.driver == "apparent"
            and scenario is not SCENARIOS["steady"]
        ):
            assert flowed > 1e-5  # it flows toward the manoeuvre's apparent vertical


@pytest.mark.parametrize("engine", ENGINES)
def test_legs_in_the_batch_equal_the_scalar_path(engine):
    """A sequence of three legs (simultaneous course and speed ramps, breakpoints off the grid) in the
    batch beside the other manoeuvres, undamped and damped in one batch (zero oil for the undamped)."""
    undamped = roitenberg1964(math.radians(60))
    damped = undamped.with_damping(Damping())
    params = [undamped, damped, space(), undamped]
    scenarios = [LEGS, LEGS, LEGS, SCENARIOS["circulation"]]
    lats = [math.radians(v) for v in (55.0, 65.0, 75.0, 60.0)]
    duration = 400.0
    result = integrate_batch(params, lats, scenarios, duration, 1.0, record_interval=5.0, engine=engine)
    assert LEGS.breakpoints(duration) and any(b != round(b) for b in LEGS.breakpoints(duration))
    recorded = result.record_x()
    for i, (p, scenario, lat) in enumerate(zip(params, scenarios, lats, strict=True)):
        ref = simulate(p, scenario, lat, duration, 1.0, max_step=1.0)
        np.testing.assert_allclose(recorded[:, :, i].T, ref.x[:, ::5], rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.state[-1, i], ref.latitude[-1], rtol=0, atol=1e-14)
        if p.damping is None:
            assert result.state[4, i] == 0.0 and result.state[5, i] == 0.0


@pytest.mark.skipif(not numba_available(), reason="no numba")
def test_batch_settle_time_is_the_iso_rule_on_the_scalar_run():
    from gyrocompass_sim.core import MotionInput, iso_settling, zero_start
    from gyrocompass_sim.core.damping import oil_at_rest

    params = roitenberg1964(math.radians(60)).with_damping(Damping())
    lat, scenario = math.radians(60), SteadyCourse(10.0, 0.0)
    errors = [math.radians(v) for v in (10.0, 30.0, -20.0)]
    duration = 8 * 3600.0
    v = scenario.velocity(0.0)
    motion = MotionInput(lat, v.v_east, v.v_north)
    four = zero_start(motion, params)
    starts = np.array([[*oil_at_rest((four[0] + e, *four[1:]), motion, params), lat] for e in errors]).T
    result = integrate_batch(params, lat, scenario, duration, 1.0, initial_state=starts, settle=True)
    for i, e in enumerate(errors):
        ref = simulate(params, scenario, lat, duration, 60.0, initial_heading_error=e)
        expected = iso_settling(ref.t, ref.x[0]).settle_time
        assert expected is not None and 3 * 3600 <= expected <= 6 * 3600
        assert result.settle_time[i] == expected


@pytest.mark.skipif(not numba_available(), reason="no numba to build with")
@pytest.mark.parametrize("name", [*SCENARIOS, "legs"])
def test_ahead_of_time_simulate_equals_simulate(aot_dir, monkeypatch, name):
    from gyrocompass_sim.core import batch
    from gyrocompass_sim.core._aot_build import load

    monkeypatch.setattr(batch, "_AOT", [load(aot_dir)])
    assert batch.aot_module() is not None
    params, lat = roitenberg1964(math.radians(70)), math.radians(70)
    scenario = LEGS if name == "legs" else SCENARIOS[name]
    for options in ({}, {"max_step": 0.7, "start": "steady"}, {"fixed_latitude": True}):
        ref = simulate(params, scenario, lat, 1200.0, 10.0, **options)
        fast = batch.simulate_compiled(params, scenario, lat, 1200.0, 10.0, **options)
        np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.alpha, ref.alpha, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.latitude, ref.latitude, rtol=0, atol=1e-14)
        np.testing.assert_allclose(fast.v_north, ref.v_north, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(fast.t, ref.t)


@pytest.mark.skipif(not numba_available(), reason="no numba to build with")
def test_simulate_with_the_ahead_of_time_module_does_not_import_numba(aot_dir, tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    env = {
        **os.environ,
        "PYTHONPATH": str(Path(__file__).resolve().parent.parent),
        "GYROCOMPASS_AOT_DIR": str(aot_dir),
    }
    out = tmp_path / "run.csv"
    code = (
        "import sys; from gyrocompass_sim.cli import main; "
        f"main(['simulate', '--latitude-deg', '60', '--scenario', 'circulation', '--duration', '3600', "
        f"'--output', {str(out)!r}]); "
        "print(sorted(m for m in sys.modules if m.startswith(('numba', 'scipy'))))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=env)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"
    rows = np.genfromtxt(out, delimiter=",", names=True)
    ref = simulate(roitenberg1964(math.radians(60)), Circulation(), math.radians(60), 3600.0, 10.0)
    np.testing.assert_array_equal(rows["t_s"], ref.t)
    np.testing.assert_allclose(rows["x1_rad"], ref.x[0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rows["alpha_rad"], ref.alpha, rtol=0, atol=1e-12)


@pytest.mark.parametrize("engine", ENGINES)
def test_steps_with_large_stage_increments_equal_the_scalar_path(engine):
    """Strong random torque on M_z over 10-s steps: δ moves more than the kernel's MAX_ROT within a
    step, so those steps are redone with every sine afresh; beside them, torque-free trajectories take
    the fast path. Undamped and damped."""
    from gyrocompass_sim.core.batch import MAX_ROT

    undamped = roitenberg1964(math.radians(60))
    params = [undamped, undamped.with_damping(Damping()), undamped]
    psd = [(0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 1.0, 0.0), (0.0, 0.0, 0.0, 0.0)]
    scenario = Circulation(10.0, 0.0, math.radians(1.0))
    lat, duration, step = math.radians(60), 40.0, 10.0
    result = integrate_batch(
        params,
        lat,
        scenario,
        duration,
        step,
        torque_psd=psd,
        seed=[3, 4, 5],
        record_interval=step,
        engine=engine,
    )
    assert not result.failed.any()
    recorded = result.record_x()
    for i, p in enumerate(params):
        ref = simulate(p, scenario, lat, duration, step, max_step=step, torque_psd=psd[i], seed=3 + i)
        if i < 2:
            assert np.max(np.abs(np.diff(ref.delta))) > 2 * MAX_ROT  # the fallback is taken
        np.testing.assert_allclose(recorded[:, :, i].T, ref.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.state[-1, i], ref.latitude[-1], rtol=0, atol=1e-14)
