"""CompassPipeline driven by real ROS message objects and clock values (no spinning, no DDS traffic).

Every expectation comes from the physics core (simulate, steady_start, equilibrium, (6.9)) or from
closed-form relations, never from recorded outputs of the pipeline itself.
"""

import math
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = "20"

import pytest

pytest.importorskip("rclpy")

import numpy as np  # noqa: E402
import pynmea2  # noqa: E402
from scipy.linalg import expm  # noqa: E402

from gyrocompass_sim.core import (  # noqa: E402
    Circulation,
    MotionInput,
    ParameterError,
    RealTimeStepper,
    SteadyCourse,
    fixed_foundation,
    resolve,
    simulate,
    steady_start,
    velocity_deviation,
    wrap_angle,
    zero_start,
)
from gyrocompass_sim.rosmsg.contract import (  # noqa: E402  # noqa: E402
    TOPIC_DEVIATION,
    TOPIC_DIAGNOSTICS,
    TOPIC_HEADING,
    TOPIC_TRUE,
    UNKNOWN_VARIANCE,
    fix_message,
    heading_to_yaw,
    imu_heading,
    imu_message,
    odom_message,
    stamp_to_ns,
    vel_message,
)
from gyrocompass_sim.rosmsg.pipeline import CompassPipeline  # noqa: E402
from gyrocompass_sim.sensor import nmea  # noqa: E402
from gyrocompass_sim.sensor.accel import AccelerationEstimator  # noqa: E402
from gyrocompass_sim.sensor.config import PipelineConfig, validate_parameter  # noqa: E402


class THS(pynmea2.TalkerSentence):
    """$--THS (NMEA 0183 v4): true heading and mode indicator; pynmea2 1.19 lacks it. Declaring the
    fields registers it with pynmea2, which still frames the sentence and verifies the checksum."""

    fields = (("Heading", "heading", float), ("Mode indicator", "mode_ind"))


NS = 1_000_000_000
T0 = 1_000 * NS
LAT = math.radians(60.0)
PARAMS = resolve("roitenberg1964", math.radians(60.0))
R = PARAMS.earth.radius
ARCMIN = math.radians(1.0 / 60.0)
DELAY_S = 2.5  # accel_window_s / 2 + input_latency_s with the defaults (4 s, 0.5 s)
HALF_WINDOW_S = 2.0  # accel_window_s / 2 with the default 4 s


def first_tick(tick_hz, first_sample_s=0.0, delay_s=DELAY_S, half_window_s=HALF_WINDOW_S):
    """Index k of the first tick (at k / tick_hz s after T0) that produces an output, by the start policy:
    the state time (tick − delay) must lie at least half a fit window after the first velocity sample
    (the window centred on it is covered on both sides; the fit there is ready for every sampling
    used here: ≥ 5 samples spanning ≥ 4 s)."""
    return math.ceil((first_sample_s + half_window_s + delay_s) * tick_hz - 1e-9)


def first_state_s(tick_hz, first_sample_s=0.0, delay_s=DELAY_S, half_window_s=HALF_WINDOW_S):
    """The state time [s after T0] of the first output: that of :func:`first_tick`."""
    return first_tick(tick_hz, first_sample_s, delay_s, half_window_s) / tick_hz - delay_s


def feed(pipe, t_ns, lat, ve, vn, receive_ns=None):
    rx = t_ns if receive_ns is None else receive_ns
    pipe.on_fix(fix_message(t_ns, lat), rx)
    pipe.on_vel(vel_message(t_ns, ve, vn), rx)


def topic(outputs, name):
    return [m for t, m in outputs if t == name]


def diag_values(array):
    return {kv.key: kv.value for kv in array.status[0].values}


def run_scenario(pipe, scenario, seconds, sample_hz=10, tick_hz=10, lat0=LAT, t0=T0, odom=False):
    """Feed the scenario (latitude by φ' = v_N/R) and tick; returns all outputs."""
    outputs = []
    lat, k_s, t_prev = lat0, 0, 0.0
    for k in range(int(round(seconds * tick_hz)) + 1):
        t = k / tick_hz
        while k_s / sample_hz <= t + 1e-9:
            ts = k_s / sample_hz
            v_prev, v = scenario.velocity(t_prev), scenario.velocity(ts)
            lat += 0.5 * (v_prev.v_north + v.v_north) * (ts - t_prev) / R
            t_prev = ts
            tn = t0 + int(round(ts * NS))
            pipe.on_fix(fix_message(tn, lat), tn)
            if odom:
                speed2 = v.v_east**2 + v.v_north**2
                rate = (v.v_north * v.a_east - v.v_east * v.a_north) / speed2
                pipe.on_odom(odom_message(tn, v.course, v.v_east, v.v_north, rate), tn)
            else:
                pipe.on_vel(vel_message(tn, v.v_east, v.v_north), tn)
            k_s += 1
        outputs.extend(pipe.tick(t0 + int(round(t * NS))))
    return outputs


def stamps_s(msgs, t_origin=T0):
    return np.array([(stamp_to_ns(m.header.stamp) - t_origin) / NS for m in msgs])


def sample(result, t):
    """Index of time t [s] in a simulate() result sampled every 0.1 s."""
    i = int(round(t * 10))
    assert abs(result.t[i] - t) < 1e-6
    return i


# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("course_deg", [30.0, 270.0, 359.9, 0.1])
@pytest.mark.parametrize("correction", ["auto", "off"])
def test_steady_course_heading_alpha_star_yaw_and_covariance_match_core(course_deg, correction):
    course, speed = math.radians(course_deg), 10.0
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none", correction=correction))
    outputs = run_scenario(pipe, SteadyCourse(speed, course), 20.0)
    headings, devs, trues = (
        topic(outputs, TOPIC_HEADING),
        topic(outputs, TOPIC_DEVIATION),
        topic(outputs, TOPIC_TRUE),
    )
    # Ticks 0..200 (10 Hz over 20 s); outputs from the first tick the start policy allows.
    assert len(headings) == len(devs) == len(trues) == 201 - first_tick(10)
    # The pipeline's first state time is t_first (T0 + 2 s), its latitude propagated along v_N from T0.
    t_first = first_state_s(10)
    assert stamps_s(headings)[0] == pytest.approx(t_first, abs=1e-9)
    lat_start = LAT + speed * math.cos(course) * t_first / R
    ref = simulate(
        PARAMS, SteadyCourse(speed, course), lat_start, 20.0 - DELAY_S - t_first, 0.1, start="steady"
    )
    ts = stamps_s(headings) - t_first
    np.testing.assert_allclose(stamps_s(devs), stamps_s(headings))
    for msg, dev, true, t in zip(headings, devs, trues, ts, strict=True):
        i = sample(ref, t)
        expected = ref.heading_corrected[i] if correction == "auto" else ref.heading_indicated[i]
        heading = imu_heading(msg)
        assert 0.0 <= heading < 2 * math.pi
        assert abs(wrap_angle(heading - expected)) < 1e-9
        yaw = 2.0 * math.atan2(msg.orientation.z, msg.orientation.w)
        assert abs(wrap_angle(yaw - (math.pi / 2 - expected))) < 1e-9
        assert -math.pi < heading_to_yaw(heading) <= math.pi
        assert dev.vector.x == pytest.approx(ref.alpha_star[i], abs=1e-12)
        assert dev.vector.y == pytest.approx(ref.x[0, i], abs=1e-9)
        assert dev.vector.z == pytest.approx(wrap_angle(expected - course), abs=1e-9)
        assert abs(wrap_angle(imu_heading(true) - course)) < 1e-12
        static = (math.radians(0.25) / math.cos(ref.latitude[i])) ** 2
        assert msg.orientation_covariance[8] == pytest.approx(static, rel=1e-9)
        assert msg.orientation_covariance[0] == msg.orientation_covariance[4] == UNKNOWN_VARIANCE
        assert msg.linear_acceleration_covariance[0] == -1.0
        assert abs(msg.angular_velocity.z) < 1e-6  # steady course: only the slow drift of α, α* (≪ U)
    # α* is (3.3) of the actual motion: positive when steaming north (PHYSICS §6)
    alpha_star = velocity_deviation(
        MotionInput(ref.latitude[i], speed * math.sin(course), speed * math.cos(course)), PARAMS
    )
    assert devs[-1].vector.x == pytest.approx(alpha_star, abs=1e-10)
    assert math.copysign(1.0, devs[-1].vector.x) == math.copysign(1.0, math.cos(course))


def test_yaw_wraps_around_north_and_south():
    for heading_deg in (
        0.0,
        1e-9,
        0.01,
        89.99,
        90.0,
        179.99,
        180.0,
        269.99,
        270.0,
        270.01,
        359.99,
        360.0 - 1e-9,
    ):
        heading = math.radians(heading_deg)
        yaw = heading_to_yaw(heading)
        assert -math.pi < yaw <= math.pi
        assert math.cos(yaw) == pytest.approx(math.sin(heading), abs=1e-12)  # yaw = π/2 − ψ
        assert math.sin(yaw) == pytest.approx(math.cos(heading), abs=1e-12)
        back = imu_heading(imu_message(0, "f", heading, 0.0, 1e-4))
        assert abs(wrap_angle(back - heading)) < 1e-12
        assert 0.0 <= back < 2 * math.pi


def test_heading_covariance_includes_random_torque_variance_of_6_9():
    ff = fixed_foundation(LAT, PARAMS)
    static = (math.radians(0.25) / math.cos(LAT)) ** 2
    s_mz = 5.0 * static / ff.variance(60.0, 1.0, PARAMS)[0, 0]  # torque variance ~5x static at 60 s

    def run(seed):
        pipe = CompassPipeline(
            PipelineConfig(output_time="state", damping="none", torque_psd=(0.0, 0.0, s_mz, 0.0), seed=seed)
        )
        return topic(run_scenario(pipe, SteadyCourse(10.0, math.pi / 2), 60.0), TOPIC_HEADING)

    headings = run(7)
    ts = stamps_s(headings)
    elapsed = ts - ts[0]
    for msg, t in zip(headings[10::50], elapsed[10::50], strict=True):
        expected = static + ff.variance(t, s_mz, PARAMS)[0, 0]
        assert msg.orientation_covariance[8] == pytest.approx(expected, rel=1e-9)
    assert headings[-1].orientation_covariance[8] > 4 * static
    # Deterministic for a seed, different for another.
    again, other = run(7), run(8)
    assert [imu_heading(m) for m in again] == [imu_heading(m) for m in headings]
    assert max(abs(imu_heading(a) - imu_heading(b)) for a, b in zip(other, headings, strict=True)) > 1e-9


def _compare_with_simulate(outputs, scenario, kink_times, duration):
    ref = simulate(PARAMS, scenario, LAT, duration, 0.1, start="steady")
    headings, devs = topic(outputs, TOPIC_HEADING), topic(outputs, TOPIC_DEVIATION)
    ts = stamps_s(headings)
    keep = ts >= 0.0
    idx = np.rint(ts[keep] * 10).astype(int)
    heading = np.array([imu_heading(m) for m in headings])[keep]
    x1 = np.array([d.vector.y for d in devs])[keep]
    alpha_star = np.array([d.vector.x for d in devs])[keep]
    d_heading = np.array([wrap_angle(v) for v in heading - ref.heading_corrected[idx]])
    d_x1 = x1 - ref.x[0, idx]
    d_as = alpha_star - ref.alpha_star[idx]
    away = np.all(np.abs(ts[keep][:, None] - np.asarray(kink_times)[None, :]) > 4.0, axis=1)
    return ref, d_heading, d_x1, d_as, away


