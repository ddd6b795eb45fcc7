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


DAMPING_DRIVERS = ("apparent", "geometric")
DEFAULT_DAMPING_K = 0.70
"""k_ns = k_ew of DAMPING.md D1: the oil moment P = k·lP per radian of flowed tilt."""
DEFAULT_DAMPING_TAU = math.sqrt(6_371_000.0 / 9.81)
"""τ = √(R/g) ≈ 806 s of the default Earth (ντ = 1 at the Schuler frequency), DAMPING.md D1 [s]."""


@dataclass(frozen=True)
class Damping:
    """Damping of the gyrosphere (DAMPING.md): an oil vessel (damping in azimuth, (D.1)–(D.3)) and/or
    damping in tilt (D.4). The defaults are DAMPING.md's oil vessel; ``CompassParameters.damping = None``
    is the paper's undamped compass.

    Attributes:
        k_ns: N–S chamber pair, P_ns = k_ns·lP [N·m/rad] (D.3); in [0, 1) (k = 1 cancels the pendulosity).
        k_ew: E–W chamber pair, P_ew = k_ew·lP (D.3); in [0, 1).
        tau: time constant of the oil flow τ [s] (D.2), > 0.
        k_t: damping in tilt, M_ζ += −k_t·lP·θ_ns (D.4) [dimensionless], in [0, 1).
        driver: ``apparent`` (the oil sees gravity minus the suspension point's acceleration (D.1)) or
            ``geometric`` (an idealised oil that ignores the acceleration: W = 0 in (D.1)).
    """

    k_ns: float = DEFAULT_DAMPING_K
    k_ew: float = DEFAULT_DAMPING_K
    tau: float = DEFAULT_DAMPING_TAU
    k_t: float = 0.0
    driver: str = "apparent"

    def __post_init__(self) -> None:
        check_range("damping.k_ns", self.k_ns, 0.0, 1.0, high_open=True)
        check_range("damping.k_ew", self.k_ew, 0.0, 1.0, high_open=True)
        check_range("damping.tau", self.tau, 0.0, None, low_open=True, unit=" s")
        check_range("damping.k_t", self.k_t, 0.0, 1.0, high_open=True)
        if self.driver not in DAMPING_DRIVERS:
            raise ParameterError(
                f"damping.driver = {self.driver!r} is not one of {', '.join(DAMPING_DRIVERS)}"
            )

    @property
    def kind(self) -> str:
        """``oil`` if an oil vessel is present, ``tilt`` for damping in tilt only, ``none`` if all k are 0."""
        if self.k_ns > 0 or self.k_ew > 0:
            return "oil"
        return "tilt" if self.k_t > 0 else "none"


