"""Messages in, messages out: the sensor behind the message contract, without spinning.

:class:`CompassPipeline` parses input messages into samples (:mod:`.contract`), feeds them to the
ROS-free :class:`~gyrocompass_sim.sensor.compass.CompassSensor`, and encodes what a tick produces as
``(topic, message)`` pairs. The live node and the offline replay both drive it, so the same call
sequence gives the same messages::

    pipeline = CompassPipeline(PipelineConfig(rate_hz=10.0))
    pipeline.on_fix(navsatfix_msg, receive_ns)        # sensor_msgs/NavSatFix
    pipeline.on_vel(twist_stamped_msg, receive_ns)    # geometry_msgs/TwistStamped (ENU)
    pipeline.on_odom(odometry_msg, receive_ns)        # nav_msgs/Odometry (velocity_source = odom)
    for topic, message in pipeline.tick(now_ns):      # call at rate_hz
        publish(topic, message)

The same with serialised messages (replay, and the node's raw subscriptions and publishers): the
``*_bytes`` inputs and :meth:`CompassPipeline.tick_payloads` give the same samples and the same fields
(:mod:`.cdr`), at a fraction of the cost of building message objects.
"""

from __future__ import annotations

from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import NavSatFix

from ..core import CompassParameters
from ..sensor.compass import CompassSensor, HeadingOutput, SensorStatus
from ..sensor.config import PipelineConfig
from ..sensor.samples import INPUT_FIX, INPUT_ODOM, INPUT_VEL, InputRejected
from .cdr import CdrError
from .contract import (
    MESSAGE_TYPES,
    TOPIC_DIAGNOSTICS,
    diagnostics_message,
    heading_messages,
    heading_payloads,
    parse_fix,
    parse_fix_bytes,
    parse_odom,
    parse_odom_bytes,
    parse_vel,
    parse_vel_bytes,
)

__all__ = ["CompassPipeline", "PipelineConfig"]


