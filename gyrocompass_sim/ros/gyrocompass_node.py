"""``gyrocompass_node``: the simulated gyrocompass as a heading sensor in a ROS 2 graph.

Subscribes ``fix`` (sensor_msgs/NavSatFix) and ``vel`` (geometry_msgs/TwistStamped, ENU) or ``odom``
(nav_msgs/Odometry); publishes ``heading`` and ``heading/true`` (sensor_msgs/Imu), ``heading/deviation``
(geometry_msgs/Vector3Stamped) at ``rate_hz``, ``diagnostics`` (diagnostic_msgs/DiagnosticArray) at
1 Hz, and optionally NMEA 0183 over UDP. All logic lives in the ROS-free sensor
(:class:`~gyrocompass_sim.sensor.compass.CompassSensor`) behind the message contract
(:class:`~gyrocompass_sim.rosmsg.pipeline.CompassPipeline`); this module only wires it to rclpy
(parameters, timers, subscriptions, publishers). With
``use_sim_time:=true`` the node integrates ``/clock`` time.

Ticks. In real time the pipeline is ticked at each timer callback, at the clock's value then. Under
``use_sim_time`` the node ticks on the grid k/``rate_hz`` of sim time: when ``/clock`` has advanced by
several periods since the last tick (a coarse clock, or a node falling behind a fast one), the pipeline
is ticked once for every grid point passed, each output stamped with its own state time, so the
output rate is ``rate_hz`` of sim time whatever the clock's step. At most
:data:`MAX_TICKS_PER_CALLBACK` grid points are run per callback; the older ones of a larger jump are
skipped (integrated over in one step, not published), counted as ``skipped_ticks`` and reported.
Before ticking, the node takes every input message already delivered to its subscriptions (rclpy's
executor would otherwise take one per subscription per spin while ``/clock`` always jumps to the
newest value: under load the inputs fell seconds behind the clock and overflowed the queue).

With ``bag_path`` set, the node records its inputs as received and every output it publishes into a new
rosbag2 MCAP bag (:class:`~gyrocompass_sim.bag.bagio.BagWriter`), log time = the node clock (sim time
under ``use_sim_time``). An existing path is refused at start (exit status 2). Pending messages are
flushed to disk at least every second (wall clock), so a SIGKILL loses about one second at most;
SIGINT and SIGTERM stop the node after the callback in progress and close the bag with every message.
The node's part of ``diagnostics`` reports ticks, inputs received and their matched publishers, and
the bag's message count and unflushed messages.
"""

from __future__ import annotations

import difflib
import sys
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType, ROSClock
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import NavSatFix

from ..core.params import ParameterError
from ..errors import one_line
from ..rosmsg.contract import (
    MESSAGE_CLASSES,
    TOPIC_DEVIATION,
    TOPIC_DIAGNOSTICS,
    TOPIC_FIX,
    TOPIC_HEADING,
    TOPIC_ODOM,
    TOPIC_TRUE,
    TOPIC_VEL,
    add_key_values,
    diagnostics_bytes,
    msgtype,
    node_key_values,
)
from ..rosmsg.pipeline import CompassPipeline
from ..sensor import nmea
from ..sensor.config import SPECS, ParameterSpec, PipelineConfig, validate_parameter
from ..sensor.samples import INPUT_FIX, INPUT_ODOM, INPUT_VEL, NS
from ..sensor.ticker import GridTicker
from ..signals import StopFlag
from .node_help import help_text, wants_help

if TYPE_CHECKING:
    from ..bag.bagio import BagWriter