def test_circulation_matches_offline_simulation():
    """Paper's circulation (15 m/s, from 90°, 1°/s) at 60°, after 30 s steady, 10 Hz inputs, 2 Hz ticks.

    Tolerance: the velocity fit (quadratic, 4 s, evaluated at its centre) is exact for a steady turn
    up to O((wT)²) of the curvature, so away from the kink at the start of the turn the heading and
    the ballistic deviation must agree to 0.2 arcmin (< 2 % of the 14' peak; measured ~0.03'). At the
    kink the fit rounds the corner of the course for about one window: the heading may be off by up
    to 0.3°, and x1 (which integrates the motion) by < 1.5' at any time.
    """
    scenario = Circulation(15.0, math.pi / 2, 0.01745, start_time=30.0)
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none"))
    outputs = run_scenario(pipe, scenario, 600.0, tick_hz=2)
    ref, d_heading, d_x1, d_as, away = _compare_with_simulate(outputs, scenario, [30.0], 600.0)
    assert np.abs(ref.x[0]).max() > 10 * ARCMIN  # a non-trivial ballistic deviation to compare
    assert away.sum() > 1000
    assert np.abs(d_heading[away]).max() < 0.2 * ARCMIN
    assert np.abs(d_x1[away]).max() < 0.2 * ARCMIN
    assert np.abs(d_as[away]).max() < 0.01 * ARCMIN
    assert np.abs(d_x1).max() < 1.5 * ARCMIN
    assert np.abs(d_heading).max() < math.radians(0.3)


@pytest.mark.parametrize("start", ["zero", "steady"])
def test_start_in_a_turn_at_1hz_matches_simulate_from_the_same_state_time(start):
    """The point of the start policy. The paper's circulation turning from the first sample on (15 m/s,
    ψ0 = 90°, w = 0.01745 s⁻¹ at 60°), 1 Hz inputs, 1 Hz ticks. The compass is undamped: whatever
    motion it starts on is never forgotten. Starting before the fit window is covered (state time
    T0 − 2.5 s, as the pipeline used to, on an extrapolated or not-ready estimate) left a lasting
    error of ~5e-4 rad (1.8') in x1 against a start on the true motion (measured 4.5e-4 at 30 min,
    8e-4 peak). Now the first state time is T0 + 2.5 s (the first 1 Hz tick grid point ≥ first
    sample + 2 s) and the pipeline must equal simulate() started there, in the same start mode.

    Tolerance 3e-5 rad. The dominant difference is the centred quadratic fit of 5 samples in ±2 s: its
    slope under-reads a turn's acceleration by ε = (w·1 s)²·Σk⁴/(6Σk²) = 0.57·(w·1 s)² = 1.7e-4
    (k = −2..2). Integrated by the compass this is an inconsistent velocity of ε·v = 2.6 mm/s, i.e.
    ε·v/(RU cos φ) ≈ 1.1e-5 rad of apparent velocity deviation (measured max 1.2e-5; feeding exact
    motion with the acceleration scaled by 1 − ε reproduces it). Holding the motion at the midpoint
    of each 1 s step adds ~1e-6 rad. 3e-5 is ~2.5x the measured difference and 1/15 of the old error.
    """
    w, v, psi0, duration = 0.01745, 15.0, math.pi / 2, 1200.0
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none", start=start))
    outputs = run_scenario(pipe, Circulation(v, psi0, w, start_time=0.0), duration, sample_hz=1, tick_hz=1)
    devs = topic(outputs, TOPIC_DEVIATION)
    t_first = first_state_s(1)
    assert t_first == 2.5
    ts = stamps_s(devs)
    assert len(devs) == int(duration) + 1 - first_tick(1)
    assert ts[0] == pytest.approx(t_first, abs=1e-9)
    # The same motion from t_first: the circulation shifted in time, latitude by φ' = v_N/R from LAT.
    lat_first = LAT + v / (R * w) * (math.sin(psi0) - math.sin(psi0 - w * t_first))
    shifted = Circulation(v, psi0 - w * t_first, w, start_time=0.0)
    ref = simulate(PARAMS, shifted, lat_first, ts[-1] - t_first, 0.5, start=start)
    idx = np.rint((ts - t_first) * 2).astype(int)
    np.testing.assert_allclose(ref.t[idx], ts - t_first, atol=1e-9)
    x1 = np.array([d.vector.y for d in devs])
    assert np.abs(ref.x[0]).max() > 2e-3  # a ballistic deviation of several arcmin to compare
    assert np.abs(x1 - ref.x[0, idx]).max() < 3e-5
    assert x1[0] == pytest.approx(ref.x[0, 0], abs=1e-9)  # the same start state


@pytest.mark.parametrize("start", ["steady", "zero"])
def test_start_heading_error_gives_the_free_oscillation_at_rest(start):
    """At rest at the design latitude the start is an exact equilibrium; a 0.5° switch-on misalignment
    (start_heading_error_deg) sets the compass swinging. Inputs and ticks at 2 Hz, 20 min.

    Expectations: (1) the core's RealTimeStepper from the same state (the core's start at the first
    state time, α + 0.5°) stepped over the same 0.5 s steps with the motion at rest: the same
    arithmetic, so agreement to 1e-12 rad checks the offset, the start time and that nothing perturbs
    the motion at rest. (2) The linear theory of the fixed foundation (5.18): X(t) = exp(−f(0) t) X(0),
    X = scale·x; it neglects second-order terms, O(x1) ≈ 1e-2 relative at most (measured 2.5e-6 rad
    after 30 min): tolerance 1e-5 rad, 0.1 % of the 8.7e-3 rad amplitude.
    """
    offset = math.radians(0.5)
    pipe = CompassPipeline(
        PipelineConfig(output_time="state", damping="none", start=start, start_heading_error_deg=0.5)
    )
    outputs = run_scenario(pipe, SteadyCourse(0.0, 0.0), 1200.0, sample_hz=2, tick_hz=2)
    devs = topic(outputs, TOPIC_DEVIATION)
    ts = stamps_s(devs)
    assert len(devs) == 2401 - first_tick(2) and ts[0] == pytest.approx(first_state_s(2), abs=1e-9)
    x1 = np.array([d.vector.y for d in devs])
    assert x1[0] == pytest.approx(offset, abs=1e-12)  # x1 starts at the misalignment
    rest = MotionInput(LAT, 0.0, 0.0)
    alpha, beta, gamma, delta = (steady_start if start == "steady" else zero_start)(rest, PARAMS)
    assert (alpha, beta, gamma) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)  # (5.4): an equilibrium
    stepper = RealTimeStepper(PARAMS, (alpha + offset, beta, gamma, delta))
    ref = [stepper.state[0]] + [stepper.step(0.5, rest)[0] for _ in ts[1:]]
    np.testing.assert_allclose(x1, ref, rtol=0, atol=1e-12)  # α* = 0 at rest
    ff = fixed_foundation(LAT, PARAMS)
    scale = np.array(ff.scale)
    step = expm(-ff.system_matrix() * 0.5)  # X(t + 0.5 s) = step · X(t)
    big_x, linear = scale * np.array([offset, 0.0, 0.0, 0.0]), []
    for _ in ts:
        linear.append(big_x[0] / scale[0])
        big_x = step @ big_x
    np.testing.assert_allclose(x1, linear, rtol=0, atol=1e-5)
    # It swings (periods 15.8 and 84.5 min at 60°): from 0.5° down to < 0.05° after 20 min.
    assert x1[-1] < 0.1 * offset
    assert [d.vector.x for d in devs] == [0.0] * len(devs)  # α* = 0 at rest