def tilt_damping_coefficient(
    damping_ratio: float, latitude: float, earth: EarthConstants | None = None
) -> float:
    """k_t = 2ζ U cos φ / ν giving the Schuler mode a damping ratio ζ at latitude φ [rad] (D.4)."""
    earth = earth or EarthConstants()
    zeta = check_range("tilt_damping_ratio", damping_ratio, 0.0, 1.0, high_open=True)
    return 2.0 * zeta * earth.rotation_rate * math.cos(latitude) / earth.schuler_frequency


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
        damping: the oil vessel / tilt damping (DAMPING.md), or None for the paper's undamped compass.
            With damping the state is (α, β, γ, δ, b_ns, b_ew); without it (α, β, γ, δ).
    """

    angular_momentum: float
    spring_constant: float
    pendulous_moment: float
    epsilon: float
    earth: EarthConstants = field(default_factory=EarthConstants)
    latitude_limit: float = math.radians(85.0)
    name: str = "custom"
    damping: Damping | None = None

    def __post_init__(self) -> None:
        if self.damping is not None and not isinstance(self.damping, Damping):
            raise ParameterError(f"damping = {self.damping!r} is not a Damping or None")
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

    def with_damping(self, damping: Damping | None) -> CompassParameters:
        """A copy with another damping (None: undamped)."""
        return replace(self, damping=damping)

    @property
    def state_size(self) -> int:
        """4 (α, β, γ, δ) undamped, 6 (α, β, γ, δ, b_ns, b_ew) with damping."""
        return 4 if self.damping is None else 6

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
        hint = ""
        if cos_phi > 0.0 and ratio / cos_phi > 1.0:  # (5.4) holds only where cos φ < 2B/(lmRU)
            lowest = math.degrees(math.acos(cos_phi / ratio))
            hint = (
                f"; this compass has a Schuler-tuned epsilon only for a design latitude beyond {lowest:.2f}° "
                "N or S: pass one (the default, 60°, gives a working compass at any ship latitude) or the "
                "space compass"
            )
        raise ParameterError(
            f"design_latitude = {math.degrees(design_latitude):g}° has no design angle epsilon: (5.4) needs "
            f"0 < lmRU cos(phi)/2B < 1, got {ratio:.4f}{hint}"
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


MAX_YAML_BYTES = 64 * 1024
"""Largest YAML document the loaders read (a compass file is a few hundred bytes)."""


def read_yaml(path: str | Path, what: str) -> Any:
    """A YAML document read safely: size capped at :data:`MAX_YAML_BYTES`, no aliases or anchors (so no
    billion-laughs expansion), no duplicate keys, no tags beyond YAML's own (``!!python/...`` is
    refused, never executed). Every failure is a :class:`ParameterError` of one line naming ``what``
    and the path; an empty document is one too."""
    try:
        with open(path, "rb") as stream:
            data = stream.read(MAX_YAML_BYTES + 1)
    except OSError as error:
        raise ParameterError(f"{what} {path}: cannot read ({error.strerror or error})") from None
    if len(data) > MAX_YAML_BYTES:
        raise ParameterError(f"{what} {path}: larger than {MAX_YAML_BYTES // 1024} KiB; not reading it")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        reason = f"{error.reason} at byte {error.start}"
        raise ParameterError(f"{what} {path}: not UTF-8 text ({reason})") from None
    try:
        document = _strict_yaml_load(text)
    except ParameterError as error:
        raise ParameterError(f"{what} {path}: {error}") from None
    except Exception as error:  # noqa: BLE001 - yaml.YAMLError and its subclasses; one line whatever the cause
        raise ParameterError(f"{what} {path}: not valid YAML ({_yaml_problem(error)})") from None
    if document is None:
        raise ParameterError(f"{what} {path}: the file is empty")
    return document


def _yaml_problem(error: Exception) -> str:
    problem = getattr(error, "problem", None) or str(error)
    mark = getattr(error, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
    return " ".join(f"{problem}{where}".split())


def _strict_yaml_load(text: str) -> Any:
    import yaml

    class StrictLoader(yaml.SafeLoader):
        def compose_node(self, parent: Any, index: Any) -> Any:
            if self.check_event(yaml.AliasEvent):
                event = self.peek_event()
                raise ParameterError(
                    f"YAML alias *{event.anchor} at line {event.start_mark.line + 1}: aliases and anchors "
                    "are not allowed"
                )
            event = self.peek_event()
            if getattr(event, "anchor", None):
                raise ParameterError(
                    f"YAML anchor &{event.anchor} at line {event.start_mark.line + 1}: aliases and anchors "
                    "are not allowed"
                )
            return super().compose_node(parent, index)

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                try:
                    duplicate = key in seen
                except TypeError:  # an unhashable key: let the base class say so
                    break
                if duplicate:
                    raise ParameterError(f"key {key!r} appears twice (line {key_node.start_mark.line + 1})")
                seen.add(key)
            return super().construct_mapping(node, deep=deep)

    return yaml.load(text, Loader=StrictLoader)  # noqa: S506 - a SafeLoader subclass


COMPASS_KEYS = (
    "preset",
    "name",
    "angular_momentum",
    "spring_constant",
    "pendulous_moment",
    "epsilon_deg",
    "design_latitude_deg",
    "earth_radius",
    "earth_rotation_rate",
    "gravity",
    "latitude_limit_deg",
    "damping",
    "damping_k",
    "damping_k_ew",
    "damping_tau_s",
    "damping_driver",
    "tilt_damping_ratio",
)
"""The keys of a compass mapping (:func:`from_mapping`)."""


def _number_in(name: str, low: float | None, high: float | None, **kw: Any) -> Any:
    def check(value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{name} = {value!r} is not a number")
        return check_range(name, value, low, high, **kw)

    return check


def _choice(name: str, choices: tuple[str, ...]) -> Any:
    def check(value: Any) -> str:
        if not isinstance(value, str) or value not in choices:
            raise ParameterError(f"{name} = {value!r} is not one of {', '.join(choices)}")
        return value

    return check


def _text(name: str) -> Any:
    def check(value: Any) -> str:
        if not isinstance(value, str) or not value.strip():
            raise ParameterError(f"{name} = {value!r} is not a non-empty string")
        return value

    return check


MOMENT_RANGE = (1e-6, 1e6)
"""Allowed 2B [N·m·s], κ and lP [N·m] of compass files and command-line overrides (the paper's compass:
21.5, 0.0137, 0.663); beyond it the theory over- or underflows."""
MIN_DAMPING_TAU_S = 1e-3
"""Shortest oil time constant τ of compass files and ``--damping-tau`` [s]."""
MAX_DAMPING_TAU_S = 1e7
"""Longest oil time constant τ of compass files and ``--damping-tau`` [s] (the default is 806 s)."""

_COMPASS_CHECKS: dict[str, Any] = {
    "preset": _choice("preset", ("roitenberg1964", "space")),
    "name": _text("name"),
    "angular_momentum": _number_in("angular_momentum", *MOMENT_RANGE, unit=" N*m*s"),
    "spring_constant": _number_in("spring_constant", *MOMENT_RANGE, unit=" N*m"),
    "pendulous_moment": _number_in("pendulous_moment", *MOMENT_RANGE, unit=" N*m"),
    "epsilon_deg": _number_in("epsilon_deg", 0.0, 90.0, low_open=True),
    "design_latitude_deg": _number_in("design_latitude_deg", -90.0, 90.0, low_open=True, high_open=True),
    "earth_radius": _number_in("earth_radius", 1e3, 1e9, unit=" m"),
    "earth_rotation_rate": _number_in("earth_rotation_rate", 0.0, 1e-2, unit=" rad/s"),
    "gravity": _number_in("gravity", 1e-3, 1e3, unit=" m/s^2"),
    "latitude_limit_deg": _number_in("latitude_limit_deg", 0.0, 90.0, low_open=True, high_open=True),
    "damping": _choice("damping", ("none", "oil", "tilt")),
    "damping_k": _number_in("damping_k", 0.0, 1.0, high_open=True),
    "damping_k_ew": _number_in("damping_k_ew", 0.0, 1.0, high_open=True),
    "damping_tau_s": _number_in("damping_tau_s", MIN_DAMPING_TAU_S, MAX_DAMPING_TAU_S, unit=" s"),
    "damping_driver": _choice("damping_driver", DAMPING_DRIVERS),
    "tilt_damping_ratio": _number_in("tilt_damping_ratio", 0.0, 1.0, high_open=True),
}
_OPTIONAL_NULL = {"epsilon_deg", "damping_k", "damping_k_ew", "damping_tau_s", "tilt_damping_ratio"}


def check_compass_mapping(values: Any, where: str = "compass") -> dict[str, Any]:
    """The compass mapping with every key known and every value of the right type and range."""
    if not isinstance(values, dict):
        raise ParameterError(f"{where}: expected a mapping of compass keys, got {type(values).__name__}")
    checked: dict[str, Any] = {}
    for key, value in values.items():
        if key not in _COMPASS_CHECKS:
            import difflib

            near = difflib.get_close_matches(str(key), COMPASS_KEYS, n=1, cutoff=0.6)
            hint = f" (did you mean {near[0]!r}?)" if near else f"; known keys: {', '.join(COMPASS_KEYS)}"
            raise ParameterError(f"{where}: unknown key {key!r}{hint}")
        if value is None and key in _OPTIONAL_NULL:
            checked[key] = None
            continue
        try:
            checked[key] = _COMPASS_CHECKS[key](value)
        except ParameterError as error:
            raise ParameterError(f"{where}: {error}") from None
    return checked


OLD_LAYOUT_HINT = (
    "compass files now hold a top-level 'compass:' mapping: replace the two lines "
    "'gyrocompass_node:' / 'ros__parameters:' by one line 'compass:' (see config/space.yaml)"
)


def compass_document(document: Any, where: str) -> dict[str, Any]:
    """The checked ``compass:`` mapping of a compass file's document (refusing the old layouts)."""
    if not isinstance(document, dict):
        raise ParameterError(
            f"{where}: expected a top-level 'compass:' mapping, got a {type(document).__name__}"
        )
    for value in document.values():
        if isinstance(value, dict) and "ros__parameters" in value:
            raise ParameterError(f"{where}: this is the old node-parameter layout; {OLD_LAYOUT_HINT}")
    if set(document) != {"compass"}:
        extra = [k for k in document if k != "compass"]
        if "compass" not in document:
            raise ParameterError(
                f"{where}: no top-level 'compass:' mapping (found {', '.join(map(repr, document))}); "
                "a compass file is 'compass: {preset: ..., angular_momentum: ...}'"
            )
        raise ParameterError(f"{where}: unexpected top-level key {extra[0]!r} (only 'compass:' is allowed)")
    body = document["compass"]
    if body is None:
        raise ParameterError(f"{where}: 'compass:' is empty (give at least 'preset:')")
    return check_compass_mapping(body, where)