INPUT_QOS = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
"""Best effort matches both reliable and best-effort publishers (drivers use either); deep enough for
the samples of a coarse sim-time clock step (200 s of 10 Hz input)."""
MAX_TICKS_PER_CALLBACK = 1000
"""Sim time: at most this many grid points are ticked per timer callback (100 s of sim time at 10 Hz): a
node stalled for a wall second at 100x catches up instead of skipping."""
OUTPUT_DEPTH = MAX_TICKS_PER_CALLBACK + 10
"""Publisher history of the outputs: a whole callback's burst of ticks for a reliable subscriber."""
ROS_PARAMETERS = frozenset({"use_sim_time", "start_type_description_service"})
"""Parameters rclpy itself declares on every node."""
DRAIN_EVERY_TICKS = 50
"""Sim time: while catching up on many grid points, take the delivered inputs every this many ticks."""
DRAIN_LIMIT = 10_000
"""At most this many messages per input subscription are taken before one tick."""
BAG_FLUSH_PERIOD_S = 1.0
"""Wall-clock period of the bag flush timer (the bag's chunk interval is 1 s too)."""


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """A ParameterDescriptor with description, allowed values and range; numbers accept int or float."""
    desc = ParameterDescriptor(
        description=spec.description,
        additional_constraints=f"allowed: {spec.allowed}",
        read_only=spec.read_only,
    )
    default = spec.default
    if (
        spec.choices is None
        and spec.low is not None
        and spec.high is not None
        and not isinstance(default, bool)
    ):
        if isinstance(default, int):
            desc.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=0)]
        else:
            desc.floating_point_range = [
                FloatingPointRange(from_value=spec.low, to_value=spec.high, step=0.0)
            ]
            desc.dynamic_typing = True  # accept `rate_hz: 100` (an integer) from a parameter file
    if isinstance(default, list):
        desc.floating_point_range = []
        desc.dynamic_typing = True  # accept integer lists such as [0, 0, 0, 0]
    return desc


def check_overrides(overrides: Mapping[str, Any], known: set[str]) -> None:
    """Refuse parameters given to the node (``-p``, ``--params-file``) that it does not have: rclpy would
    ignore them silently, and a misspelled ``rate_hzz`` would then run at the default. Raises
    :class:`ParameterError` naming the key and the nearest valid one."""
    for name in overrides:
        if name in known or name in ROS_PARAMETERS or name.startswith("qos_overrides."):
            continue
        close = difflib.get_close_matches(name, sorted(known), n=1)
        hint = f" (did you mean {close[0]}?)" if close else ""
        raise ParameterError(
            f"{name} is not a parameter of gyrocompass_node{hint}; see gyrocompass_node --help"
        )