def test_odom_source_gives_the_same_compass_as_vel():
    scenario = Circulation(15.0, math.pi / 2, 0.01745, start_time=10.0)
    by_vel = run_scenario(
        CompassPipeline(PipelineConfig(output_time="state", damping="none")), scenario, 60.0, tick_hz=5
    )
    by_odom = run_scenario(
        CompassPipeline(PipelineConfig(output_time="state", damping="none", velocity_source="odom")),
        scenario,
        60.0,
        tick_hz=5,
        odom=True,
    )
    hv, ho = topic(by_vel, TOPIC_HEADING), topic(by_odom, TOPIC_HEADING)
    dv, do = topic(by_vel, TOPIC_DEVIATION), topic(by_odom, TOPIC_DEVIATION)
    assert len(hv) == len(ho) == 301 - first_tick(5)
    assert stamps_s(hv)[0] == stamps_s(ho)[0] == pytest.approx(first_state_s(5), abs=1e-9)
    for a, b, da, db in zip(hv, ho, dv, do, strict=True):
        # the same velocity reaches the compass: the same α = α* + x1
        assert da.vector.x + da.vector.y == pytest.approx(db.vector.x + db.vector.y, abs=1e-12)
        # the true heading is the orientation (odom) or the fitted course over ground (vel); they differ
        # only while the fit rounds the corner where the turn starts
        t = stamp_to_ns(a.header.stamp) / NS - T0 / NS
        if abs(t - 10.0) > 3.0:
            assert abs(wrap_angle(imu_heading(a) - imu_heading(b))) < 1e-6
    tv, to = topic(by_vel, TOPIC_TRUE), topic(by_odom, TOPIC_TRUE)
    # odom true heading is the orientation; in a turn the odom yaw rate is exact, COG rate from the fit
    assert to[-1].angular_velocity.z == pytest.approx(0.01745, rel=1e-9)
    assert tv[-1].angular_velocity.z == pytest.approx(0.01745, rel=1e-3)  # O((wT)²) of a quadratic fit


def test_manual_correction_uses_the_typed_speed_and_latitude():
    speed, course = 10.0, math.radians(30.0)
    cfg = PipelineConfig(
        output_time="state",
        damping="none",
        correction="manual",
        manual_speed_mps=8.0,
        manual_latitude_deg=50.0,
    )
    outputs = run_scenario(CompassPipeline(cfg), SteadyCourse(speed, course), 5.0)
    msg, dev = topic(outputs, TOPIC_HEADING)[-1], topic(outputs, TOPIC_DEVIATION)[-1]
    alpha = dev.vector.x + dev.vector.y  # α = α* + x1
    indicated = course + alpha
    e0 = R * PARAMS.earth.rotation_rate * math.cos(math.radians(50.0))
    manual = math.atan2(8.0 * math.cos(indicated), e0 + 8.0 * math.sin(indicated))
    assert abs(wrap_angle(imu_heading(msg) - (indicated - manual))) < 1e-9
    assert dev.vector.z == pytest.approx(alpha - manual, abs=1e-9)


# ------------------------------------------------------------------------------------------------
# Acceleration estimator
def test_estimator_exact_for_linear_and_quadratic_velocity_centred_and_beyond():
    for order in (1, 2):
        est = AccelerationEstimator(4.0, order)
        for k in range(101):
            t = k * 0.1
            est.add(T0 + int(round(t * NS)), 1.0 + 0.3 * t, -0.2 * t)
        for t in (8.0, 10.0, 11.5):  # centred, at the newest sample, 1.5 s beyond it (tangent line)
            fit = est.estimate_at(T0 + int(t * NS))
            assert fit.ready and fit.centred == (t <= 10.0)
            expected = (1.0 + 0.3 * t, -0.2 * t, 0.3, -0.2)
            assert (fit.v_east, fit.v_north, fit.a_east, fit.a_north) == pytest.approx(expected, abs=1e-9)
    est = AccelerationEstimator(4.0, 2)
    for k in range(101):
        t = k * 0.1
        est.add(T0 + int(round(t * NS)), 0.05 * t * t, 0.0)
    fit = est.estimate_at(T0 + 8 * NS)
    assert (fit.v_east, fit.a_east) == pytest.approx((0.05 * 64, 0.1 * 8.0), abs=1e-9)


def test_estimator_noise_is_far_below_raw_differences():
    rng = np.random.default_rng(3)
    est, errors = AccelerationEstimator(4.0, 2), []
    for k in range(3000):
        t = k * 0.1
        est.add(T0 + int(round(t * NS)), 0.3 * t + 0.05 * rng.standard_normal(), 0.0)
        if k > 50:
            errors.append(est.estimate_at(T0 + int(round((t - 2.0) * NS))).a_east - 0.3)  # centred
    n = 41  # samples in a 4 s window at 10 Hz
    predicted = 0.05 * math.sqrt(12.0 / (n * 16.0))  # σ_v·sqrt(12/(N T²)) for the centred slope
    assert np.std(errors) == pytest.approx(predicted, rel=0.2)
    assert np.std(errors) < 0.05 * math.sqrt(2) / 0.1 / 50  # 50x better than raw differences