def from_mapping(values: dict[str, Any], design_latitude: float = math.radians(60.0)) -> CompassParameters:
    """Parameters from a mapping with keys of the YAML presets (SI, angles in ``*_deg``).

    Keys: ``preset`` (start from a preset), ``angular_momentum``, ``spring_constant``, ``pendulous_moment``,
    ``epsilon_deg`` (omitted: from (5.4) at ``design_latitude_deg`` or ``design_latitude``),
    ``design_latitude_deg``, ``earth_radius``, ``earth_rotation_rate``, ``gravity``, ``latitude_limit_deg``;
    damping (DAMPING.md): ``damping`` (``none`` | ``oil`` | ``tilt``, default ``none``), ``damping_k``
    (k_ns = k_ew), ``damping_k_ew`` (override), ``damping_tau_s`` (default √(R/g)), ``damping_driver``,
    ``tilt_damping_ratio`` (ζ, for ``tilt``: k_t from (D.4) at the design latitude).
    Unknown keys and values of the wrong type or outside their range raise :class:`ParameterError`.
    """
    values = check_compass_mapping(values)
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
    changes["damping"] = damping_from_mapping(values, design_latitude, earth)
    return replace(base, **changes, name=str(values.get("name", base.name)))


DAMPING_KINDS = ("none", "oil", "tilt")
DEFAULT_TILT_DAMPING_RATIO = 0.33
"""ζ of the Schuler mode for ``damping: tilt``: about 3:1 per swing (DAMPING.md D4)."""