class CompassPipeline:
    """The sensor with message parsing in front and message building behind."""

    def __init__(self, config: PipelineConfig | None = None, name: str = "gyrocompass_node") -> None:
        self.sensor = CompassSensor(config, name=name)

    @property
    def config(self) -> PipelineConfig:
        """The sensor's configuration (the node's parameters)."""
        return self.sensor.config

    @property
    def params(self) -> CompassParameters:
        """The compass model the sensor runs."""
        return self.sensor.params

    @property
    def latest(self) -> HeadingOutput | None:
        """The newest heading output (None before the start)."""
        return self.sensor.latest

    @property
    def state(self) -> str:
        """The sensor's state (settling, settled, degraded, inputs stale, invalid)."""
        return self.sensor.state

    @property
    def message(self) -> str:
        """Why the sensor is in its state (the diagnostics message)."""
        return self.sensor.message

    @property
    def rejected(self) -> dict[str, int]:
        """Inputs rejected so far, by kind."""
        return self.sensor.rejected

    def configure(self, config: PipelineConfig) -> None:
        """Apply a new configuration (see :meth:`CompassSensor.configure`)."""
        self.sensor.configure(config)

    def note_event(self, when: int, text: str) -> None:
        """Show an event of the caller in the diagnostics for a while."""
        self.sensor.note_event(when, text)

    def on_fix(self, msg: NavSatFix, receive_ns: int) -> str | None:
        """Take a NavSatFix received at ``receive_ns``; returns why it was not used, or None."""
        try:
            sample = parse_fix(msg, receive_ns, self.sensor.params)
        except InputRejected as error:
            return self.sensor.reject(INPUT_FIX, receive_ns, str(error))
        return self.sensor.take_fix(sample, receive_ns)

    def on_vel(self, msg: TwistStamped, receive_ns: int) -> str | None:
        """Take a TwistStamped (ENU) received at ``receive_ns``; ignored unless velocity_source = vel."""
        if self.config.velocity_source != INPUT_VEL:
            return "ignored: velocity_source is not vel"
        try:
            sample = parse_vel(msg, receive_ns)
        except InputRejected as error:
            return self.sensor.reject(INPUT_VEL, receive_ns, str(error))
        return self.sensor.take_velocity(sample, INPUT_VEL, receive_ns)

    def on_odom(self, msg: Odometry, receive_ns: int) -> str | None:
        """Take an Odometry received at ``receive_ns``; ignored unless velocity_source = odom."""
        if self.config.velocity_source != INPUT_ODOM:
            return "ignored: velocity_source is not odom"
        try:
            sample = parse_odom(msg, receive_ns, self.config.odom_twist_frame)
        except InputRejected as error:
            return self.sensor.reject(INPUT_ODOM, receive_ns, str(error))
        return self.sensor.take_velocity(sample, INPUT_ODOM, receive_ns)

    def on_fix_bytes(self, data: bytes | memoryview, receive_ns: int) -> str | None:
        """:meth:`on_fix` of a serialised NavSatFix (bytes that do not decode are rejected, with why)."""
        try:
            sample = parse_fix_bytes(data, receive_ns, self.sensor.params)
        except (InputRejected, CdrError) as error:
            return self.sensor.reject(INPUT_FIX, receive_ns, _reason(INPUT_FIX, error))
        return self.sensor.take_fix(sample, receive_ns)

    def on_vel_bytes(self, data: bytes | memoryview, receive_ns: int) -> str | None:
        """:meth:`on_vel` of a serialised TwistStamped."""
        if self.config.velocity_source != INPUT_VEL:
            return "ignored: velocity_source is not vel"
        try:
            sample = parse_vel_bytes(data, receive_ns)
        except (InputRejected, CdrError) as error:
            return self.sensor.reject(INPUT_VEL, receive_ns, _reason(INPUT_VEL, error))
        return self.sensor.take_velocity(sample, INPUT_VEL, receive_ns)

    def on_odom_bytes(self, data: bytes | memoryview, receive_ns: int) -> str | None:
        """:meth:`on_odom` of a serialised Odometry."""
        if self.config.velocity_source != INPUT_ODOM:
            return "ignored: velocity_source is not odom"
        try:
            sample = parse_odom_bytes(data, receive_ns, self.config.odom_twist_frame)
        except (InputRejected, CdrError) as error:
            return self.sensor.reject(INPUT_ODOM, receive_ns, _reason(INPUT_ODOM, error))
        return self.sensor.take_velocity(sample, INPUT_ODOM, receive_ns)

    def diagnostics(self, now_ns: int) -> DiagnosticArray:
        """The diagnostics message of the sensor's status at ``now_ns``."""
        return diagnostics_message(self.sensor.status(int(now_ns)))

    def tick(self, now_ns: int) -> list[tuple[str, Any]]:
        """Advance the sensor to ``now_ns`` and return the ``(topic, message)`` pairs to publish."""
        result = self.sensor.tick(now_ns)
        out: list[tuple[str, Any]] = []
        if result.heading is not None:
            out.extend(
                heading_messages(result.heading, self.config.frame_id, self.config.publish_true_heading)
            )
        if result.status is not None:
            out.append((TOPIC_DIAGNOSTICS, diagnostics_message(result.status)))
        return out

    def tick_payloads(self, now_ns: int) -> tuple[list[tuple[str, bytes]], SensorStatus | None]:
        """:meth:`tick` with the heading outputs serialised: ``(topic, CDR bytes)`` pairs, and the sensor
        status when diagnostics are due (once a second; serialise it with
        :func:`~.contract.diagnostics_bytes`, with the caller's own values)."""
        result = self.sensor.tick(now_ns)
        payloads: list[tuple[str, bytes]] = []
        if result.heading is not None:
            config = self.config
            payloads = heading_payloads(result.heading, config.frame_id, config.publish_true_heading)
        return payloads, result.status


def _reason(source: str, error: Exception) -> str:
    if isinstance(error, CdrError):
        return f"does not decode as {MESSAGE_TYPES[source]}: {error}"
    return str(error)
