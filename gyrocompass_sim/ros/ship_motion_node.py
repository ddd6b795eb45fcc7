"""``ship_motion_node``: publishes ``fix``, ``vel`` and ``odom`` for the core's scenarios, optionally
driving ``/clock`` faster than real time (the demo graph and the test harness).

Scenarios (``scenario``): ``circulation`` (default: the paper's, 15 m/s, initial course 90°, turn
rate 0.01745 rad/s), ``steady``, ``speed-change``, ``course-change``. Latitude follows φ' = v_N/R
(trapezoidal rule in substeps ≤ 0.1 s), longitude λ' = v_E/(R cos φ).

Time: with ``clock_speedup = 0`` the samples are stamped with the node's clock, scenario time 0 being
the first timer tick. With ``clock_speedup = k > 0`` the node publishes ``/clock`` itself: a wall timer
at ``clock_rate_hz`` advances simulation time by exactly k/clock_rate_hz per firing (so results do not
depend on the machine's speed; a slow machine only lowers the achieved speed-up), publishes the
samples due in that interval at ``rate_hz`` of simulation time, then the new ``/clock``. Nodes on
``use_sim_time`` follow. After ``duration_s`` (0 = forever) the node stops and, with
``exit_at_end``, exits with status 0.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import NavSatFix

from ..core.motion import SCENARIOS, Scenario
from ..core.params import EarthConstants, ParameterError
from ..core.scenarios import ScenarioSpec, ShipTrack
from ..rosmsg.contract import (
    TOPIC_CLOCK,
    TOPIC_FIX,
    TOPIC_ODOM,
    TOPIC_VEL,
    fix_message,
    ns_to_stamp,
    odom_message,
    vel_message,
)
from ..sensor.samples import NS
from .node_help import help_text, wants_help

_SPEC = ScenarioSpec()
SCENARIO_FIELDS = tuple(ScenarioSpec.__dataclass_fields__)
"""The node parameters that define the scenario (the fields of :class:`ScenarioSpec`)."""

START_GRACE_S = 1.0
"""Wall seconds scenario time 0 is held after ``wait_for_subscribers`` is met. DDS matching is not
symmetric: this publisher counts a subscription as soon as it has discovered it, but the subscriber may
discover this publisher later, and samples sent in between never reach it (seen: a recorder missing the
first 6.7 s of a 100x run while the compass node got them, so that compare re-simulated from the wrong
motion)."""

# name, default, description, (low, high) or None
SHIP_PARAMETERS: tuple[tuple[str, Any, str, tuple[float, float] | None], ...] = (
    ("scenario", _SPEC.scenario, f"one of {', '.join(SCENARIOS)}", None),
    ("latitude_deg", 60.0, "initial latitude [deg]", (-85.0, 85.0)),
    ("longitude_deg", 0.0, "initial longitude [deg]", (-180.0, 180.0)),
    ("speed_mps", _SPEC.speed_mps, "(initial) speed over ground [m/s]", (0.0, 100.0)),
    ("course_deg", _SPEC.course_deg, "(initial) course, clockwise from North [deg]", (-360.0, 360.0)),
    (
        "turn_rate_rad_s",
        _SPEC.turn_rate_rad_s,
        "circulation: w > 0 turns to port; course-change: |rate| [rad/s]",
        (-1.0, 1.0),
    ),
    ("final_course_deg", _SPEC.final_course_deg, "course-change: final course [deg]", (-360.0, 360.0)),
    ("final_speed_mps", _SPEC.final_speed_mps, "speed-change: final speed [m/s]", (0.0, 100.0)),
    ("acceleration_mps2", _SPEC.acceleration_mps2, "speed-change: |acceleration| [m/s^2]", (1e-4, 10.0)),
    ("start_time_s", _SPEC.start_time_s, "scenario time at which the manoeuvre starts [s]", (0.0, 1e6)),
    ("duration_s", 0.0, "stop after this scenario time [s]; 0 = run forever", (0.0, 1e7)),
    ("exit_at_end", True, "exit the process once duration_s is reached", None),
    ("rate_hz", 10.0, "sample rate of fix/vel/odom in (simulation) time [Hz]", (0.1, 1000.0)),
    ("clock_speedup", 0.0, "publish /clock at this multiple of real time; 0 = no /clock", (0.0, 100000.0)),
    ("clock_rate_hz", 100.0, "wall-clock rate of /clock updates when clock_speedup > 0 [Hz]", (1.0, 1000.0)),
    ("clock_start_s", 0.0, "simulation time of scenario time 0 [s]; 0 = the wall time at start", (0.0, 1e10)),
    (
        "velocity_noise_mps",
        0.0,
        "standard deviation of white noise added to vel/odom velocity [m/s]",
        (0.0, 10.0),
    ),
    ("seed", 0, "seed of the velocity noise", None),
    (
        "wait_for_subscribers",
        0,
        "hold scenario time 0 until fix and vel/odom each have this many subscribers, then 1 s (wall) more "
        "for them to match this publisher too",
        None,
    ),
    ("frame_id", "gps", "frame_id of fix and vel", None),
    ("odom_frame_id", "odom", "header.frame_id of odom (ENU)", None),
    ("base_frame_id", "base_link", "child_frame_id of odom (its twist is in this body frame)", None),
)


def make_scenario(values: dict[str, Any]) -> Scenario:
    """The core scenario of the node's parameter values (one factory: :class:`ScenarioSpec`)."""
    return ScenarioSpec(**{name: values[name] for name in SCENARIO_FIELDS}).build()


