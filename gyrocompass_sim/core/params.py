"""Compass and Earth parameters (SI units), validated on construction.

The paper (Roitenberg 1964, PHYSICS.md §2) gives its example in gram-force units; only ratios of
moments enter the dynamics, but ``lm = lP / g`` must be formed with the same ``g`` that appears in
``nu = sqrt(g / R)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

GF_CM = 9.80665e-5
"""One gram-force centimetre in newton metres (also gf·cm·s -> N·m·s)."""


class ParameterError(ValueError):
    """An invalid parameter or input; the message names it, its value and the allowed range."""


def check_range(
    name: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``float(value)`` if finite and within the range, else raise :class:`ParameterError`."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {value!r} is not a number") from None
    lo = "-inf" if low is None else f"{low:g}"
    hi = "inf" if high is None else f"{high:g}"
    allowed = (
        f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
    )
    ok = math.isfinite(number)
    if ok and low is not None:
        ok = number > low if low_open else number >= low
    if ok and high is not None:
        ok = number < high if high_open else number <= high
    if not ok:
        raise ParameterError(f"{name} = {value!r}{unit} is outside the allowed range {allowed}{unit}")
    return number


@dataclass(frozen=True)
class EarthConstants:
    """Spherical Earth: radius R [m], rotation rate U [rad/s], gravity g [m/s²]."""

    radius: float = 6_371_000.0
    rotation_rate: float = 7.2921e-5
    gravity: float = 9.81

    def __post_init__(self) -> None:
        check_range("earth.radius", self.radius, 0.0, None, low_open=True, unit=" m")
        check_range("earth.rotation_rate", self.rotation_rate, 0.0, None, unit=" rad/s")
        check_range("earth.gravity", self.gravity, 0.0, None, low_open=True, unit=" m/s^2")

    @property
    def schuler_frequency(self) -> float:
        """nu = sqrt(g / R) [rad/s] (3.4)."""
        return math.sqrt(self.gravity / self.radius)


@dataclass(frozen=True)
class CompassParameters:
    """A two-rotor gyrocompass (PHYSICS.md §2). All SI.

    Attributes:
        angular_momentum: 2B, total spin angular momentum of both rotors [N·m·s].
        spring_constant: kappa, spring moment coefficient (moment kappa·sin δ·cos δ) [N·m].
        pendulous_moment: lP, weight times CG offset [N·m].
        epsilon: design angle of the rotor axes from the meridian axis, springs relaxed [rad].
        earth: Earth constants.
        latitude_limit: inputs with |latitude| at or beyond this are rejected [rad].
        name: a label (preset name).
    """

    angular_momentum: float
    spring_constant: float
    pendulous_moment: float
    epsilon: float
    earth: EarthConstants = field(default_factory=EarthConstants)
    latitude_limit: float = math.radians(85.0)
    name: str = "custom"

    def __post_init__(self) -> None:
        check_range("angular_momentum (2B)", self.angular_momentum, 0.0, None, low_open=True, unit=" N*m*s")
        check_range("spring_constant (kappa)", self.spring_constant, 0.0, None, low_open=True, unit=" N*m")
        check_range("pendulous_moment (lP)", self.pendulous_moment, 0.0, None, low_open=True, unit=" N*m")
        check_range("epsilon", self.epsilon, 0.0, math.pi / 2, low_open=True, unit=" rad")
        check_range("latitude_limit", self.latitude_limit, 0.0, math.pi / 2, low_open=True, high_open=True)

    @property
    def pendulous_mass_offset(self) -> float:
        """lm = lP / g [kg·m], formed with the model's g."""
        return self.pendulous_moment / self.earth.gravity

    @property
    def is_space_compass(self) -> bool:
        """True for the space gyrocompass of (3.1): ε = π/2 and κ = 4B²/(lmR)."""
        kappa_space = self.angular_momentum**2 / (self.pendulous_mass_offset * self.earth.radius)
        return abs(self.epsilon - math.pi / 2) < 1e-12 and abs(self.spring_constant / kappa_space - 1) < 1e-9

    def with_epsilon(self, epsilon: float) -> CompassParameters:
        """A copy with another design angle ε [rad]."""
        return replace(self, epsilon=epsilon)

    def check_latitude(self, latitude: float, name: str = "latitude") -> float:
        """Raise :class:`ParameterError` unless |latitude| < latitude_limit (radians in, radians out)."""
        if not math.isfinite(latitude) or abs(latitude) >= self.latitude_limit:
            limit = math.degrees(self.latitude_limit)
            raise ParameterError(
                f"{name} = {math.degrees(latitude) if math.isfinite(latitude) else latitude}° is outside "
                f"the allowed range (-{limit:g}°, {limit:g}°)"
            )
        return latitude


