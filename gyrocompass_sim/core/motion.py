"""Ship-motion inputs and scenarios with analytic derivatives (PHYSICS.md §3).

A scenario gives the velocity over ground (v_E, v_N) in ENU and its time derivative at time t; the
course ψ is clockwise from true North, so v_E = v sin ψ and v_N = v cos ψ (§1.4). Latitude is
integrated by the caller with φ' = v_N / R.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

from .params import ParameterError, check_range


@dataclass(frozen=True)
class MotionInput:
    """The ship's motion at one instant: what the compass model needs (SI, radians).

    Attributes:
        latitude: φ [rad].
        v_east, v_north: velocity over ground [m/s].
        a_east, a_north: their time derivatives [m/s²].
        v_up, a_up: vertical velocity [m/s] and its derivative [m/s²] (heave; usually 0).
    """

    latitude: float
    v_east: float = 0.0
    v_north: float = 0.0
    a_east: float = 0.0
    a_north: float = 0.0
    v_up: float = 0.0
    a_up: float = 0.0

    def check(self) -> MotionInput:
        """Raise :class:`ParameterError` naming the first non-finite field."""
        for name in ("latitude", "v_east", "v_north", "a_east", "a_north", "v_up", "a_up"):
            if not math.isfinite(getattr(self, name)):
                raise ParameterError(f"{name} = {getattr(self, name)!r} is not finite")
        return self

    @property
    def speed(self) -> float:
        """Horizontal speed over ground [m/s]."""
        return math.hypot(self.v_east, self.v_north)

    @property
    def course(self) -> float:
        """Course over ground, clockwise from North, in [0, 2π) [rad]."""
        return math.atan2(self.v_east, self.v_north) % (2 * math.pi)


@dataclass(frozen=True)
class Velocity:
    """Horizontal velocity and acceleration over ground at one time (ENU, SI)."""

    v_east: float
    v_north: float
    a_east: float
    a_north: float
    course: float


class Scenario(Protocol):
    """A ship-motion scenario: horizontal velocity and acceleration as functions of time."""

    def velocity(self, t: float) -> Velocity:
        """Velocity and acceleration at time t [s]."""
        ...

    def breakpoints(self, t_end: float) -> list[float]:
        """Times in (0, t_end) where the acceleration is discontinuous [s]."""
        ...


def _course_velocity(speed: float, course: float, speed_rate: float, turn_rate: float) -> Velocity:
    """v_E = v sin ψ, v_N = v cos ψ and their derivatives for speed rate v' and course rate ψ' (§3)."""
    s, c = math.sin(course), math.cos(course)
    return Velocity(
        v_east=speed * s,
        v_north=speed * c,
        a_east=speed_rate * s + speed * c * turn_rate,
        a_north=speed_rate * c - speed * s * turn_rate,
        course=course % (2 * math.pi),
    )


@dataclass(frozen=True)
class SteadyCourse:
    """Constant speed [m/s] on a constant course [rad]."""

    speed: float = 0.0
    course: float = 0.0

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0.0, None, unit=" m/s")

    def velocity(self, t: float) -> Velocity:  # noqa: ARG002 - constant
        """Velocity at time t (constant)."""
        return _course_velocity(self.speed, self.course, 0.0, 0.0)

    def breakpoints(self, t_end: float) -> list[float]:  # noqa: ARG002
        """No discontinuities."""
        return []


@dataclass(frozen=True)
class Circulation:
    """Regular circulation ψ(t) = ψ0 − w t at constant speed (PHYSICS.md §9); w > 0 turns to port.

    Attributes:
        speed: v [m/s]. initial_course: ψ0 [rad]. turn_rate: w [rad/s]. start_time: the turn
        starts at this time [s], the ship holds ψ0 before it.
    """

    speed: float = 15.0
    initial_course: float = math.pi / 2
    turn_rate: float = 0.01745
    start_time: float = 0.0

    def __post_init__(self) -> None:
        check_range("speed", self.speed, 0.0, None, unit=" m/s")
        check_range("turn_rate", self.turn_rate, -1.0, 1.0, unit=" rad/s")

    def velocity(self, t: float) -> Velocity:
        """v_E' = −w v_N, v_N' = w v_E (§3)."""
        if t < self.start_time:
            return _course_velocity(self.speed, self.initial_course, 0.0, 0.0)
        course = self.initial_course - self.turn_rate * (t - self.start_time)
        return _course_velocity(self.speed, course, 0.0, -self.turn_rate)

    def breakpoints(self, t_end: float) -> list[float]:
        """The start of the turn, if inside the run."""
        return [self.start_time] if 0.0 < self.start_time < t_end else []


@dataclass(frozen=True)
class Leg:
    """One leg of a :class:`LegSequence`: from the previous state, change to ``course`` [rad] at
    ``turn_rate`` [rad/s, > 0] and to ``speed`` [m/s] at ``acceleration`` [m/s², > 0], then hold for
    ``hold`` [s] after both changes are complete.
    """

    course: float
    speed: float
    hold: float = 0.0
    turn_rate: float = math.radians(1.0)
    acceleration: float = 0.1

    def __post_init__(self) -> None:
        check_range("leg.speed", self.speed, 0.0, None, unit=" m/s")
        check_range("leg.hold", self.hold, 0.0, None, unit=" s")
        check_range("leg.turn_rate", self.turn_rate, 0.0, None, low_open=True, unit=" rad/s")
        check_range("leg.acceleration", self.acceleration, 0.0, None, low_open=True, unit=" m/s^2")


@dataclass(frozen=True)
class _Segment:
    """Piecewise-analytic motion: speed and course each ramp linearly over their own intervals."""

    t0: float
    speed0: float
    speed_rate: float
    speed_t1: float
    course0: float
    course_rate: float
    course_t1: float


@dataclass(frozen=True)
class LegSequence:
    """A sequence of legs starting at ``initial_speed`` [m/s] on ``initial_course`` [rad].

    Course changes take the shorter way round at the leg's turn rate; speed changes are linear ramps.
    Speed and course change at the same time at the start of each leg.
    """

    initial_speed: float
    initial_course: float
    legs: tuple[Leg, ...] = ()
    _segments: tuple[_Segment, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_range("initial_speed", self.initial_speed, 0.0, None, unit=" m/s")
        segments = []
        t, speed, course = 0.0, self.initial_speed, self.initial_course
        for leg in self.legs:
            turn = (leg.course - course + math.pi) % (2 * math.pi) - math.pi
            turn_time = abs(turn) / leg.turn_rate
            speed_time = abs(leg.speed - speed) / leg.acceleration
            segments.append(
                _Segment(
                    t0=t,
                    speed0=speed,
                    speed_rate=math.copysign(leg.acceleration, leg.speed - speed) if speed_time else 0.0,
                    speed_t1=t + speed_time,
                    course0=course,
                    course_rate=math.copysign(leg.turn_rate, turn) if turn_time else 0.0,
                    course_t1=t + turn_time,
                )
            )
            t += max(turn_time, speed_time) + leg.hold
            speed, course = leg.speed, course + turn
        object.__setattr__(self, "_segments", tuple(segments))
        object.__setattr__(self, "_final", (t, speed, course))

    def velocity(self, t: float) -> Velocity:
        """Velocity at time t from the piecewise-linear speed and course."""
        segment = None
        for candidate in self._segments:
            if t >= candidate.t0:
                segment = candidate
        if segment is None:
            return _course_velocity(self.initial_speed, self.initial_course, 0.0, 0.0)
        if t < segment.speed_t1:
            speed, speed_rate = segment.speed0 + segment.speed_rate * (t - segment.t0), segment.speed_rate
        else:
            speed, speed_rate = segment.speed0 + segment.speed_rate * (segment.speed_t1 - segment.t0), 0.0
        if t < segment.course_t1:
            course, turn_rate = segment.course0 + segment.course_rate * (t - segment.t0), segment.course_rate
        else:
            course, turn_rate = segment.course0 + segment.course_rate * (segment.course_t1 - segment.t0), 0.0
        return _course_velocity(speed, course, speed_rate, turn_rate)

    def breakpoints(self, t_end: float) -> list[float]:
        """Starts of legs and ends of the ramps inside (0, t_end)."""
        times: set[float] = set()
        for s in self._segments:
            times.update((s.t0, s.speed_t1, s.course_t1))
        return sorted(t for t in times if 0.0 < t < t_end)


def speed_change(
    course: float, initial_speed: float, final_speed: float, acceleration: float, start_time: float
) -> LegSequence:
    """Hold ``initial_speed`` on ``course`` until ``start_time`` [s], then ramp to ``final_speed``."""
    return LegSequence(
        initial_speed,
        course,
        (Leg(course, initial_speed, hold=start_time), Leg(course, final_speed, acceleration=acceleration)),
    )


def course_change(
    speed: float, initial_course: float, final_course: float, turn_rate: float, start_time: float
) -> LegSequence:
    """Hold ``initial_course`` until ``start_time`` [s], then turn at ``turn_rate`` [rad/s]."""
    return LegSequence(
        speed,
        initial_course,
        (Leg(initial_course, speed, hold=start_time), Leg(final_course, speed, turn_rate=turn_rate)),
    )


def motion_input(scenario: Scenario, t: float, latitude: float) -> MotionInput:
    """The :class:`MotionInput` of a scenario at time t and latitude [rad]."""
    v = scenario.velocity(t)
    return MotionInput(latitude, v.v_east, v.v_north, v.a_east, v.a_north)


SCENARIOS = ("steady", "circulation", "speed-change", "course-change")


def check_scenario_name(name: str) -> str:
    """Raise unless ``name`` is one of :data:`SCENARIOS`."""
    if name not in SCENARIOS:
        raise ParameterError(f"scenario = {name!r} is not one of {', '.join(SCENARIOS)}")
    return name