class ShipMotionNode(Node):
    """Publishes fix/vel/odom for a scenario, optionally also /clock at a speed-up."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("ship_motion_node", **kwargs)
        for name, default, text, bounds in SHIP_PARAMETERS:
            desc = ParameterDescriptor(description=text, read_only=True)
            if bounds is not None:
                desc.floating_point_range = [
                    FloatingPointRange(from_value=bounds[0], to_value=bounds[1], step=0.0)
                ]
                desc.dynamic_typing = True
            self.declare_parameter(name, default, desc)
        self.values = {name: self.get_parameter(name).value for name, *_ in SHIP_PARAMETERS}
        for name, _, _, bounds in SHIP_PARAMETERS:  # integers from parameter files bypass the double range
            value = self.values[name]
            if bounds is not None and not (
                isinstance(value, int | float) and bounds[0] <= value <= bounds[1] and math.isfinite(value)
            ):
                raise ParameterError(
                    f"{name} = {value!r} is outside the allowed range [{bounds[0]:g}, {bounds[1]:g}]"
                )
        self.scenario = make_scenario(self.values)
        earth = EarthConstants()
        self.track = ShipTrack(
            self.scenario,
            math.radians(self.values["latitude_deg"]),
            math.radians(self.values["longitude_deg"]),
            earth.radius,
        )
        self.rng = np.random.default_rng(int(self.values["seed"]))
        self.done = False
        self.started = False
        self._matched_at: float | None = None
        self.samples = 0
        self.fix_pub = self.create_publisher(NavSatFix, TOPIC_FIX, 10)
        self.vel_pub = self.create_publisher(TwistStamped, TOPIC_VEL, 10)
        self.odom_pub = self.create_publisher(Odometry, TOPIC_ODOM, 10)
        self.sample_period = 1.0 / float(self.values["rate_hz"])
        self.duration = float(self.values["duration_s"])
        speedup = float(self.values["clock_speedup"])
        self.clock_pub = None
        if speedup > 0.0:
            start = float(self.values["clock_start_s"]) or float(math.floor(time.time()))
            self.origin_ns = int(round(start * NS))
            self.clock_pub = self.create_publisher(Clock, TOPIC_CLOCK, 10)
            self.sim_step = speedup / float(self.values["clock_rate_hz"])
            self.sim_t = 0.0
            self.next_sample = 0
            self.wall_start = time.monotonic()
            self.create_timer(1.0 / float(self.values["clock_rate_hz"]), self._on_clock_step)
            self._publish_clock(0.0)
        else:
            self.origin_ns = None
            self.create_timer(self.sample_period, self._on_sample_timer)
        self.get_logger().info(
            f"scenario {self.values['scenario']} at {self.values['latitude_deg']:g} deg, "
            f"{self.values['rate_hz']:g} Hz" + (f", /clock at {speedup:g}x" if speedup else "")
        )

    # -- timing --------------------------------------------------------------------------------
    def _publish_clock(self, t: float) -> None:
        assert self.clock_pub is not None and self.origin_ns is not None
        self.clock_pub.publish(Clock(clock=ns_to_stamp(self.origin_ns + int(round(t * NS)))))

    def _subscribers_ready(self) -> bool:
        """True once fix and vel (or odom) each have ``wait_for_subscribers`` matched subscribers."""
        if self.started:
            return True
        needed = int(self.values["wait_for_subscribers"])
        velocity = max(self.vel_pub.get_subscription_count(), self.odom_pub.get_subscription_count())
        if needed > 0:
            if self.fix_pub.get_subscription_count() < needed or velocity < needed:
                self._matched_at = None
                return False
            if self._matched_at is None:
                self._matched_at = time.monotonic()
            if time.monotonic() - self._matched_at < START_GRACE_S:
                return False
        self.started = True
        self.wall_start = time.monotonic()
        return True

    def _on_clock_step(self) -> None:
        if self.done:
            return
        if not self._subscribers_ready():
            self._publish_clock(0.0)
            return
        t_new = self.sim_t + self.sim_step
        if self.duration > 0.0:
            t_new = min(t_new, self.duration)
        while self.next_sample * self.sample_period <= t_new + 1e-9:
            t = self.next_sample * self.sample_period
            self._publish_sample(t, self.origin_ns + int(round(t * NS)))
            self.next_sample += 1
        self.sim_t = t_new
        self._publish_clock(t_new)
        if self.duration > 0.0 and t_new >= self.duration:
            self._finish()

    def _on_sample_timer(self) -> None:
        if self.done or not self._subscribers_ready():
            return
        now = self.get_clock().now().nanoseconds
        if self.origin_ns is None:
            self.origin_ns = now
        t = (now - self.origin_ns) / NS
        if self.duration > 0.0 and t > self.duration:
            self._finish()
            return
        self._publish_sample(t, now)

    def _finish(self) -> None:
        self.done = True
        wall = time.monotonic() - getattr(self, "wall_start", time.monotonic())
        extra = (
            f", achieved speed-up {self.sim_t / wall:.1f}x" if self.clock_pub is not None and wall > 0 else ""
        )
        self.get_logger().info(f"scenario finished after {self.duration:g} s ({self.samples} samples{extra})")

    # -- messages ------------------------------------------------------------------------------
    def _publish_sample(self, t: float, stamp_ns: int) -> None:
        """Publish fix, vel and odom for scenario time t [s], stamped ``stamp_ns``."""
        self.track.advance(t)
        v = self.scenario.velocity(t)
        noise = float(self.values["velocity_noise_mps"])
        ve, vn = v.v_east, v.v_north
        if noise > 0.0:
            ve, vn = ve + noise * self.rng.standard_normal(), vn + noise * self.rng.standard_normal()
        frame = self.values["frame_id"]
        self.fix_pub.publish(fix_message(stamp_ns, self.track.latitude, self.track.longitude, frame_id=frame))
        self.vel_pub.publish(vel_message(stamp_ns, ve, vn, frame_id=frame))
        speed2 = v.v_east**2 + v.v_north**2
        course_rate = (v.v_north * v.a_east - v.v_east * v.a_north) / speed2 if speed2 > 0 else 0.0
        odom = odom_message(
            stamp_ns,
            v.course,
            ve,
            vn,
            course_rate,
            self.track.east,
            self.track.north,
            self.values["odom_frame_id"],
            self.values["base_frame_id"],
        )
        self.odom_pub.publish(odom)
        self.samples += 1


def main(args: list[str] | None = None) -> int:
    """Entry point of the ``ship_motion_node`` console script; ``--help`` prints the parameters."""
    if wants_help(args):
        rows = (
            (name, default, "any" if bounds is None else f"[{bounds[0]:g}, {bounds[1]:g}]", meaning)
            for name, default, meaning, bounds in SHIP_PARAMETERS
        )
        summary = (__doc__ or "").strip().split("\n\n")[0]
        sys.stdout.write(help_text("ship_motion_node", summary, rows))
        return 0
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = ShipMotionNode()
        while rclpy.ok() and not (node.done and node.values["exit_at_end"]):
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ParameterError, ParameterException) as error:
        print(f"ship_motion_node: error: {error}", file=sys.stderr)
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