def make_damping(
    kind: str,
    *,
    k: float | None = None,
    k_ew: float | None = None,
    tau: float | None = None,
    driver: str = "apparent",
    tilt_damping_ratio: float | None = None,
    latitude: float = math.radians(60.0),
    earth: EarthConstants | None = None,
) -> Damping | None:
    """Damping by name: ``none`` → None, ``oil`` → the oil vessel with k_ns = ``k`` (default 0.70),
    k_ew = ``k_ew`` (default ``k``), τ = ``tau`` [s] (default √(R/g)); ``tilt`` → k_t = 2ζU cos φ/ν (D.4)
    at ``latitude`` [rad] with ζ = ``tilt_damping_ratio`` (default 0.33), no oil."""
    earth = earth or EarthConstants()
    if kind not in DAMPING_KINDS:
        raise ParameterError(f"damping = {kind!r} is not one of {', '.join(DAMPING_KINDS)}")
    tau_s = math.sqrt(earth.radius / earth.gravity) if tau is None else tau
    if kind == "none":
        return None
    if kind == "oil":
        k_ns = DEFAULT_DAMPING_K if k is None else k
        return Damping(k_ns=k_ns, k_ew=k_ns if k_ew is None else k_ew, tau=tau_s, driver=driver)
    zeta = DEFAULT_TILT_DAMPING_RATIO if tilt_damping_ratio is None else tilt_damping_ratio
    return Damping(
        k_ns=0.0, k_ew=0.0, tau=tau_s, k_t=tilt_damping_coefficient(zeta, latitude, earth), driver=driver
    )


def damping_from_mapping(
    values: dict[str, Any], design_latitude: float, earth: EarthConstants | None = None
) -> Damping | None:
    """The damping of a compass mapping (keys of :func:`from_mapping`); None without a ``damping`` key."""
    kind = values.get("damping") or "none"
    optional = {
        "k": values.get("damping_k"),
        "k_ew": values.get("damping_k_ew"),
        "tau": values.get("damping_tau_s"),
        "tilt_damping_ratio": values.get("tilt_damping_ratio"),
    }
    return make_damping(
        str(kind),
        **{key: float(v) for key, v in optional.items() if v is not None},
        driver=str(values.get("damping_driver") or "apparent"),
        latitude=design_latitude,
        earth=earth,
    )


def load_yaml(path: str | Path, design_latitude: float = math.radians(60.0)) -> CompassParameters:
    """Parameters from a compass file: a YAML document ``compass: {preset: ..., ...}`` (keys of
    :func:`from_mapping`), read by :func:`read_yaml`. The old node-parameter layout
    (``gyrocompass_node: ros__parameters:``) is refused with a line saying how to convert it."""
    where = f"compass file {path}"
    values = compass_document(read_yaml(path, "compass file"), where)
    try:
        return from_mapping(values, design_latitude)
    except ParameterError as error:
        raise ParameterError(f"{where}: {error}") from None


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