# The paper's compass (§9), converted from gram-force units.
PAPER_ANGULAR_MOMENTUM = 219_000 * GF_CM  # 2B [N·m·s]
PAPER_SPRING_CONSTANT = 140 * GF_CM  # kappa [N·m]
PAPER_PENDULOUS_MOMENT = 6760 * GF_CM  # lP [N·m]


def design_epsilon(
    design_latitude: float,
    angular_momentum: float = PAPER_ANGULAR_MOMENTUM,
    spring_constant: float = PAPER_SPRING_CONSTANT,
    pendulous_moment: float = PAPER_PENDULOUS_MOMENT,
    earth: EarthConstants | None = None,
) -> float:
    """ε [rad] from the design condition (5.4): Ξ1 = lmRU cos φ on a fixed foundation at ``design_latitude``.

    ε − δ* = arccos(lmRU cos φ / 2B) and δ* = ½ arcsin(2·2B sin(ε − δ*) U cos φ / κ) (5.2), (5.4).
    """
    earth = earth or EarthConstants()
    lm = pendulous_moment / earth.gravity
    cos_phi = math.cos(design_latitude)
    ratio = lm * earth.radius * earth.rotation_rate * cos_phi / angular_momentum
    if not 0.0 < ratio < 1.0:
        raise ParameterError(
            f"design_latitude = {math.degrees(design_latitude):g}° has no design angle epsilon: (5.4) needs "
            f"0 < lmRU cos(phi)/2B < 1, got {ratio:.4f}"
        )
    tilt = math.acos(ratio)  # ε − δ*
    sine_2delta = 2.0 * angular_momentum * math.sin(tilt) * earth.rotation_rate * cos_phi / spring_constant
    if sine_2delta > 1.0:
        raise ParameterError(
            f"design_latitude = {math.degrees(design_latitude):g}° has no housing equilibrium: "
            f"4B U cos(phi) sin(eps - delta*) / kappa = {sine_2delta:.4f} > 1"
        )
    delta_star = 0.5 * math.asin(sine_2delta)  # (5.2)
    return tilt + delta_star


def roitenberg1964(
    design_latitude: float = math.radians(60.0),
    *,
    epsilon: float | None = None,
    earth: EarthConstants | None = None,
) -> CompassParameters:
    """The paper's compass (§9): 2B = 219 000 gf·cm·s, κ = 140 gf·cm, lP = 6760 gf·cm.

    ε comes from the design condition (5.4) at ``design_latitude`` [rad] unless given explicitly [rad].
    """
    earth = earth or EarthConstants()
    if epsilon is None:
        epsilon = design_epsilon(design_latitude, earth=earth)
    return CompassParameters(
        angular_momentum=PAPER_ANGULAR_MOMENTUM,
        spring_constant=PAPER_SPRING_CONSTANT,
        pendulous_moment=PAPER_PENDULOUS_MOMENT,
        epsilon=epsilon,
        earth=earth,
        name="roitenberg1964",
    )


def space(*, earth: EarthConstants | None = None) -> CompassParameters:
    """The space gyrocompass (3.1): ε = π/2, κ = 4B²/(lmR) = (2B)²/(lmR); 2B and lP of the paper."""
    earth = earth or EarthConstants()
    lm = PAPER_PENDULOUS_MOMENT / earth.gravity
    return CompassParameters(
        angular_momentum=PAPER_ANGULAR_MOMENTUM,
        spring_constant=PAPER_ANGULAR_MOMENTUM**2 / (lm * earth.radius),  # (3.1)
        pendulous_moment=PAPER_PENDULOUS_MOMENT,
        epsilon=math.pi / 2,
        earth=earth,
        name="space",
    )


PRESETS = ("roitenberg1964", "space")