class GyrocompassNode(Node):
    """The ROS wrapper of :class:`CompassPipeline`."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("gyrocompass_node", **kwargs)
        self._ready = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        for spec in SPECS:
            self.declare_parameter(spec.name, spec.default, descriptor(spec))
        check_overrides(self._parameter_overrides, {spec.name for spec in SPECS})
        config = PipelineConfig.from_mapping(
            {spec.name: self.get_parameter(spec.name).value for spec in SPECS}
        )
        config.compass_parameters()  # raises ParameterError for an impossible combination
        self.pipeline = CompassPipeline(config, name=self.get_fully_qualified_name())
        self._output_pubs: dict[str, Any] = {
            topic: self.create_publisher(MESSAGE_CLASSES[topic], topic, depth)
            for topic, depth in (
                (TOPIC_HEADING, OUTPUT_DEPTH),
                (TOPIC_DEVIATION, OUTPUT_DEPTH),
                (TOPIC_DIAGNOSTICS, 10),
            )
        }
        self._subscriptions_in: list[Any] = []
        self._timer = None
        self._nmea_timer = None
        self._nmea: nmea.UdpSender | None = None
        self._ticks = 0
        self._late_ticks = 0
        self._last_tick_ns: int | None = None
        self._output_age_max_ns = 0  # clock at publication − output stamp, largest so far (sim time)
        self._grid = GridTicker(int(round(NS / config.rate_hz)), MAX_TICKS_PER_CALLBACK)  # sim time
        self._received = {INPUT_FIX: 0, INPUT_VEL: 0, INPUT_ODOM: 0}
        self._bag: BagWriter | None = None
        self._bag_error = ""
        self._bag_timer = None
        self._apply(config, None)
        if config.bag_path:
            self._open_bag(config.bag_path)  # last: nothing is left open if the node fails before
        self._ready = True
        self.get_logger().info(
            f"compass {self.pipeline.params.name}, {config.rate_hz:g} Hz, correction {config.correction}, "
            f"velocity from {config.velocity_source}, NMEA {config.nmea_udp or 'off'}, "
            f"bag {config.bag_path or 'off'}"
        )

    # -- parameters ----------------------------------------------------------------------------
    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate each parameter (name, value and allowed range in the reason) and the combination."""
        changes: dict[str, Any] = {}
        for param in parameters:
            if param.name not in {s.name for s in SPECS}:
                continue  # use_sim_time and other rclpy parameters
            try:
                changes[param.name] = validate_parameter(param.name, param.value)
            except Exception as error:  # noqa: BLE001 - a bad value or file is refused, never a crash
                return SetParametersResult(successful=False, reason=one_line(error))
        if self._ready and changes:
            try:
                self.pipeline.config.replace(**changes).compass_parameters()
            except Exception as error:  # noqa: BLE001 - e.g. the running compass's file garbled since
                return SetParametersResult(successful=False, reason=one_line(error))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, parameters: list[Parameter]) -> None:
        if not self._ready:
            return
        changes = {p.name: p.value for p in parameters if p.name in {s.name for s in SPECS}}
        if changes:
            old = self.pipeline.config
            try:
                self._apply(old.replace(**changes), old)
            except Exception as error:  # noqa: BLE001 - validated just before; a file may change in between
                self.get_logger().error(f"parameter change not applied: {one_line(error)}")

    def _apply(self, config: PipelineConfig, old: PipelineConfig | None) -> None:
        """Reconfigure the pipeline and recreate the timers, subscriptions and sender that changed."""
        if old is not None:
            self.pipeline.configure(config)
        if old is None or old.rate_hz != config.rate_hz:
            if self._timer is not None:
                self.destroy_timer(self._timer)
            self._timer = self.create_timer(1.0 / config.rate_hz, self._on_tick)
            self._last_tick_ns = None
            self._grid.set_period(int(round(NS / config.rate_hz)))  # continues after the last tick
        if old is None or old.velocity_source != config.velocity_source:
            for sub in self._subscriptions_in:
                self.destroy_subscription(sub)
            # raw: the callbacks get the CDR bytes, decoded by rosmsg.cdr without message objects
            self._subscriptions_in = [
                self.create_subscription(NavSatFix, TOPIC_FIX, self._on_fix, INPUT_QOS, raw=True)
            ]
            if config.velocity_source == INPUT_VEL:
                self._subscriptions_in.append(
                    self.create_subscription(TwistStamped, TOPIC_VEL, self._on_vel, INPUT_QOS, raw=True)
                )
            else:
                self._subscriptions_in.append(
                    self.create_subscription(Odometry, TOPIC_ODOM, self._on_odom, INPUT_QOS, raw=True)
                )
        if config.publish_true_heading and TOPIC_TRUE not in self._output_pubs:
            self._output_pubs[TOPIC_TRUE] = self.create_publisher(MESSAGE_CLASSES[TOPIC_TRUE], TOPIC_TRUE, 10)
        elif not config.publish_true_heading and TOPIC_TRUE in self._output_pubs:
            self.destroy_publisher(self._output_pubs.pop(TOPIC_TRUE))
        if old is None or (old.nmea_udp, old.nmea_rate_hz) != (config.nmea_udp, config.nmea_rate_hz):
            if self._nmea_timer is not None:
                self.destroy_timer(self._nmea_timer)
                self._nmea_timer = None
            if self._nmea is not None:
                self._nmea.close()
                self._nmea = None
            if config.nmea_udp:
                self._nmea = nmea.UdpSender(config.nmea_udp)
                self._nmea_timer = self.create_timer(1.0 / config.nmea_rate_hz, self._on_nmea)
        self._add_bag_topics()

    # -- bag -----------------------------------------------------------------------------------
    def _open_bag(self, path: str) -> None:
        """Create the bag (raises BagError, e.g. BagExistsError for an existing path) and its topics.
        The bag tools are imported only here: without ``bag_path`` the node needs no rosbags."""
        from ..bag.bagio import BagError, BagWriter

        try:
            bag = BagWriter(path)
            bag.open()
        except BagError as error:
            raise ParameterError(str(error)) from None  # it names the path
        self._bag = bag
        try:
            self._add_bag_topics()
        except BagError as error:
            self._close_bag()
            raise ParameterError(str(error)) from None
        # Wall clock: the flush must happen while sim time stands still (no /clock) too.
        self._bag_timer = self.create_timer(
            BAG_FLUSH_PERIOD_S, self._flush_bag, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def _add_bag_topics(self) -> None:
        """Declare the current inputs and outputs (resolved names, remappings applied) in the bag."""
        if self._bag is None:
            return
        endpoints = [(s.topic_name, s.msg_type) for s in self._subscriptions_in]
        endpoints += [(p.topic_name, p.msg_type) for p in self._output_pubs.values()]
        for name, kind in endpoints:
            self._bag.add_topic(name, msgtype(kind))

    def _record(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one serialised message to the bag; a failing bag is closed and reported, never a crash."""
        if self._bag is None:
            return

        try:
            self._bag.write(topic, stamp_ns, data)
        except Exception as error:  # noqa: BLE001 - a failing bag never stops the sensor
            self._bag_error = str(error)
            self.get_logger().error(f"bag recording stopped: {error}")
            self._close_bag()

    def _flush_bag(self) -> None:
        if self._bag is None:
            return

        try:
            self._bag.flush_if_due()
        except Exception as error:  # noqa: BLE001 - a failing bag never stops the sensor
            self._bag_error = str(error)
            self.get_logger().error(f"bag recording stopped: {error}")
            self._close_bag()

    def _close_bag(self) -> None:
        bag, self._bag = self._bag, None
        if self._bag_timer is not None:
            self.destroy_timer(self._bag_timer)
            self._bag_timer = None
        if bag is None:
            return

        try:
            bag.close()
        except Exception as error:  # noqa: BLE001 - e.g. abort() on a full disk
            self._bag_error = str(error)
            self.get_logger().error(str(error))
            return
        self.get_logger().info(f"bag {bag.path} closed: {bag.message_count} messages")

    # -- callbacks -----------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_input(self, source: str, data: bytes) -> int:
        """Count and record an input (its CDR bytes) as received; returns the receive time [ns, node
        clock]."""
        now = self._now_ns()
        self._received[source] += 1
        if self._bag is not None:
            sub = self._subscriptions_in[0 if source == INPUT_FIX else 1]
            self._record(sub.topic_name, now, data)
        return now

    # The input subscriptions are raw: each callback gets the message's CDR bytes (rosmsg.cdr decodes them).
    def _on_fix(self, data: bytes) -> None:
        self.pipeline.on_fix_bytes(data, self._on_input(INPUT_FIX, data))

    def _on_vel(self, data: bytes) -> None:
        self.pipeline.on_vel_bytes(data, self._on_input(INPUT_VEL, data))

    def _on_odom(self, data: bytes) -> None:
        self.pipeline.on_odom_bytes(data, self._on_input(INPUT_ODOM, data))

    def _drain_inputs(self) -> int:
        """Take and handle every message already delivered to the input subscriptions; returns how many."""
        taken = 0
        for sub in list(self._subscriptions_in):
            for _ in range(DRAIN_LIMIT):
                try:
                    with sub.handle:
                        message = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    break
                if message is None:
                    break
                sub.callback(message[0])
                taken += 1
        return taken

    def _on_tick(self) -> None:
        self._drain_inputs()
        now = self._now_ns()
        clock = self.get_clock()
        if isinstance(clock, ROSClock) and clock.ros_time_is_active:
            self._tick_grid(now)
            return
        self._grid.next_ns = None
        period = NS / self.pipeline.config.rate_hz
        if self._last_tick_ns is not None and now - self._last_tick_ns > 1.5 * period:
            self._late_ticks += 1  # wall-clock lateness of the timer
        self._last_tick_ns = now
        self._run_tick(now)

    def _tick_grid(self, now: int) -> None:
        """Sim time: tick every grid point k·period passed since the last one (at most
        MAX_TICKS_PER_CALLBACK; the older ones of a larger jump are skipped and reported)."""
        ticks, skipped = self._grid.due(now)
        if skipped:
            text = (
                f"sim clock {skipped * self._grid.period_ns / NS:.3f} s ahead of the next tick: {skipped} "
                "ticks skipped (not published; the sensor integrates over up to an hour, and restarts after "
                "a longer jump)"
            )
            self._late_ticks += skipped
            self.pipeline.note_event(now, text)
            self.get_logger().warning(text, throttle_duration_sec=5.0)
        if ticks:
            self._last_tick_ns = now
        for k, tick_ns in enumerate(ticks):
            if k and k % DRAIN_EVERY_TICKS == 0:
                self._drain_inputs()  # a long catch-up must not let the inputs overflow the DDS buffers
            self._output_age_max_ns = max(self._output_age_max_ns, now - tick_ns)
            self._run_tick(tick_ns)

    def _run_tick(self, tick_ns: int) -> None:
        """Tick the pipeline at ``tick_ns`` and publish (and record, logged at ``tick_ns``) its outputs,
        serialised (rosmsg.cdr: no message objects on the way)."""
        self._ticks += 1
        payloads, status = self.pipeline.tick_payloads(tick_ns)
        for topic, data in payloads:
            self._publish(topic, tick_ns, data)
        if status is not None:  # after the headings: its counts include them
            self._publish(TOPIC_DIAGNOSTICS, tick_ns, diagnostics_bytes(status, self._node_values()))

    def _publish(self, topic: str, tick_ns: int, data: bytes) -> None:
        publisher = self._output_pubs.get(topic)
        if publisher is not None:
            publisher.publish(data)
            self._record(publisher.topic_name, tick_ns, data)

    def _add_node_diagnostics(self, array: DiagnosticArray) -> None:
        """Append the node's own values (:func:`node_key_values`) to a diagnostics message."""
        add_key_values(array, self._node_values())

    def _node_values(self) -> dict[str, str]:
        """The node's own diagnostics values (ticks, receipts, bag, NMEA)."""
        config = self.pipeline.config
        source = config.velocity_source
        bag, sender = self._bag, self._nmea
        values: dict[str, str] = node_key_values(
            source=source,
            ticks=self._ticks,
            late_ticks=self._late_ticks,
            skipped_ticks=self._grid.skipped,
            ticks_per_callback_max=self._grid.most,
            output_age_max_s=self._output_age_max_ns / NS,
            received_fix=self._received[INPUT_FIX],
            received_velocity=self._received[source],
            fix_publishers=self._subscriptions_in[0].get_publisher_count(),
            velocity_publishers=self._subscriptions_in[1].get_publisher_count(),
            nmea_udp=config.nmea_udp,
            bag_path=config.bag_path,
            bag_messages=None if bag is None else bag.message_count,
            bag_unflushed=None if bag is None else bag.unflushed,
            bag_error=self._bag_error,
            nmea_sent=None if sender is None else sender.sent,
            nmea_errors=None if sender is None else sender.errors,
        )
        return values

    def _on_nmea(self) -> None:
        if self._nmea is None:
            return
        out = self.pipeline.latest
        if out is None:
            self._nmea.send(nmea.heading_sentences(None, None, False))
        else:
            valid = out.valid and out.supported
            self._nmea.send(nmea.heading_sentences(out.heading, out.rate_of_turn, valid))

    def destroy_node(self) -> None:
        """Close the bag (every message written) and the UDP socket, then destroy the node."""
        self._close_bag()
        if self._nmea is not None:
            self._nmea.close()
            self._nmea = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``gyrocompass_node`` console script: 0 after SIGINT/SIGTERM, 2 on a bad
    parameter or bag path (one line on stderr); ``--help`` prints the parameters and exits 0."""
    if wants_help(args):
        rows = ((s.name, s.default, s.allowed, s.description) for s in SPECS)
        summary = (__doc__ or "").strip().split("\n\n")[0]
        sys.stdout.write(help_text("gyrocompass_node", summary, rows))
        return 0
    code = 0
    # Flag-only SIGINT/SIGTERM handlers (rclpy's would raise KeyboardInterrupt at an arbitrary point,
    # possibly between publishing a message and writing it to the bag): the spin loop ends at its next turn.
    with StopFlag() as stop:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except Exception as error:  # noqa: BLE001 - e.g. --params-file missing or not YAML
            print(f"gyrocompass_node: error: {one_line(error)}", file=sys.stderr)
            return 2
        node = None
        executor = None
        try:
            try:
                node = GyrocompassNode()
            except (ParameterError, ParameterException):
                raise
            except Exception as error:  # noqa: BLE001 - any bad start-up input: one line, exit 2
                raise ParameterError(one_line(error)) from None
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while rclpy.ok() and not stop.reason:
                executor.spin_once(timeout_sec=0.1)
            if stop.reason:
                node.get_logger().info(f"{stop.reason}: shutting down")
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except (ParameterError, ParameterException) as error:
            print(f"gyrocompass_node: error: {error}", file=sys.stderr)
            code = 2
        finally:
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