def test_estimator_refuses_nan_drops_out_of_order_and_resets_on_jump_back():
    est = AccelerationEstimator(4.0, 2)
    for k in range(50):
        assert est.add(T0 + k * NS // 10, 1.0, 0.0) == "ok"
    assert est.add(T0 + 50 * NS // 10, float("nan"), 0.0) == "rejected"
    assert est.add(T0 + 49 * NS // 10, 1.0, 0.0) == "duplicate"
    assert est.add(T0 + 40 * NS // 10, 1.0, 0.0) == "out_of_order"
    assert est.add(T0 - 100 * NS, 1.0, 0.0) == "reset"
    fit = est.estimate_at(T0 - 100 * NS)
    assert est.resets == 1 and fit.samples == 1 and not fit.ready and fit.a_east == 0.0


# ------------------------------------------------------------------------------------------------
# Bad input
@pytest.mark.parametrize(
    "bad",
    [
        ("vel", float("nan"), 0.0, "linear.x = nan"),
        ("vel", 0.0, float("inf"), "linear.y = inf"),
        ("fix", float("nan"), None, "latitude = nan"),
        ("odom", float("nan"), None, "orientation.z = nan"),
    ],
)
def test_non_finite_fields_are_rejected_and_never_used(bad):
    source, a, b, reason = bad
    odom = source == "odom"
    cfg = PipelineConfig(output_time="state", damping="none", velocity_source="odom" if odom else "vel")
    clean, dirty = CompassPipeline(cfg), CompassPipeline(cfg)
    course, speed = math.radians(30.0), 10.0
    ve, vn = speed * math.sin(course), speed * math.cos(course)
    history = {id(clean): [], id(dirty): []}
    for pipe in (clean, dirty):
        for k in range(101):
            t = T0 + k * NS // 10
            pipe.on_fix(fix_message(t, LAT), t)
            if odom:
                pipe.on_odom(odom_message(t, course, ve, vn), t)
            else:
                pipe.on_vel(vel_message(t, ve, vn), t)
            if pipe is dirty and k >= 50:  # a bad message right after every good one
                if source == "vel":
                    pipe.on_vel(vel_message(t + 1, a, b), t)
                elif source == "fix":
                    msg = fix_message(t + 1, 0.0)
                    msg.latitude = a
                    pipe.on_fix(msg, t)
                else:
                    msg = odom_message(t + 1, course, ve, vn)
                    msg.pose.pose.orientation.z = a
                    pipe.on_odom(msg, t)
            out = pipe.tick(t)
            if pipe is dirty and k == 100:
                diag = topic(out, TOPIC_DIAGNOSTICS)[0]
            history[id(pipe)].append(None if pipe.latest is None else pipe.latest.heading)
    # bad messages never used: the same start tick and the same headings
    assert history[id(dirty)] == history[id(clean)]
    assert history[id(clean)].count(None) == first_tick(10)
    assert dirty.state == "degraded"
    array = diag
    values = diag_values(array)
    assert int(values[f"rejected_{source}"]) == 51
    assert reason in array.status[0].message


def test_fix_without_status_is_invalid_until_a_valid_fix():
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none"))
    for k in range(30):
        t = T0 + k * NS // 10
        msg = fix_message(t, LAT, status=-1)
        assert pipe.on_fix(msg, t) is not None
        pipe.on_vel(vel_message(t, 10.0, 0.0), t)
        out = pipe.tick(t)
        assert topic(out, TOPIC_HEADING) == []
        for array in topic(out, TOPIC_DIAGNOSTICS):
            assert array.status[0].level == b"\x02"  # ERROR
            assert diag_values(array)["state"] == "invalid"
            assert "fix status = -1" in array.status[0].message
            assert "no valid fix yet" in array.status[0].message
    # A valid fix from 3 s on. The velocity samples since T0 were taken all along, so the start waits
    # only for the policy (state time ≥ first velocity sample + window/2), not for a window after the fix.
    k_first = first_tick(10)
    assert k_first > 30
    for k in range(30, k_first + 1):
        t = T0 + k * NS // 10
        pipe.on_fix(fix_message(t, LAT), t)
        pipe.on_vel(vel_message(t, 10.0, 0.0), t)
        out = pipe.tick(t)
        headings = topic(out, TOPIC_HEADING)
        if k < k_first:
            assert headings == []
            assert pipe.state == "invalid"
            assert "filling the 4 s velocity fit window" in pipe.message
            assert "no valid fix yet" not in pipe.message
        else:
            assert len(headings) == 1
            assert stamps_s(headings)[0] == pytest.approx(first_state_s(10), abs=1e-9)


def test_latitude_beyond_the_limit_is_rejected_and_the_last_valid_one_kept():
    clean, dirty = CompassPipeline(PipelineConfig(output_time="state", damping="none")), CompassPipeline()
    for k in range(60):
        t = T0 + k * NS // 10
        for pipe in (clean, dirty):
            feed(pipe, t, LAT, 10.0, 0.0)
        if k >= 30:
            reason = dirty.on_fix(fix_message(t + 1, math.radians(86.0)), t)
            assert "85" in reason and "latitude" in reason
        clean.tick(t)
        dirty.tick(t)
        assert (dirty.latest is None) == (clean.latest is None) == (k < first_tick(10))
        if clean.latest is not None:
            assert dirty.latest.heading == clean.latest.heading
            assert dirty.latest.latitude == clean.latest.latitude
    assert dirty.state == "degraded"


def test_stamps_jumping_back_reset_the_estimator_and_the_node_keeps_running():
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none", input_timeout_s=5.0))
    headings = []
    for k in range(400):
        t = T0 + k * NS // 10
        stamp = t if k < 200 else t - 100 * NS  # a looping bag: stamps 100 s back, clock goes on
        feed(pipe, stamp, LAT, 10.0, 0.0, receive_ns=t)
        out = pipe.tick(t)
        headings.extend(imu_heading(m) for m in topic(out, TOPIC_HEADING))
        if k == 210:
            values = diag_values(topic(out, TOPIC_DIAGNOSTICS)[0])
            assert values["estimator_resets"] == "1"
    assert len(headings) == 400 - first_tick(10)  # an output at every tick from the start on
    assert max(abs(wrap_angle(b - a)) for a, b in zip(headings, headings[1:], strict=False)) < 1e-6


def test_clock_jumping_back_resets_and_integration_continues():
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none"))
    steady = steady_start(MotionInput(LAT, 10.0, 0.0), PARAMS)
    for k in range(100):
        t = T0 + k * NS // 10
        feed(pipe, t, LAT, 10.0, 0.0)
        pipe.tick(t)
    before = pipe.latest
    back = T0 - 500 * NS
    stamps, jumped = [], None
    for k in range(60):
        t = back + k * NS // 10
        feed(pipe, t, LAT, 10.0, 0.0)
        out = pipe.tick(t)
        stamps.extend(stamp_to_ns(m.header.stamp) for m in topic(out, TOPIC_HEADING))
        jumped = jumped or next(iter(topic(out, TOPIC_DIAGNOSTICS)), None)
    values = diag_values(jumped)
    assert values["clock_jumps_back"] == "1"
    assert "clock jumped back" in jumped.status[0].message
    assert len(stamps) == 60 and stamps[0] == back - int(DELAY_S * NS)
    # v_N = 0: the steady start is exact, so α stays at its steady value through the jump.
    assert before.alpha == pytest.approx(steady[0], abs=1e-12)
    assert pipe.latest.alpha == pytest.approx(steady[0], abs=1e-12)


def _deliver(scenario, seconds, burst_every, copies, latency_s):
    """Samples at 10 Hz (fixed latitude), delivered every ``burst_every`` ticks, each ``copies`` times;
    returns (stamp [s], heading, x1) of every output."""
    pipe, rows, pending = (
        CompassPipeline(PipelineConfig(output_time="state", damping="none", input_latency_s=latency_s)),
        [],
        [],
    )
    for k in range(int(seconds * 10) + 1):
        tn = T0 + k * NS // 10
        pending.append((tn, scenario.velocity(k / 10)))
        if k % burst_every == 0:
            for ts, v in pending:
                for _ in range(copies):
                    feed(pipe, ts, LAT, v.v_east, v.v_north, receive_ns=tn)
            pending = []
        pipe.tick(tn)
        out = pipe.latest
        if out is not None:
            rows.append(((out.stamp_ns - T0) / NS, out.heading, out.x1))
    return np.array(rows)


def test_duplicates_and_bursts_are_harmless():
    """The centred fit depends only on stamps and values. Every message twice: identical compass.
    Inputs in 1 s bursts (true stamps, delivered up to 0.9 s late) with input_latency_s = 1 s: every
    sample a window needs has arrived when it is evaluated, so the compass is the same too, up to the
    latitude, which is propagated from whichever fix is newest (here a fixed latitude while v_N ≠ 0,
    so it differs by v_N·Δτ/R ~ 1e-7 rad; effect ≤ 1e-6 rad). With
    the default allowance (0.5 s) the last samples of some windows are missing: the fit rounds the
    corner where the turn starts differently (heading ≤ 0.2° there, x1 < 1'), elsewhere the compass
    agrees to 0.05 arcmin."""
    scenario = Circulation(15.0, math.pi / 2, 0.01745, start_time=5.0)
    regular = _deliver(scenario, 60.0, 1, 1, 1.0)
    assert len(regular) == 601 - first_tick(10, delay_s=3.0)  # an output at every tick from the start on
    assert regular[0, 0] == pytest.approx(first_state_s(10, delay_s=3.0), abs=1e-9)
    np.testing.assert_array_equal(_deliver(scenario, 60.0, 1, 2, 1.0), regular)
    np.testing.assert_allclose(_deliver(scenario, 60.0, 10, 1, 1.0), regular, rtol=0, atol=1e-6)
    regular, bursts = _deliver(scenario, 60.0, 1, 1, 0.5), _deliver(scenario, 60.0, 10, 1, 0.5)
    assert len(regular) == 601 - first_tick(10)
    np.testing.assert_array_equal(bursts[:, 0], regular[:, 0])  # the same start and stamps
    away = np.abs(regular[:, 0] - 5.0) > 4.0
    d_heading = np.array([wrap_angle(v) for v in bursts[:, 1] - regular[:, 1]])
    d_x1 = bursts[:, 2] - regular[:, 2]
    assert np.abs(d_heading[away]).max() < 0.05 * ARCMIN
    assert np.abs(d_x1[away]).max() < 0.05 * ARCMIN
    assert np.abs(d_heading).max() < math.radians(0.2)
    assert np.abs(d_x1).max() < 1.0 * ARCMIN


def test_gap_longer_than_the_window_refills_the_estimator_and_recovers():
    scenario = Circulation(15.0, math.pi / 2, 0.01745, start_time=5.0)
    cfg = PipelineConfig(output_time="state", damping="none", input_timeout_s=10.0)
    clean, gappy = CompassPipeline(cfg), CompassPipeline(cfg)
    states, n_out = [], 0
    for k in range(1201):
        t = k / 10
        tn = T0 + int(round(t * NS))
        v = scenario.velocity(t)
        feed(clean, tn, LAT, v.v_east, v.v_north)
        if not 40.0 <= t < 46.0:  # a 6 s gap (window 4 s, timeout 10 s)
            feed(gappy, tn, LAT, v.v_east, v.v_north)
        clean.tick(tn)
        out = gappy.tick(tn)
        n_out += len(topic(out, TOPIC_HEADING))
        states.append(gappy.state)
    assert n_out == 1201 - first_tick(10)  # an output at every tick from the start on, through the gap
    assert "degraded" in states[460:470]  # refilling the window after the gap
    assert states[-1] in ("settled", "settling")
    # The gap was bridged on the tangent line of the fit: the lasting error is well below 1°.
    assert abs(wrap_angle(gappy.latest.heading - clean.latest.heading)) < math.radians(1.0)
    assert abs(gappy.latest.x1 - clean.latest.x1) < math.radians(1.0)


def test_stale_inputs_keep_integrating_on_the_last_valid_motion_and_flag_it():
    course, speed = math.radians(30.0), 10.0
    ve, vn = speed * math.sin(course), speed * math.cos(course)
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none", input_timeout_s=2.0))
    for k in range(201):
        t = T0 + k * NS // 10
        feed(pipe, t, LAT, ve, vn)
        pipe.tick(t)
    fresh = pipe.latest
    assert fresh.valid and fresh.variance < 1e-3
    assert [s.split("*")[0] for s in nmea.heading_sentences(fresh.heading, fresh.rate_of_turn, True)][1] == (
        f"$HETHS,{math.degrees(fresh.heading):.2f},S"
    )
    stale_outputs = []
    for k in range(201, 401):  # inputs stop at 20 s; 20 s more of ticks
        t = T0 + k * NS // 10
        stale_outputs.append(pipe.tick(t))
    last = pipe.latest
    assert not last.valid and pipe.state == "inputs stale"
    headings = [m for out in stale_outputs for m in topic(out, TOPIC_HEADING)]
    assert len(headings) == 200
    assert stamp_to_ns(headings[-1].header.stamp) == T0 + 40 * NS - int(DELAY_S * NS)
    assert headings[-1].orientation_covariance[8] == UNKNOWN_VARIANCE
    # The held motion is the last valid one (not zero speed): α* of (3.3) at the last fix and velocity.
    assert last.alpha_star == pytest.approx(velocity_deviation(MotionInput(LAT, ve, vn), PARAMS), abs=1e-9)
    assert last.alpha == pytest.approx(fresh.alpha, abs=1e-6)  # the steady state is kept
    # auto correction falls back to the indicated heading ψ + α
    assert last.heading == pytest.approx((course + last.alpha) % (2 * math.pi), abs=1e-12)
    diag = [a for out in stale_outputs for a in topic(out, TOPIC_DIAGNOSTICS)][-1]
    assert diag.status[0].level == b"\x03"  # STALE
    assert diag_values(diag)["correction_active"].startswith("off (auto fallback")
    assert "inputs older than 2 s" in diag.status[0].message
    sentences = [
        pynmea2.parse(s.strip(), check=True) for s in nmea.heading_sentences(last.heading, 0.0, False)
    ]
    assert [s.sentence_type for s in sentences] == ["THS", "ROT"]  # no HDT while invalid
    assert sentences[0].mode_ind == "V" and sentences[1].status == "V"
    # inputs come back at 40.1 s: fresh at once, but the state time (2.5 s behind) is still in the gap, where
    # the motion was not observed: flagged until it has passed the first new sample, then valid again
    back = {}
    for k in range(401, 431):
        t = T0 + k * NS // 10
        feed(pipe, t, LAT, ve, vn)
        pipe.tick(t)
        back[k] = pipe.latest
    assert back[420].valid and back[420].variance == UNKNOWN_VARIANCE  # state time 39.5 s: in the gap
    assert pipe.latest.valid and pipe.latest.variance < 1e-3  # state time 40.5 s


# ------------------------------------------------------------------------------------------------
def test_parameters_are_rejected_with_name_value_and_range():
    cases = [
        ("rate_hz", 500.0, ["rate_hz", "500", "[0.1, 200]"]),
        ("rate_hz", float("nan"), ["rate_hz", "nan"]),
        ("max_step_s", 0.0, ["max_step_s", "0", "[0.001, 10]"]),
        ("correction", "bogus", ["correction", "bogus", "{auto, manual, off}"]),
        ("start", "warm", ["start", "warm", "{steady, zero}"]),
        ("start_heading_error_deg", 200.0, ["start_heading_error_deg", "200", "[-180, 180]"]),
        ("start_heading_error_deg", "1", ["start_heading_error_deg", "not a number"]),
        ("nmea_rate_hz", 7, ["nmea_rate_hz", "7", "{1, 5, 10, 50}"]),
        ("torque_psd", [0.0, 0.0, -1.0, 0.0], ["torque_psd[2]", "-1.0", "[0, 1]"]),
        ("torque_psd", [0.0, 0.0], ["torque_psd", "4 entries"]),
        ("nmea_udp", "localhost", ["nmea_udp", "localhost", "host:port"]),
        ("nmea_udp", "127.0.0.1:70000", ["nmea_udp", "70000", "[1, 65535]"]),
        ("compass", "no_such_compass", ["compass", "no_such_compass"]),
        ("seed", 1.5, ["seed", "1.5"]),
        ("publish_true_heading", 1, ["publish_true_heading", "1"]),
    ]
    for name, value, words in cases:
        with pytest.raises(ParameterError) as info:
            validate_parameter(name, value)
        for word in words:
            assert word in str(info.value), (name, value, str(info.value))
    assert validate_parameter("rate_hz", 100) == 100.0  # an integer from a parameter file is fine
    assert validate_parameter("nmea_rate_hz", 50) == 50
    with pytest.raises(ParameterError, match="not a parameter"):
        PipelineConfig.from_mapping({"rate": 10.0})
    with pytest.raises(ParameterError):
        CompassPipeline(
            PipelineConfig(output_time="state", damping="none", compass="space", design_latitude_deg=60.0)
        ).configure(PipelineConfig(output_time="state", damping="none", compass="no_such"))


def test_node_parameter_defaults_equal_the_pipeline_config_defaults():
    """The live node declares SPECS; offline users (replay) build PipelineConfig: same names, same
    defaults, so both run the same compass unless told otherwise (accel_fit_order once differed)."""
    from dataclasses import fields

    from gyrocompass_sim.sensor.config import SPECS

    config = PipelineConfig()
    assert sorted(s.name for s in SPECS) == sorted(f.name for f in fields(PipelineConfig))
    for spec in SPECS:
        default = tuple(spec.default) if isinstance(spec.default, list) else spec.default
        assert getattr(config, spec.name) == default, spec.name
        assert validate_parameter(spec.name, spec.default) == spec.default


def test_nmea_sentences_decode_with_verified_checksums():
    def xor(body):
        value = 0
        for ch in body:
            value ^= ord(ch)
        return value

    sentences = nmea.heading_sentences(math.radians(359.996), math.radians(-0.5), True)
    assert all(s.endswith("\r\n") for s in sentences)
    parsed = [pynmea2.parse(s.strip(), check=True) for s in sentences]
    for text in sentences:
        body, checksum = text.strip()[1:].split("*")
        assert int(checksum, 16) == xor(body)
    hdt, ths, rot = parsed
    assert (hdt.sentence_type, hdt.talker) == ("HDT", "HE")
    assert float(hdt.heading) == 0.0  # 359.996° rounds to 0.00, never 360.00
    assert ths.mode_ind == "S" and float(ths.heading) == 0.0
    assert float(rot.rate_of_turn) == pytest.approx(-30.0) and rot.status == "A"  # −0.5 °/s = −30 °/min
    with pytest.raises(pynmea2.ChecksumError):
        pynmea2.parse(sentences[0].strip()[:-2] + "00", check=True)


def test_changing_the_fit_window_while_running_flags_until_it_refills_and_never_raises():
    """accel_window_s changed at run time: a new, empty estimator. Inputs then pause for 3 s (within the
    10 s timeout): the compass keeps integrating on the last velocity (it used to raise AssertionError
    out of tick: the held velocity was cleared with the estimator), flagged as not supported, and is
    supported again once the new 6 s window has samples on both sides of the state time."""
    pipe = CompassPipeline(PipelineConfig(output_time="state", damping="none", input_timeout_s=10.0))
    for k in range(100):
        t = T0 + k * NS // 10
        feed(pipe, t, LAT, 10.0, 0.0)
        pipe.tick(t)
    assert pipe.latest.supported
    pipe.configure(pipe.config.replace(accel_window_s=6.0))
    for k in range(100, 130):  # no inputs
        pipe.tick(T0 + k * NS // 10)
    assert not pipe.latest.supported and pipe.latest.variance == UNKNOWN_VARIANCE
    assert pipe.state == "degraded" and "not supported" in pipe.message
    for k in range(130, 250):
        t = T0 + k * NS // 10
        feed(pipe, t, LAT, 10.0, 0.0)
        pipe.tick(t)
    assert pipe.latest.supported and pipe.latest.variance < 1e-3
    # steady course at rest on the velocity: the steady state is kept through it all
    assert pipe.latest.alpha == pytest.approx(steady_start(MotionInput(LAT, 10.0, 0.0), PARAMS)[0], abs=1e-9)


def test_velocity_fit_normal_equations_equal_numpy_lstsq():
    """The estimator's fit (normal equations, no arrays) against numpy's least squares on the windows
    it fits: irregular stamps, at least order + 2 samples spanning at least a quarter window."""
    import collections

    from gyrocompass_sim.sensor.accel import _moments, _solve

    rng = np.random.default_rng(3)
    worst = 0.0
    for order in (1, 2):
        for _ in range(300):
            t = np.unique(rng.integers(0, 4 * NS, int(rng.integers(order + 2, 60))))
            if t.size < order + 2 or t[-1] - t[0] < NS:
                continue
            v = rng.normal(size=(t.size, 2)) * 10.0
            samples = collections.deque(zip(t.tolist(), v[:, 0].tolist(), v[:, 1].tolist(), strict=True))
            centre, scale = int(rng.integers(0, 4 * NS)), 2.0
            x = (t - centre) / NS / scale
            coef, *_ = np.linalg.lstsq(np.vander(x, order + 1, increasing=True), v, rcond=None)
            expected = np.array([coef[0, 0], coef[0, 1], coef[1, 0] / scale, coef[1, 1] / scale])
            got = np.array(_solve(_moments(samples, 0, len(samples), centre, scale), scale, order))
            worst = max(worst, float(np.max(np.abs(got - expected) / (1.0 + np.abs(expected)))))
    assert worst < 1e-10


def test_running_sums_fit_equals_numpy_lstsq_along_a_stream():
    """The O(1) fits from running sums (shifted from their origin by the binomial theorem, restarted as the
    stream moves on) against numpy's least squares of the same window: 10 Hz velocities of a turn with
    noise, 20 min long (many restarts of the sums), fitted at the centre of every window as the sensor
    does."""
    import collections

    from gyrocompass_sim.sensor.accel import _PrefixSums, _solve

    rng = np.random.default_rng(5)
    scale = 2.0
    sums = _PrefixSums(scale)
    samples: collections.deque = collections.deque()
    worst, fitted, t0 = 0.0, 0, 1_700_000_000 * NS  # a wall-clock-sized stamp: the origin's cancellation
    for k in range(12000):
        t = t0 + k * NS // 10 + int(rng.integers(-20, 20)) * 1_000_000
        samples.append((t, 8.0 * math.cos(k / 600) + rng.normal(0, 0.05), 8.0 * math.sin(k / 600)))
        sums.append(samples)
        if len(samples) > 80:
            samples.popleft()
            sums.removed += 1
        if len(samples) < 41 or k % 7:
            continue
        first, last = len(samples) - 41, len(samples)
        centre = samples[first + 20][0] + int(rng.integers(-NS // 20, NS // 20))
        moments = sums.moments(first, last, centre)
        assert moments is not None  # the running sums cover the recent windows
        stamps = np.array([samples[i][0] for i in range(first, last)])
        v = np.array([samples[i][1:] for i in range(first, last)])
        x = (stamps - centre) / NS / scale
        for order in (1, 2):
            coef, *_ = np.linalg.lstsq(np.vander(x, order + 1, increasing=True), v, rcond=None)
            expected = np.array([coef[0, 0], coef[0, 1], coef[1, 0] / scale, coef[1, 1] / scale])
            got = np.array(_solve(moments, scale, order))
            worst = max(worst, float(np.max(np.abs(got - expected) / (1.0 + np.abs(expected)))))
        fitted += 1
    assert fitted > 1500
    assert worst < 1e-10