def preset(
    name: str,
    design_latitude: float = math.radians(60.0),
    *,
    epsilon: float | None = None,
    earth: EarthConstants | None = None,
) -> CompassParameters:
    """A preset by name: ``roitenberg1964`` or ``space``; ``epsilon`` [rad] overrides the design angle."""
    if name == "roitenberg1964":
        return roitenberg1964(design_latitude, epsilon=epsilon, earth=earth)
    if name == "space":
        params = space(earth=earth)
        return params if epsilon is None else params.with_epsilon(epsilon)
    raise ParameterError(f"compass = {name!r} is not a preset; allowed: {', '.join(PRESETS)} or a YAML path")


def config_dir() -> Path:
    """The folder holding the preset YAML files (works from a source tree, pip and colcon installs)."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "config", here.parent / "config"):
        if candidate.is_dir():
            return candidate
    try:  # colcon install: share/gyrocompass_sim/config
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("gyrocompass_sim")) / "config"
    except Exception:  # noqa: BLE001 - ament index missing or package not registered
        return here.parent / "config"


def _node_parameters(document: dict[str, Any]) -> dict[str, Any]:
    """Accept a plain mapping or the ROS parameter-file layout ``{node: {ros__parameters: {...}}}``."""
    for value in document.values():
        if isinstance(value, dict) and "ros__parameters" in value:
            return dict(value["ros__parameters"])
    if "/**" in document and isinstance(document["/**"], dict):
        return dict(document["/**"].get("ros__parameters", {}))
    return dict(document)


def from_mapping(values: dict[str, Any], design_latitude: float = math.radians(60.0)) -> CompassParameters:
    """Parameters from a mapping with keys of the YAML presets (SI, angles in ``*_deg``).

    Keys: ``preset`` (start from a preset), ``angular_momentum``, ``spring_constant``, ``pendulous_moment``,
    ``epsilon_deg`` (omitted: from (5.4) at ``design_latitude_deg`` or ``design_latitude``),
    ``design_latitude_deg``, ``earth_radius``, ``earth_rotation_rate``, ``gravity``, ``latitude_limit_deg``.
    """
    earth = EarthConstants(
        radius=values.get("earth_radius", EarthConstants.radius),
        rotation_rate=values.get("earth_rotation_rate", EarthConstants.rotation_rate),
        gravity=values.get("gravity", EarthConstants.gravity),
    )
    if "design_latitude_deg" in values:
        design_latitude = math.radians(
            check_range("design_latitude_deg", values["design_latitude_deg"], -90, 90)
        )
    epsilon = math.radians(values["epsilon_deg"]) if values.get("epsilon_deg") is not None else None
    base = preset(values.get("preset", "roitenberg1964"), design_latitude, epsilon=epsilon, earth=earth)
    changes: dict[str, Any] = {}
    for key in ("angular_momentum", "spring_constant", "pendulous_moment"):
        if key in values:
            changes[key] = float(values[key])
    if "latitude_limit_deg" in values:
        changes["latitude_limit"] = math.radians(float(values["latitude_limit_deg"]))
    if changes and epsilon is None and base.name == "roitenberg1964":
        merged = replace(base, **changes)
        changes["epsilon"] = design_epsilon(
            design_latitude, merged.angular_momentum, merged.spring_constant, merged.pendulous_moment, earth
        )
    return replace(base, **changes, name=str(values.get("name", base.name)))


def load_yaml(path: str | Path, design_latitude: float = math.radians(60.0)) -> CompassParameters:
    """Parameters from a YAML file (plain mapping or ROS parameter-file layout)."""
    import yaml

    with open(path, encoding="utf-8") as stream:
        document = yaml.safe_load(stream) or {}
    if not isinstance(document, dict):
        raise ParameterError(f"compass file {path} does not hold a mapping")
    return from_mapping(_node_parameters(document), design_latitude)


def resolve(
    compass: str,
    design_latitude: float = math.radians(60.0),
    *,
    epsilon: float | None = None,
    earth: EarthConstants | None = None,
) -> CompassParameters:
    """A preset name or a path to a YAML file (absolute, relative, or a file name under ``config/``)."""
    if compass in PRESETS:
        return preset(compass, design_latitude, epsilon=epsilon, earth=earth)
    candidates = [Path(compass), config_dir() / compass, config_dir() / f"{compass}.yaml"]
    for path in candidates:
        if path.is_file():
            params = load_yaml(path, design_latitude)
            return params if epsilon is None else params.with_epsilon(epsilon)
    raise ParameterError(f"compass = {compass!r} is neither a preset ({', '.join(PRESETS)}) nor a YAML file")
