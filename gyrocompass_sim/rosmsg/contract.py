"""The node's message contract, in one place: topics, types, what every field means, and each
encode/decode pair (ROS message packages only; no rclpy spinning).

Inputs (subscribed by ``gyrocompass_node``, published by ``ship_motion_node``, read from bags):

- ``fix`` — sensor_msgs/NavSatFix: ``latitude`` [deg], ``status.status`` (< 0: no fix, rejected);
  ``header.stamp`` the time of the fix (0: the receive time is used).
- ``vel`` — geometry_msgs/TwistStamped: velocity over ground in ENU world axes, ``twist.linear.x`` = v_E,
  ``twist.linear.y`` = v_N [m/s] (as nmea_navsat_driver publishes it).
- ``odom`` — nav_msgs/Odometry (``velocity_source: odom``): ENU pose orientation (yaw = π/2 − heading),
  twist in ``child_frame_id`` (body: forward, left, up; ``odom_twist_frame: world``: ENU) [m/s, rad/s].

Outputs (published by ``gyrocompass_node``, written by ``replay``, read by ``compare``):

- ``heading`` — sensor_msgs/Imu (REP-145): yaw-only ENU orientation of the published heading,
  ``orientation_covariance[8]`` its variance [rad²] (≥ :data:`FLAGGED_VARIANCE`: flagged, the inputs do
  not support it), roll/pitch unknown (:data:`UNKNOWN_VARIANCE`), ``angular_velocity.z`` = −rate of turn
  [rad/s], no linear acceleration (``linear_acceleration_covariance[0]`` = −1).
- ``heading/true`` — sensor_msgs/Imu, the same layout for the ship's true heading (variance 0).
- ``heading/deviation`` — geometry_msgs/Vector3Stamped [rad]: x = α* (velocity deviation (3.3)),
  y = x1 = α − α* (ballistic deviation), z = published − true heading.
- ``diagnostics`` — diagnostic_msgs/DiagnosticArray at 1 Hz: one status named ``<node>: gyrocompass``,
  its values under the keys of :data:`DIAGNOSTICS_KEYS` (and the node's own, :data:`NODE_KEYS`).

Every output is stamped with the time it describes: the tick's clock time with ``output_time: present``
(the default), the integrated state's time with ``state``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from ..core import CompassParameters, wrap_angle
from ..sensor.compass import (
    LEVEL_ERROR,
    LEVEL_OK,
    LEVEL_STALE,
    LEVEL_WARN,
    RATE_OF_TURN_VARIANCE,
    UNKNOWN_VARIANCE,
    HeadingOutput,
    SensorStatus,
)
from ..sensor.samples import NS, TWO_PI, FixSample, VelSample, fix_sample, odom_sample, vel_sample
from . import cdr

# -- topics and types ---------------------------------------------------------------------------
TOPIC_FIX = "fix"
TOPIC_VEL = "vel"
TOPIC_ODOM = "odom"
TOPIC_HEADING = "heading"
TOPIC_TRUE = "heading/true"
TOPIC_DEVIATION = "heading/deviation"
TOPIC_DIAGNOSTICS = "diagnostics"
TOPIC_CLOCK = "/clock"

MESSAGE_CLASSES: dict[str, type] = {
    TOPIC_FIX: NavSatFix,
    TOPIC_VEL: TwistStamped,
    TOPIC_ODOM: Odometry,
    TOPIC_HEADING: Imu,
    TOPIC_TRUE: Imu,
    TOPIC_DEVIATION: Vector3Stamped,
    TOPIC_DIAGNOSTICS: DiagnosticArray,
    TOPIC_CLOCK: Clock,
}
"""The message class of every topic of the contract (default names; remapped names keep the type)."""
OUTPUT_TOPICS = (TOPIC_HEADING, TOPIC_DEVIATION, TOPIC_TRUE, TOPIC_DIAGNOSTICS)


def msgtype(kind: type) -> str:
    """'pkg/msg/Type' of a message class (sensor_msgs.msg.Imu -> 'sensor_msgs/msg/Imu')."""
    return f"{kind.__module__.split('.')[0]}/msg/{kind.__name__}"


MESSAGE_TYPES: dict[str, str] = {topic: msgtype(kind) for topic, kind in MESSAGE_CLASSES.items()}
"""'pkg/msg/Type' of every topic of the contract (what a bag records)."""

FLAGGED_VARIANCE = 1e3
"""The flag rule: a heading variance at or above this [rad²] marks an output its inputs do not support
(the sensor writes :data:`UNKNOWN_VARIANCE`, 1e6, for those; a valid variance is below 1 rad²)."""


# -- time ----------------------------------------------------------------------------------------
def stamp_to_ns(stamp: Time) -> int:
    """A builtin_interfaces/Time in nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    """Nanoseconds (≥ 0) as builtin_interfaces/Time."""
    ns = max(0, int(ns))
    return Time(sec=ns // NS, nanosec=ns % NS)


def stamp_s(msg: Any) -> float:
    """The header stamp of a message in seconds."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


# -- inputs: encode (ship_motion_node, generate, tests) -------------------------------------------
def fix_message(
    stamp_ns: int,
    latitude: float,
    longitude: float = 0.0,
    status: int = NavSatStatus.STATUS_FIX,
    frame_id: str = "gps",
) -> NavSatFix:
    """NavSatFix at latitude/longitude [rad] (written in degrees, as the message defines)."""
    msg = NavSatFix()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.status.status = int(status)
    msg.status.service = NavSatStatus.SERVICE_GPS
    msg.latitude = math.degrees(latitude)
    msg.longitude = math.degrees(longitude)
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
    return msg


def vel_message(stamp_ns: int, v_east: float, v_north: float, frame_id: str = "gps") -> TwistStamped:
    """TwistStamped in ENU world axes (linear.x = east, linear.y = north) [m/s], as nmea_navsat_driver."""
    msg = TwistStamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = float(v_east)
    msg.twist.linear.y = float(v_north)
    return msg


def odom_message(
    stamp_ns: int,
    heading: float,
    v_east: float,
    v_north: float,
    heading_rate: float = 0.0,
    east: float = 0.0,
    north: float = 0.0,
    frame_id: str = "odom",
    child_frame_id: str = "base_link",
) -> Odometry:
    """Odometry: ENU pose with yaw = π/2 − heading [rad], twist in the body frame (forward, left, up)
    from the ENU velocity [m/s], yaw rate = −heading_rate [rad/s]."""
    msg = Odometry()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(east), float(north)
    yaw = math.pi / 2 - heading
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    s, c = math.sin(heading), math.cos(heading)
    msg.twist.twist.linear.x = v_east * s + v_north * c  # forward
    msg.twist.twist.linear.y = -v_east * c + v_north * s  # left
    msg.twist.twist.angular.z = -float(heading_rate)
    return msg


# -- inputs: decode (the sensor's door) ----------------------------------------------------------
def parse_fix(msg: NavSatFix, receive_ns: int, params: CompassParameters) -> FixSample:
    """The fix sample of a NavSatFix (raises :class:`~gyrocompass_sim.sensor.samples.InputRejected`)."""
    return fix_sample(
        stamp_to_ns(msg.header.stamp), receive_ns, float(msg.latitude), int(msg.status.status), params
    )


def parse_vel(msg: TwistStamped, receive_ns: int) -> VelSample:
    """The velocity sample of a TwistStamped in ENU world axes (linear.x = east, linear.y = north)."""
    return vel_sample(
        stamp_to_ns(msg.header.stamp), receive_ns, float(msg.twist.linear.x), float(msg.twist.linear.y)
    )


def parse_odom(msg: Odometry, receive_ns: int, twist_frame: str = "body") -> VelSample:
    """The velocity sample (with heading and rate) of an Odometry; see :func:`odom_sample`."""
    q = msg.pose.pose.orientation
    return odom_sample(
        stamp_to_ns(msg.header.stamp),
        receive_ns,
        (float(q.x), float(q.y), float(q.z), float(q.w)),
        float(msg.twist.twist.linear.x),
        float(msg.twist.twist.linear.y),
        float(msg.twist.twist.angular.z),
        twist_frame,
    )


def parse_fix_bytes(data: bytes | memoryview, receive_ns: int, params: CompassParameters) -> FixSample:
    """:func:`parse_fix` of a serialised NavSatFix (raises InputRejected, or :class:`.cdr.CdrError`)."""
    stamp, latitude, status = cdr.decode_navsatfix(data)
    return fix_sample(stamp, receive_ns, latitude, status, params)


def parse_vel_bytes(data: bytes | memoryview, receive_ns: int) -> VelSample:
    """:func:`parse_vel` of a serialised TwistStamped."""
    stamp, v_east, v_north = cdr.decode_twist_stamped(data)
    return vel_sample(stamp, receive_ns, v_east, v_north)


def parse_odom_bytes(data: bytes | memoryview, receive_ns: int, twist_frame: str = "body") -> VelSample:
    """:func:`parse_odom` of a serialised Odometry."""
    stamp, orientation, forward, left, yaw_rate = cdr.decode_odometry(data)
    return odom_sample(stamp, receive_ns, orientation, forward, left, yaw_rate, twist_frame)


# -- outputs: encode -----------------------------------------------------------------------------
def heading_to_yaw(heading: float) -> float:
    """ENU yaw = π/2 − heading, wrapped to (−π, π] [rad] (REP-103)."""
    return wrap_angle(math.pi / 2 - heading)


def _diag3(a: float, b: float, c: float) -> Sequence[float]:
    return [a, 0.0, 0.0, 0.0, b, 0.0, 0.0, 0.0, c]


_NO_ACCELERATION_COVARIANCE = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
_RATE_COVARIANCE = tuple(_diag3(UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, RATE_OF_TURN_VARIANCE))


def imu_fields(
    heading: float, rate_of_turn: float, variance: float
) -> tuple[tuple[float, float, float, float], tuple[float, ...], float]:
    """The Imu layout of a heading (REP-145): the ENU orientation quaternion (x, y, z, w) of yaw
    π/2 − heading, the orientation covariance (roll/pitch unknown, the heading variance [rad²] in [8])
    and angular_velocity.z = −rate_of_turn [rad/s]. :func:`imu_message` and :func:`imu_bytes` both
    build from it."""
    yaw = heading_to_yaw(heading)
    orientation = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    return orientation, tuple(_diag3(UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, variance)), -rate_of_turn


def imu_message(stamp_ns: int, frame_id: str, heading: float, rate_of_turn: float, variance: float) -> Imu:
    """sensor_msgs/Imu (REP-145): yaw-only ENU orientation, heading variance in orientation_covariance[8],
    roll/pitch unknown (:data:`UNKNOWN_VARIANCE`), yaw rate −rate_of_turn in angular_velocity.z,
    no linear acceleration (covariance[0] = −1)."""
    orientation, covariance, yaw_rate = imu_fields(heading, rate_of_turn, variance)
    msg = Imu()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = orientation
    msg.orientation_covariance = list(covariance)
    msg.angular_velocity.z = yaw_rate
    msg.angular_velocity_covariance = list(_RATE_COVARIANCE)
    msg.linear_acceleration_covariance = list(_NO_ACCELERATION_COVARIANCE)
    return msg


@functools.lru_cache(maxsize=64)
def _imu_encoder(frame_id: str) -> cdr.ImuEncoder:
    """The Imu layout of :func:`imu_fields` for ``frame_id``, its constant fields packed once."""
    return cdr.ImuEncoder(
        frame_id,
        tuple(_diag3(UNKNOWN_VARIANCE, UNKNOWN_VARIANCE, 0.0))[:8],
        _RATE_COVARIANCE,
        (0.0, 0.0, 0.0),
        _NO_ACCELERATION_COVARIANCE,
    )


def imu_bytes(stamp_ns: int, frame_id: str, heading: float, rate_of_turn: float, variance: float) -> bytes:
    """The serialised :func:`imu_message` of the same arguments, built without a message object (the
    fields of :func:`imu_fields`; the constant ones packed once per frame_id)."""
    yaw = heading_to_yaw(heading)
    return _imu_encoder(frame_id).encode(
        stamp_ns, (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)), variance, (0.0, 0.0, -rate_of_turn)
    )


def deviation_message(
    stamp_ns: int, frame_id: str, alpha_star: float, x1: float, total: float
) -> Vector3Stamped:
    """geometry_msgs/Vector3Stamped [rad]: x = α*, y = x1 = α − α*, z = published − true heading."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = float(alpha_star), float(x1), float(total)
    return msg


def heading_messages(out: HeadingOutput, frame_id: str, publish_true: bool) -> list[tuple[str, Any]]:
    """The (topic, message) pairs of one heading output: heading, heading/deviation, heading/true."""
    msgs: list[tuple[str, Any]] = [
        (TOPIC_HEADING, imu_message(out.stamp_ns, frame_id, out.heading, out.rate_of_turn, out.variance)),
        (
            TOPIC_DEVIATION,
            deviation_message(out.stamp_ns, frame_id, out.alpha_star, out.x1, out.total_deviation),
        ),
    ]
    if publish_true:
        msgs.append((TOPIC_TRUE, imu_message(out.stamp_ns, frame_id, out.true_heading, out.true_rate, 0.0)))
    return msgs


def heading_payloads(out: HeadingOutput, frame_id: str, publish_true: bool) -> list[tuple[str, bytes]]:
    """:func:`heading_messages` serialised (the same topics and fields), without message objects."""
    stamp = out.stamp_ns
    payloads = [
        (TOPIC_HEADING, imu_bytes(stamp, frame_id, out.heading, out.rate_of_turn, out.variance)),
        (
            TOPIC_DEVIATION,
            cdr.encode_vector3_stamped(
                stamp, frame_id, float(out.alpha_star), float(out.x1), float(out.total_deviation)
            ),
        ),
    ]
    if publish_true:
        payloads.append((TOPIC_TRUE, imu_bytes(stamp, frame_id, out.true_heading, out.true_rate, 0.0)))
    return payloads


# -- outputs: decode -----------------------------------------------------------------------------
def imu_heading(msg: Imu) -> float:
    """The heading [rad, clockwise from North, in [0, 2π)] carried by an Imu from :func:`imu_message`."""
    q = msg.orientation
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return (math.pi / 2 - yaw) % TWO_PI


def imu_variance(msg: Imu) -> float:
    """The heading variance [rad²] of an Imu from :func:`imu_message`."""
    return float(msg.orientation_covariance[8])


def is_flagged(msg: Imu) -> bool:
    """The flag rule: the output is not supported by its inputs (variance ≥ :data:`FLAGGED_VARIANCE`,
    or not a number)."""
    return not imu_variance(msg) < FLAGGED_VARIANCE


def decode_deviation(msg: Vector3Stamped) -> tuple[float, float, float]:
    """(α*, x1, published − true heading) [rad] of a heading/deviation message."""
    return float(msg.vector.x), float(msg.vector.y), float(msg.vector.z)


# -- diagnostics ---------------------------------------------------------------------------------
DIAGNOSTIC_LEVELS = {
    LEVEL_OK: DiagnosticStatus.OK,
    LEVEL_WARN: DiagnosticStatus.WARN,
    LEVEL_ERROR: DiagnosticStatus.ERROR,
    LEVEL_STALE: DiagnosticStatus.STALE,
}
"""diagnostic_msgs level of each sensor level."""

KEY_STATE = "state"
KEY_COMPASS = "compass"
KEY_EPSILON = "epsilon_deg"
KEY_START = "start"
KEY_STARTED_AT = "started_at_s"
KEY_CORRECTION = "correction"
KEY_OUTPUT_TIME = "output_time"
KEY_STATE_TIME = "state_time_s"
KEY_OUTPUT_AGE_MAX = "output_age_max_s"
"""Node: the largest clock − stamp of an output when it was published [s] (0 in real time; under sim time up
to one /clock step, the grid points of a step being published when the step arrives)."""
KEY_START_ERROR = "start_heading_error_deg"
KEY_DAMPING = "damping"
KEY_DAMPING_K_NS = "damping_k_ns"
KEY_DAMPING_K_EW = "damping_k_ew"
KEY_DAMPING_TAU = "damping_tau_s"
KEY_DAMPING_K_T = "damping_k_t"
KEY_DAMPING_DRIVER = "damping_driver"
DAMPING_KEYS = (
    KEY_DAMPING,
    KEY_DAMPING_K_NS,
    KEY_DAMPING_K_EW,
    KEY_DAMPING_TAU,
    KEY_DAMPING_K_T,
    KEY_DAMPING_DRIVER,
)
"""The damping the compass ran with (compare rebuilds the compass from them)."""
KEY_VALVE = "valve"
KEY_VALVE_OPEN = "valve_open"
KEY_SETTLED = "settled"
KEY_B_NS = "b_ns_rad"
KEY_B_EW = "b_ew_rad"
KEY_ALPHA = "alpha_rad"
KEY_BETA = "beta_rad"
KEY_GAMMA = "gamma_rad"
KEY_DELTA = "delta_rad"
KEY_DELTA_STAR = "delta_star_rad"
KEY_ALPHA_STAR = "alpha_star_rad"
KEY_BALLISTIC = "ballistic_deviation_rad"
KEY_HEADING = "heading_deg"
KEY_SUPPORTED = "supported"
STATE_KEYS = (KEY_ALPHA, KEY_BETA, KEY_GAMMA, KEY_DELTA, KEY_DELTA_STAR, KEY_ALPHA_STAR)
"""The gyrosphere state and its equilibrium in the diagnostics (at the output's time) [rad]."""


def _age(value: float | None) -> str:
    return "never" if value is None else f"{value:.3f}"


def sensor_key_values(status: SensorStatus) -> dict[str, str]:
    """The diagnostics values of a sensor status, by key (angles in rad unless the key ends _deg)."""
    source = status.velocity_source
    values = {
        KEY_STATE: status.state,
        KEY_CORRECTION: status.correction,
        "correction_active": status.correction_active,
        KEY_COMPASS: status.compass,
        KEY_EPSILON: f"{math.degrees(status.epsilon):.4f}",
        KEY_START: status.start,
        KEY_START_ERROR: f"{status.start_heading_error_deg:g}",
        "fix_age_s": _age(status.fix_age_s),
        f"{source}_age_s": _age(status.velocity_age_s),
        "input_timeout_s": f"{status.input_timeout_s:g}",
        "accel_ready": str(status.accel_ready).lower(),
        "accel_samples": str(status.accel_samples),
        "accel_window_s": f"{status.accel_window_s:g}",
        "accel_fit_order": str(status.accel_fit_order),
        KEY_OUTPUT_TIME: status.output_time,
        "output_delay_s": f"{status.output_delay_s:g}",
        "input_lag_s": _age(status.input_lag_s),
        f"{source}_stamp_offset_s": f"{status.velocity_stamp_offset_s:.3f}",
        "fix_stamp_offset_s": f"{status.fix_stamp_offset_s:.3f}",
        "unsupported_outputs": str(status.unsupported_outputs),
        "reintegrating_s": "0" if not status.reintegrating_s else f"{status.reintegrating_s:.3f}",
        "reintegrations": str(status.reintegrations),
        "reintegrations_abandoned": str(status.reintegrations_abandoned),
        "estimator_resets": str(status.estimator_resets),
        "out_of_order_dropped": str(status.out_of_order_dropped),
        "clock_jumps_back": str(status.clock_jumps_back),
        "rejected_fix": str(status.rejected_fix),
        f"rejected_{source}": str(status.rejected_velocity),
        "integration_time_s": f"{status.integration_time_s:.3f}",
        KEY_STARTED_AT: "never" if status.started_at_s is None else f"{status.started_at_s:.9f}",
        "integration_restarts": str(status.integration_restarts),
        KEY_DAMPING: status.damping,
        KEY_DAMPING_K_NS: f"{status.damping_k_ns:.9g}",
        KEY_DAMPING_K_EW: f"{status.damping_k_ew:.9g}",
        KEY_DAMPING_TAU: f"{status.damping_tau_s:.9g}",
        KEY_DAMPING_K_T: f"{status.damping_k_t:.9g}",
        KEY_DAMPING_DRIVER: status.damping_driver or "none",
        KEY_VALVE: status.valve,
        "settle_time_s": "never" if status.settle_time_s is None else f"{status.settle_time_s:.1f}",
    }
    out = status.output
    if out is not None:
        values.update(
            {
                KEY_HEADING: f"{math.degrees(out.heading):.4f}",
                "heading_variance_rad2": f"{out.variance:.6e}",
                KEY_SUPPORTED: str(out.supported).lower(),
                KEY_STATE_TIME: f"{out.state_time_ns / NS:.9f}",
                KEY_ALPHA: f"{out.alpha:.9e}",
                KEY_BETA: f"{out.beta:.9e}",
                KEY_GAMMA: f"{out.gamma:.9e}",
                KEY_DELTA: f"{out.delta:.9e}",
                KEY_DELTA_STAR: f"{out.delta_star:.9e}",
                KEY_ALPHA_STAR: f"{out.alpha_star:.9e}",
                KEY_BALLISTIC: f"{out.x1:.9e}",
                "latitude_deg": f"{math.degrees(out.latitude):.6f}",
                KEY_VALVE_OPEN: str(out.valve_open).lower(),
                KEY_SETTLED: str(out.settled).lower(),
                KEY_B_NS: f"{out.b_ns:.9e}",
                KEY_B_EW: f"{out.b_ew:.9e}",
            }
        )
    return values


def node_key_values(
    *,
    source: str,
    ticks: int,
    late_ticks: int,
    skipped_ticks: int,
    ticks_per_callback_max: int,
    output_age_max_s: float,
    received_fix: int,
    received_velocity: int,
    fix_publishers: int,
    velocity_publishers: int,
    nmea_udp: str,
    bag_path: str,
    bag_messages: int | None = None,
    bag_unflushed: int | None = None,
    bag_error: str = "",
    nmea_sent: int | None = None,
    nmea_errors: int | None = None,
) -> dict[str, str]:
    """The node's own diagnostics values (ticks, inputs, transport, bag), by key."""
    values = {
        "ticks": str(ticks),
        "late_ticks": str(late_ticks),
        "skipped_ticks": str(skipped_ticks),
        "ticks_per_callback_max": str(ticks_per_callback_max),
        KEY_OUTPUT_AGE_MAX: f"{output_age_max_s:.3f}",
        "received_fix": str(received_fix),
        f"received_{source}": str(received_velocity),
        "fix_publishers": str(fix_publishers),
        f"{source}_publishers": str(velocity_publishers),
        "nmea_udp": nmea_udp or "off",
        "bag_path": bag_path or "off",
    }
    if bag_messages is not None:
        values["bag_messages"] = str(bag_messages)
        values["bag_unflushed"] = str(bag_unflushed)
    if bag_error:
        values["bag_error"] = bag_error
    if nmea_sent is not None:
        values["nmea_sent"] = str(nmea_sent)
        values["nmea_errors"] = str(nmea_errors)
    return values


def diagnostics_message(status: SensorStatus) -> DiagnosticArray:
    """The DiagnosticArray of a sensor status: one status ``<name>: gyrocompass``."""
    entry = DiagnosticStatus()
    entry.name = f"{status.name}: gyrocompass"
    entry.hardware_id = f"gyrocompass_sim/{status.compass}"
    entry.level = DIAGNOSTIC_LEVELS[status.level]
    entry.message = status.message
    entry.values = [KeyValue(key=k, value=v) for k, v in sensor_key_values(status).items()]
    array = DiagnosticArray()
    array.header.stamp = ns_to_stamp(status.stamp_ns)
    array.status = [entry]
    return array


def diagnostics_bytes(status: SensorStatus, extra: Mapping[str, str] | None = None) -> bytes:
    """:func:`diagnostics_message` serialised (with ``extra`` values appended, as :func:`add_key_values`),
    built without message objects."""
    values = list(sensor_key_values(status).items())
    if extra:
        values.extend(extra.items())
    entry = (
        DIAGNOSTIC_LEVELS[status.level],
        f"{status.name}: gyrocompass",
        status.message,
        f"gyrocompass_sim/{status.compass}",
        values,
    )
    return cdr.encode_diagnostic_array(status.stamp_ns, "", [entry])


def add_key_values(array: DiagnosticArray, values: Mapping[str, str]) -> None:
    """Append values (e.g. :func:`node_key_values`) to the gyrocompass status of a DiagnosticArray."""
    array.status[0].values.extend(KeyValue(key=k, value=v) for k, v in values.items())


def diagnostics_values(msg: DiagnosticArray) -> dict[str, str] | None:
    """The values of the gyrocompass status of a DiagnosticArray by key (None if it has none)."""
    for status in msg.status:
        values = {kv.key: kv.value for kv in status.values}
        if KEY_STATE in values:
            return values
    return None
