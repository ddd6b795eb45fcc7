"""Parameters of the sensor (``gyrocompass_node``): names, defaults, ranges and validation (ROS-free).

The node declares these with descriptors; the same table validates them in the node's
set-parameters callback and in offline users of :class:`~gyrocompass_sim.sensor.compass.CompassSensor`.
A rejection raises :class:`ParameterError` whose message names the parameter, the value and the
allowed range. Angles in degrees only in names ending ``_deg``; everything else SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from ..core.damping import VALVE_MODES
from ..core.params import (
    DAMPING_DRIVERS,
    DAMPING_KINDS,
    DEFAULT_DAMPING_K,
    DEFAULT_DAMPING_TAU,
    DEFAULT_TILT_DAMPING_RATIO,
    CompassParameters,
    ParameterError,
    make_damping,
    resolve,
)

NMEA_RATES_HZ = (1, 5, 10, 50)
OUTPUT_PRESENT, OUTPUT_STATE = "present", "state"
"""Values of ``output_time``: outputs for the tick's clock time (default), or for the state time."""


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: default value, meaning, and either a numeric range or a set of choices."""

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[Any, ...] | None = None
    length: int | None = None  # for float arrays
    read_only: bool = False  # settable at start only (parameter file, --ros-args -p)

    @property
    def allowed(self) -> str:
        """The allowed values as text, e.g. ``[0.1, 200]`` or ``{auto, manual, off}``."""
        if self.choices is not None:
            return "{" + ", ".join(str(c) for c in self.choices) + "}"
        if isinstance(self.default, bool):
            return "{true, false}"
        if isinstance(self.default, str):
            return "a string"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        text = f"[{lo}, {hi}]"
        return f"{self.length} values in {text}" if self.length else text


SPECS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "compass",
        "roitenberg1964",
        "compass model: preset roitenberg1964 or space, or a YAML path / file name under config/",
    ),
    ParameterSpec("design_latitude_deg", 60.0, "design latitude for epsilon by (5.4) [deg]", -84.0, 84.0),
    ParameterSpec(
        "rate_hz", 10.0, "output rate of heading, heading/deviation, heading/true [Hz]", 0.1, 200.0
    ),
    ParameterSpec(
        "max_step_s",
        3.5,
        "largest substep of the integration (RK4, in pieces of at most 1 s) and of the present-time "
        "prediction (midpoint rule) [s]",
        0.001,
        10.0,
    ),
    ParameterSpec(
        "torque_psd",
        [0.0, 0.0, 0.0, 0.0],
        "white random torque intensities for M_zeta, M_x*, M_z, M_y1 [N^2*m^2*s]",
        0.0,
        1.0,
        length=4,
    ),
    ParameterSpec("seed", 0, "seed of the random torque generator", 0, 2**31 - 1),
    ParameterSpec(
        "start",
        "steady",
        "initial state: steady (all rates zero) or zero (x = 0)",
        choices=("steady", "zero"),
    ),
    ParameterSpec(
        "start_heading_error_deg",
        0.0,
        "switch-on misalignment added to alpha (so to x1) at the start state, whichever start [deg]",
        -180.0,
        180.0,
    ),
    ParameterSpec(
        "damping",
        "oil",
        "damping of the gyrosphere: oil (an oil vessel, damping in azimuth, like the real instrument), tilt "
        "(damping in tilt, Sperry type) or none (the paper's undamped compass); overrides a compass file's",
        choices=DAMPING_KINDS,
    ),
    ParameterSpec("damping_k", DEFAULT_DAMPING_K, "oil vessel: k_ns = P_ns/lP of (D.3)", 0.0, 0.99),
    ParameterSpec("damping_k_ew", -1.0, "oil vessel: k_ew = P_ew/lP of (D.3); -1 = damping_k", -1.0, 0.99),
    ParameterSpec(
        "damping_tau_s", DEFAULT_DAMPING_TAU, "oil flow time constant tau of (D.2) [s]", 1.0, 100000.0
    ),
    ParameterSpec(
        "damping_driver",
        "apparent",
        "what drives the oil: apparent (the apparent vertical, with the ship's acceleration, (D.1)) or "
        "geometric (an idealised oil that ignores it)",
        choices=DAMPING_DRIVERS,
    ),
    ParameterSpec(
        "tilt_damping_ratio",
        DEFAULT_TILT_DAMPING_RATIO,
        "tilt damping: damping ratio zeta of the Schuler pair (D.4), at design_latitude_deg",
        0.01,
        0.99,
    ),
    ParameterSpec(
        "valve",
        "auto",
        "oil valve: auto (closed while the ship turns faster than 0.1 deg/s or accelerates more than "
        "0.02 m/s^2, and 300 s after), open, closed",
        choices=VALVE_MODES,
    ),
    ParameterSpec(
        "correction",
        "auto",
        "speed/latitude correction: auto (from inputs), manual (parameters), off (indicated heading)",
        choices=("auto", "manual", "off"),
    ),
    ParameterSpec("manual_speed_mps", 0.0, "speed for the manual correction [m/s]", 0.0, 100.0),
    ParameterSpec("manual_latitude_deg", 60.0, "latitude for the manual correction [deg]", -85.0, 85.0),
    ParameterSpec("input_timeout_s", 2.0, "inputs older than this are stale [s]", 0.01, 3600.0),
    ParameterSpec("frame_id", "gyrocompass", "frame_id of the output messages"),
    ParameterSpec("nmea_udp", "", "NMEA 0183 UDP target host:port (e.g. 127.0.0.1:10110); empty = off"),
    ParameterSpec("nmea_rate_hz", 10, "NMEA sentence rate [Hz]", choices=NMEA_RATES_HZ),
    ParameterSpec("publish_true_heading", True, "publish the ship's true heading on heading/true"),
    ParameterSpec(
        "velocity_source", "vel", "velocity input: vel (TwistStamped, ENU) or odom", choices=("vel", "odom")
    ),
    ParameterSpec(
        "odom_twist_frame",
        "body",
        "frame of odom twist: body (child_frame_id, forward-left-up, nav_msgs convention) or world (ENU)",
        choices=("body", "world"),
    ),
    ParameterSpec(
        "heading_accuracy_deg",
        0.25,
        "static heading accuracy, RMS at the equator, scaled by sec(latitude) (IMO: 0.25) [deg]; > 0, so "
        "that the published variance never is 0 (a consumer divides by it)",
        0.001,
        10.0,
    ),
    ParameterSpec(
        "accel_window_s",
        4.0,
        "window of the velocity fit; the integrated state lags the clock by half of it "
        "(plus input_latency_s) [s]",
        0.2,
        120.0,
    ),
    ParameterSpec(
        "input_latency_s",
        0.5,
        "allowance for vel/odom delivery latency; the state lags the clock by accel_window_s/2 + this [s]",
        0.0,
        30.0,
    ),
    ParameterSpec(
        "accel_fit_order",
        2,
        "polynomial order of the centred velocity fit (2: exact in a steady turn; 1: velocity biased by "
        "v''*T^2/24 in turns); no lag for either",
        choices=(1, 2),
    ),
    ParameterSpec(
        "output_time",
        "present",
        "what time the outputs describe and are stamped with: present (the tick's clock time, the state "
        "predicted over the output delay) or state (the integrated state's time, output delay behind)",
        choices=(OUTPUT_PRESENT, OUTPUT_STATE),
    ),
    ParameterSpec(
        "max_speed_mps",
        60.0,
        "plausibility: a velocity faster than this, or fixes moving faster, are rejected [m/s] "
        "(60 m/s = 117 kn covers high-speed craft)",
        0.1,
        1000.0,
    ),
    ParameterSpec(
        "max_acceleration_mps2",
        5.0,
        "plausibility: a velocity sample that changed from the last accepted one faster than this (plus "
        "0.5 m/s for GNSS noise) is rejected [m/s^2]",
        0.01,
        1000.0,
    ),
    ParameterSpec(
        "gap_restart_s",
        60.0,
        "inputs stale for longer than this: the integration restarts from the configured start when they "
        "are back (the state integrated on held motion carries an unknown error) [s]",
        1.0,
        86400.0,
    ),
    ParameterSpec(
        "cog_min_speed_mps", 0.5, "below this speed the course over ground is held [m/s]", 0.0, 10.0
    ),
    ParameterSpec(
        "bag_path",
        "",
        "record the inputs as received and every output into this new rosbag2 MCAP bag folder "
        "(log time = node clock); empty = off; an existing path is refused; set at start only",
        read_only=True,
    ),
)

SPEC_BY_NAME = {spec.name: spec for spec in SPECS}


def _number(spec: ParameterSpec, value: Any, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{spec.name} = {value!r} is not a number; allowed: {spec.allowed}")
    if integer and (not float(value).is_integer()):
        raise ParameterError(f"{spec.name} = {value!r} is not an integer; allowed: {spec.allowed}")
    number = float(value)
    ok = math.isfinite(number)
    if ok and spec.low is not None:
        ok = number >= spec.low
    if ok and spec.high is not None:
        ok = number <= spec.high
    if not ok:
        raise ParameterError(f"{spec.name} = {value!r} is outside the allowed range {spec.allowed}")
    return int(number) if integer else number


def validate_parameter(name: str, value: Any) -> Any:
    """Return the value normalised (ints accepted for floats), or raise :class:`ParameterError`."""
    spec = SPEC_BY_NAME.get(name)
    if spec is None:
        raise ParameterError(f"{name} is not a parameter of gyrocompass_node")
    default = spec.default
    if spec.choices is not None:
        candidate = value
        if isinstance(default, int) and isinstance(value, float) and value.is_integer():
            candidate = int(value)
        if candidate not in spec.choices or isinstance(candidate, bool):
            raise ParameterError(f"{name} = {value!r} is not one of the allowed values {spec.allowed}")
        return candidate
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r} is not a boolean; allowed: {{true, false}}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r} is not a string")
        if name == "nmea_udp":
            from .nmea import parse_target

            parse_target(value)
        if name == "compass":
            resolve(value)  # raises ParameterError naming the value
        return value
    if isinstance(default, list):
        if isinstance(value, str | bytes) or not isinstance(value, Sequence):
            raise ParameterError(f"{name} = {value!r} is not a list; allowed: {spec.allowed}")
        if len(value) != spec.length:
            raise ParameterError(
                f"{name} = {list(value)!r} must have {spec.length} entries; allowed: {spec.allowed}"
            )
        for i, item in enumerate(value):
            try:
                _number(spec, item, integer=False)
            except ParameterError:
                raise ParameterError(
                    f"{name}[{i}] = {item!r} (in {list(value)!r}) is outside the allowed range {spec.allowed}"
                ) from None
        return [float(v) for v in value]
    return _number(spec, value, integer=isinstance(default, int))


@dataclass(frozen=True)
class PipelineConfig:
    """Validated configuration of the compass pipeline; field names are the node's parameters."""

    compass: str = "roitenberg1964"
    design_latitude_deg: float = 60.0
    rate_hz: float = 10.0
    max_step_s: float = 3.5
    torque_psd: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    seed: int = 0
    start: str = "steady"
    start_heading_error_deg: float = 0.0
    damping: str = "oil"
    damping_k: float = DEFAULT_DAMPING_K
    damping_k_ew: float = -1.0
    damping_tau_s: float = DEFAULT_DAMPING_TAU
    damping_driver: str = "apparent"
    tilt_damping_ratio: float = DEFAULT_TILT_DAMPING_RATIO
    valve: str = "auto"
    correction: str = "auto"
    manual_speed_mps: float = 0.0
    manual_latitude_deg: float = 60.0
    input_timeout_s: float = 2.0
    frame_id: str = "gyrocompass"
    nmea_udp: str = ""
    nmea_rate_hz: int = 10
    publish_true_heading: bool = True
    velocity_source: str = "vel"
    odom_twist_frame: str = "body"
    heading_accuracy_deg: float = 0.25
    accel_window_s: float = 4.0
    accel_fit_order: int = 2
    input_latency_s: float = 0.5
    output_time: str = OUTPUT_PRESENT
    max_speed_mps: float = 60.0
    max_acceleration_mps2: float = 5.0
    gap_restart_s: float = 60.0
    cog_min_speed_mps: float = 0.5
    bag_path: str = ""

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> PipelineConfig:
        """Validate a mapping of parameter values (unknown names are refused; missing ones default)."""
        known = {f.name for f in fields(cls)}
        kwargs: dict[str, Any] = {}
        for name, value in values.items():
            if name not in known:
                raise ParameterError(f"{name} is not a parameter of gyrocompass_node")
            checked = validate_parameter(name, value)
            kwargs[name] = tuple(checked) if name == "torque_psd" else checked
        return cls(**kwargs)

    def compass_parameters(self) -> CompassParameters:
        """The compass model of ``compass`` at ``design_latitude_deg`` with the damping of the ``damping``
        parameters (they override a compass file's; raises :class:`ParameterError`)."""
        design = math.radians(self.design_latitude_deg)
        params = resolve(self.compass, design)
        damping = make_damping(
            self.damping,
            k=self.damping_k,
            k_ew=None if self.damping_k_ew < 0.0 else self.damping_k_ew,
            tau=self.damping_tau_s,
            driver=self.damping_driver,
            tilt_damping_ratio=self.tilt_damping_ratio,
            latitude=design,
            earth=params.earth,
        )
        return params.with_damping(damping)

    def replace(self, **changes: Any) -> PipelineConfig:
        """A copy with some parameters changed (validated)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["torque_psd"] = list(values["torque_psd"])
        values.update(changes)
        return PipelineConfig.from_mapping(values)


PHYSICS_FIELDS = (
    "compass",
    "design_latitude_deg",
    "max_step_s",
    "torque_psd",
    "seed",
    "start",
    "start_heading_error_deg",
)
"""Changing any of these restarts the integration from the configured start."""
DAMPING_FIELDS = (
    "damping",
    "damping_k",
    "damping_k_ew",
    "damping_tau_s",
    "damping_driver",
    "tilt_damping_ratio",
)
"""Changing only these keeps the integration going: the state grows (the oil put at rest) or shrinks."""
