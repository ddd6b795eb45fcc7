"""One factory for the ship-motion scenarios, and the ship's track along one (ROS-free).

The CLI (``simulate``), ``ship_motion_node`` and the bag generator all build their scenario here from
a :class:`ScenarioSpec`, so they agree on names, defaults and ranges. Angles in radians, except the
fields ending ``_deg``, which are the edge (command line, node parameters) values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from .motion import SCENARIOS, Circulation, Scenario, SteadyCourse, course_change, speed_change
from .params import ParameterError
from .params import check_range as _check_range

TRACK_SUBSTEP_S = 0.1
"""Longest substep of the track's position integration [s]."""


@dataclass(frozen=True)
class ScenarioSpec:
    """A manoeuvre by name with its figures; the defaults are the paper's circulation.

    Attributes:
        scenario: one of :data:`~gyrocompass_sim.core.motion.SCENARIOS`.
        speed_mps: (initial) speed over ground [m/s].
        course_deg: (initial) course, clockwise from North [deg].
        turn_rate_rad_s: circulation: w (ψ = ψ0 − w t, w > 0 turns to port); course-change: |rate|,
            which must be > 0 [rad/s].
        final_speed_mps: speed-change: final speed [m/s].
        acceleration_mps2: speed-change: |dv/dt| [m/s²].
        final_course_deg: course-change: final course [deg].
        start_time_s: scenario time at which the manoeuvre starts [s].
    """

    scenario: str = "circulation"
    speed_mps: float = 15.0
    course_deg: float = 90.0
    turn_rate_rad_s: float = 0.01745
    final_speed_mps: float = 5.0
    acceleration_mps2: float = 0.1
    final_course_deg: float = 180.0
    start_time_s: float = 0.0

    def build(self, labels: Mapping[str, str] | None = None) -> Scenario:
        """The core scenario (raises :class:`ParameterError` naming the field, value and range).

        ``labels`` renames fields in the error messages (e.g. ``{"speed_mps": "--speed"}`` for the CLI).
        """
        names = dict(labels or {})

        def check_range(name: str, value: float, *args: Any, **kwargs: Any) -> float:
            return _check_range(names.get(name, name), value, *args, **kwargs)

        if self.scenario not in SCENARIOS:
            label = names.get("scenario", "scenario")
            raise ParameterError(f"{label} = {self.scenario!r} is not one of {', '.join(SCENARIOS)}")
        speed = check_range("speed_mps", self.speed_mps, 0.0, 100.0, unit=" m/s")
        course = math.radians(check_range("course_deg", self.course_deg, -360.0, 360.0))
        start = check_range("start_time_s", self.start_time_s, 0.0, 1e7, unit=" s")
        if self.scenario == "circulation":
            rate = check_range("turn_rate_rad_s", self.turn_rate_rad_s, -1.0, 1.0, unit=" rad/s")
            return Circulation(speed, course, rate, start)
        if self.scenario == "steady":
            return SteadyCourse(speed, course)
        if self.scenario == "speed-change":
            final = check_range("final_speed_mps", self.final_speed_mps, 0.0, 100.0, unit=" m/s")
            accel = check_range(
                "acceleration_mps2", self.acceleration_mps2, 0.0, 10.0, low_open=True, unit=" m/s^2"
            )
            return speed_change(course, speed, final, accel, start)
        final_course = math.radians(check_range("final_course_deg", self.final_course_deg, -360.0, 360.0))
        rate = check_range(
            "turn_rate_rad_s", abs(self.turn_rate_rad_s), 0.0, 1.0, low_open=True, unit=" rad/s"
        )
        return course_change(speed, course, final_course, rate, start)


class ShipTrack:
    """Integrates the position along a scenario: latitude φ' = v_N/R, longitude λ' = v_E/(R cos φ),
    local ENU position (for odometry), in substeps ≤ :data:`TRACK_SUBSTEP_S` (trapezoidal rule)."""

    def __init__(self, scenario: Scenario, latitude: float, longitude: float, radius: float) -> None:
        self.scenario = scenario
        self.radius = radius
        self.t = 0.0
        self.latitude, self.longitude = latitude, longitude
        self.east = self.north = 0.0

    def advance(self, t: float) -> None:
        """Move to scenario time t [s] (≥ the current time)."""
        n = max(1, math.ceil((t - self.t) / TRACK_SUBSTEP_S - 1e-9)) if t > self.t else 0
        for k in range(n):
            t0 = self.t + (t - self.t) * k / n
            t1 = self.t + (t - self.t) * (k + 1) / n
            v0, v1 = self.scenario.velocity(t0), self.scenario.velocity(t1)
            h = t1 - t0
            ve, vn = 0.5 * (v0.v_east + v1.v_east), 0.5 * (v0.v_north + v1.v_north)
            self.longitude += h * ve / (self.radius * math.cos(self.latitude + 0.5 * h * vn / self.radius))
            self.latitude += h * vn / self.radius
            self.east += h * ve
            self.north += h * vn
        self.t = max(self.t, t)
